"""qpsteer inside Basilisk: what the module costs beside the law, and a run per simulated second.

Needs the ``basilisk`` extra (its own environment: ``pip install -e ".[test,basilisk]"``). Two
Markdown tables from one run:

1. per law, one ``CMGSteering.UpdateState`` on the slew's messages against one ``law.rates`` at the
   same state (median and p99 over ``--repeats`` calls, us), and the module's own cost (the
   difference) as a multiple of the law's; Basilisk's ``vscmgVelocitySteering`` (C++) stepped the
   same way is the baseline;
2. per law, ``qpsteer.basilisk.run_problem`` on the 60 deg slew for ``--seconds`` of simulated time:
   CPU ms per simulated second, against qpsteer's own plant (``qpsteer.attitude.run_problem``).

    .venv-bsk/bin/python benchmarks/bench_basilisk.py
    .venv-bsk/bin/python benchmarks/bench_basilisk.py --laws sr,qp-sr --repeats 2000 --seconds 5

Timings are of this machine; the ratios, measured in the same run, are what to read.
"""

from __future__ import annotations

import argparse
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


def _step_table(names: list[str], repeats: int) -> list[str]:
    problem = load_attitude_problem("slew_60deg")
    array = problem.array
    theta = np.array(THETA)
    h = array.momentum(theta)
    hdot = -np.array(TAU) - np.cross(OMEGA, h)
    lines = [
        "| law | law.rates median, us | p99 | UpdateState median, us | p99 | module's own cost / law's |",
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
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        steer.UpdateState(10_000_000 * i)
        times.append(time.perf_counter() - start)
    bm, bp = _percentiles(times)
    lines.append(
        f"| Basilisk's `vscmgVelocitySteering` (C++, the baseline) | - | - | {bm:.1f} | {bp:.1f} | - |"
    )
    return lines


def _run_table(names: list[str], seconds: float) -> list[str]:
    problem = load_attitude_problem("slew_60deg")
    short = replace(problem, t_end=seconds)
    lines = [
        f"| law ({seconds:g} s of slew_60deg) | Basilisk CPU ms per simulated s | qpsteer's plant | ratio |",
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laws", default=",".join(LAWS), help="comma-separated law names")
    parser.add_argument("--repeats", type=int, default=3000, help="calls per law (table 1)")
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per run (table 2)")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.laws.split(",") if n.strip()]
    for name in names:
        laws.get(name)  # an unknown name: UnknownNameError, with the valid ones
    print("\n".join(_step_table(names, args.repeats)))
    print()
    print("\n".join(_run_table(names, args.seconds)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
