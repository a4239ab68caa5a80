"""qpsteer inside Basilisk: what the module costs beside the law, and a run per simulated second.

Needs the ``basilisk`` extra (its own environment: ``pip install -e ".[test,basilisk]"``). Two
Markdown tables from one run:

1. per law, one ``CMGSteering.UpdateState`` on the slew's messages against one ``law.rates`` at the
   same state (median and p99 over ``--repeats`` calls, us), and the module's own cost (the
   difference) as a multiple of the law's; Basilisk's ``vscmgVelocitySteering`` (C++) stepped the
   same way is the baseline;
2. per law, ``qpsteer.basilisk.run_problem`` on the 60 deg slew for ``--seconds`` of simulated time:
   CPU ms per simulated second, against qpsteer's own plant (``qpsteer.attitude.run_problem``);
3. with ``bsk-sdk`` (the ``basilisk-native`` extra), the ``--native`` law built as a C++ module
   (``qpsteer.basilisk.native``): its ``UpdateState`` in table 1, and Basilisk's own message chain
   (``qpsteer.basilisk.chain.fly_chain``: nav, steering, servo, spacecraft) per simulated second for
   the Python module, the C++ module and Basilisk's ``vscmgVelocitySteering`` (the baseline).

    .venv-bsk/bin/python benchmarks/bench_basilisk.py
    .venv-bsk/bin/python benchmarks/bench_basilisk.py --laws sr,qp-sr --repeats 2000 --seconds 5
    .venv-bsk/bin/python benchmarks/bench_basilisk.py --native sr+null   # builds it (about a minute)

Timings are of this machine; the ratios, measured in the same run, are what to read.
"""

from __future__ import annotations

import argparse
import importlib.util
import tempfile
import time
from dataclasses import replace

import numpy as np

from qpsteer import laws
from qpsteer.attitude.problem import load_attitude_problem
from qpsteer.attitude.problem import run_problem as qpsteer_run
from qpsteer.basilisk import CMGSteering, array_config_message, run_problem

from Basilisk.architecture import messaging  # isort: skip
from Basilisk.fswAlgorithms import vscmgVelocitySteering  # isort: skip

LAWS = ("mp", "sr", "sr+null", "gsr", "dsea", "qp-sr", "qp-sr+null")
THETA = [0.1, 0.2, -0.3, 0.4]
TAU = [1.0, -0.5, 0.2]
OMEGA = [0.01, 0.02, -0.03]


#: Timing columns are headed "this machine" (docs/_numbers.py masks them in its check).
TM = "(this machine)"


def _percentiles(samples: list[float]) -> tuple[float, float]:
    us = 1e6 * np.array(samples)
    return float(np.median(us)), float(np.percentile(us, 99))


def _inputs(module: object) -> list[object]:
    torque = messaging.CmdTorqueBodyMsgPayload()
    torque.torqueRequestBody = TAU
    nav = messaging.NavAttMsgPayload()
    nav.omega_BN_B = OMEGA
    speeds = messaging.VSCMGSpeedMsgPayload()
    speeds.gimbalAngles = THETA + [0.0] * 32
    speeds.wheelSpeeds = [500.0] * 4 + [0.0] * 32
    keep = [messaging.CmdTorqueBodyMsg().write(torque), messaging.NavAttMsg().write(nav)]
    keep.append(messaging.VSCMGSpeedMsg().write(speeds))
    module.vehControlInMsg.subscribeTo(keep[0])  # type: ignore[attr-defined]
    module.attNavInMsg.subscribeTo(keep[1])  # type: ignore[attr-defined]
    module.speedsInMsg.subscribeTo(keep[2])  # type: ignore[attr-defined]
    return keep


def _timed(step, repeats: int) -> tuple[float, float]:
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        step(10_000_000 * i)
        times.append(time.perf_counter() - start)
    return _percentiles(times)


def _step_table(names: list[str], repeats: int, native: tuple[str, object] | None) -> list[str]:
    problem = load_attitude_problem("slew_60deg")
    array = problem.array
    theta = np.array(THETA)
    h = array.momentum(theta)
    hdot = -np.array(TAU) - np.cross(OMEGA, h)
    lines = [
        f"| law | law.rates median, us {TM} | p99 {TM} | UpdateState median, us {TM} | p99 {TM} "
        f"| module's own cost / law's {TM} |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name in names:
        law = problem.law(name)
        module = CMGSteering(array, problem.law(name))
        keep = _inputs(module)
        module.Reset(0)
        law_times, module_times = [], []
        for i in range(repeats):
            start = time.perf_counter()
            law.rates(array, theta, hdot, 0.01 * i)
            law_times.append(time.perf_counter() - start)
            start = time.perf_counter()
            module.UpdateState(10_000_000 * i)
            module_times.append(time.perf_counter() - start)
        (lm, lp), (mm, mp) = _percentiles(law_times), _percentiles(module_times)
        lines.append(f"| `{name}` | {lm:.1f} | {lp:.1f} | {mm:.1f} | {mp:.1f} | {(mm - lm) / lm:.2f} |")
        del keep
    if native is not None:
        name, module = native
        keep = _inputs(module)
        module.Reset(0)
        law = problem.law(name)
        law_times = []
        for i in range(repeats):
            start = time.perf_counter()
            law.rates(array, theta, hdot, 0.01 * i)
            law_times.append(time.perf_counter() - start)
        lm, _ = _percentiles(law_times)
        mm, mp = _timed(module.UpdateState, repeats)  # type: ignore[attr-defined]
        lines.append(
            f"| `{name}` as a C++ module (its whole call) | {lm:.1f} | - | {mm:.2f} | {mp:.2f} | - |"
        )
        del keep
    steer = vscmgVelocitySteering.VscmgVelocitySteering()
    steer.setW0_s([0.0] * 4)
    steer.setW_g([1.0] * 4)
    keep = _inputs(steer)
    keep.append(messaging.VSCMGArrayConfigMsg().write(array_config_message(array, theta, 0.02)))
    keep.append(messaging.AttGuidMsg().write(messaging.AttGuidMsgPayload()))
    steer.vscmgParamsInMsg.subscribeTo(keep[-2])
    steer.attGuideInMsg.subscribeTo(keep[-1])
    steer.SelfInit()
    steer.Reset(0)
    bm, bp = _timed(steer.UpdateState, repeats)
    lines.append(
        f"| Basilisk's `vscmgVelocitySteering` (C++, the baseline) | - | - | {bm:.1f} | {bp:.1f} | - |"
    )
    return lines


def _run_table(names: list[str], seconds: float) -> list[str]:
    problem = load_attitude_problem("slew_60deg")
    short = replace(problem, t_end=seconds)
    lines = [
        f"| law ({seconds:g} s of slew_60deg) | Basilisk CPU ms per simulated s {TM} | qpsteer's plant {TM} "
        f"| ratio {TM} |",
        "|---|---:|---:|---:|",
    ]
    for name in names:
        start = time.process_time()
        run_problem(problem, name, t_end=seconds)
        basilisk = 1e3 * (time.process_time() - start) / seconds
        start = time.process_time()
        qpsteer_run(short, name)
        own = 1e3 * (time.process_time() - start) / seconds
        lines.append(f"| `{name}` | {basilisk:.0f} | {own:.0f} | {basilisk / own:.2f} |")
    return lines


def _chain_table(name: str, native: object, seconds: float) -> list[str]:
    """Basilisk's own chain on a free body, 1 ms steps: the steering module's share of a run."""
    from qpsteer.attitude.spacecraft import CMGInertia
    from qpsteer.basilisk import VelocitySteering
    from qpsteer.basilisk.chain import fly_chain

    problem = load_attitude_problem("slew_60deg")
    array, theta = problem.array, np.array(THETA)
    own = VelocitySteering(array, CMGInertia.valk(), theta, None).module
    modules = [
        (f"`{name}` in Python (`CMGSteering`)", CMGSteering(array, problem.law(name))),
        (f"`{name}` as a C++ module (`qpsteer.basilisk.native`)", native),
        ("Basilisk's `vscmgVelocitySteering` (C++, the baseline)", own),
    ]
    lines = [
        f"| steering module ({seconds:g} s, 1 ms steps, Basilisk's chain) | CPU ms per sim. s {TM} "
        f"| / baseline {TM} |",
        "|---|---:|---:|",
    ]
    costs = []
    for label, module in modules:
        start = time.process_time()
        fly_chain(array, module, TAU, seconds, theta0=theta, step=0.001)
        costs.append((label, 1e3 * (time.process_time() - start) / seconds))
    base = costs[-1][1]
    lines += [f"| {label} | {cost:.0f} | {cost / base:.2f} |" for label, cost in costs]
    return lines


def tables(
    names: list[str] | None = None, repeats: int = 3000, seconds: float = 4.0, native: str | None = None
) -> list[str]:
    """The benchmark's tables as markdown lines; ``native``: also that law built as a C++ module."""
    names = list(LAWS) if names is None else names
    module = folder = None
    if native is not None:
        from qpsteer.basilisk.native import build_steering, load_steering

        array = load_attitude_problem("slew_60deg").array
        folder = build_steering(native, array, tempfile.mkdtemp(), module="qpsteerBench")
        module = (native, load_steering(folder))
    lines = [*_step_table(names, repeats, module), "", *_run_table(names, seconds)]
    if native is not None:
        lines += ["", *_chain_table(native, load_steering(folder), seconds)]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laws", default=",".join(LAWS), help="comma-separated law names")
    parser.add_argument("--repeats", type=int, default=3000, help="calls per law (table 1)")
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per run (table 2)")
    parser.add_argument(
        "--native", default="sr+null", metavar="LAW", help="law built as a C++ module (bsk-sdk); none: skip"
    )
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.laws.split(",") if n.strip()]
    for name in names:
        laws.get(name)  # an unknown name: UnknownNameError, with the valid ones
    native: str | None = args.native
    if native != "none" and importlib.util.find_spec("bsk_sdk") is None:
        print("(bsk-sdk is not installed: no C++ module; pip install 'qpsteer[basilisk-native]')\n")
        native = None
    print("\n".join(tables(names, args.repeats, args.seconds, None if native == "none" else native)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
