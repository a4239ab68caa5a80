"""Per-step cost of the closed-form steering laws, and what the simulator adds on top of them.

Usage: ``python benchmarks/bench_laws.py [--steps N] [--repeat R] [--no-table]``. Prints markdown
(:func:`tables`; ``docs/_numbers.py``'s ``laws-bench`` block quotes it, its timing columns headed
"this machine"):

- median and p99 microseconds per ``law.rates`` call, on the state sequence of a real x_axis run,
  for each closed-form law (mp, sr, null, sr+null, gsr, o-dsr, sda, lg, sr+lg, extended-jacobian,
  dsea (stateful: its calls follow the run's states in order);
  the timed laws, gsr and o-dsr, at each state's sample time);
- ``sr+null``'s whole step against its own arithmetic (``ArrayState``, the schedule, the solve
  and the null term without the checks, the call chain and the ``Step``): issue 29's floor, target
  within 2x;
- the simulator's overhead, as ratios measured in this one run on an x_axis ``sr+null`` run:
  a sampled run's wall time over the wall time of the law's own ``rates()`` calls for the same
  states (one call per sample), and a continuous run's wall time over (law evaluations made by
  the integrator x the law's mean ``rates()`` cost on those same states); the evaluations are
  counted by wrapping the law;
- simulated seconds per wall second for each paper law and maneuver (both methods).
"""

from __future__ import annotations

import argparse
import platform
import time
from typing import Any

import numpy as np

import qpsteer
from qpsteer.laws import PAPER_LAWS, SteeringLaw

#: The closed-form laws timed per step.
CLOSED_FORM_LAWS = (*PAPER_LAWS, "gsr", "o-dsr", "sda", "lg", "sr+lg", "extended-jacobian", "dsea")


class Counting(SteeringLaw):
    """A law that forwards to ``inner`` and records every evaluation's (theta, hdot)."""

    def __init__(self, inner: SteeringLaw) -> None:
        self.inner = inner
        self.name = inner.name
        self.stateful = getattr(inner, "stateful", False)
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    @property
    def exact(self) -> bool:  # type: ignore[override]
        return self.inner.exact

    @property
    def timed(self) -> bool:  # type: ignore[override]
        return self.inner.timed

    def _step(self, array, theta, hdot):
        return self._step_at(array, theta, hdot, 0.0)

    def _step_at(self, array, theta, hdot, t):
        self.calls.append((np.array(theta, copy=True), np.array(hdot, copy=True)))
        return self.inner._step_at(array, theta, hdot, t)

    def reset(self) -> None:
        self.inner.reset()


def step_times(law: SteeringLaw, array, thetas, hdots, times, repeat: int) -> np.ndarray:
    """Microseconds per ``law.rates`` call at each state (and time, s), the fastest of ``repeat``."""
    per_step = []
    for th, hd, t in zip(thetas, hdots, times):
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter_ns()
            law.rates(array, th, hd, t)
            best = min(best, time.perf_counter_ns() - t0)
        per_step.append(best / 1e3)
    return np.array(per_step)


def rates_loop_time(law: SteeringLaw, array, calls: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Wall time, s, of ``law.rates`` over ``calls`` in sequence (after a reset)."""
    law.reset()
    t0 = time.perf_counter()
    for th, hd in calls:
        law.rates(array, th, hd)
    return time.perf_counter() - t0


def simulator_ratios(man: qpsteer.Maneuver, name: str, repeat: int) -> dict[str, dict[str, Any]]:
    """The sampled and continuous overhead ratios of one law on one maneuver (medians of ``repeat``).

    Sampled: simulate's wall time over (samples x the law's mean ``rates()`` time on the run's own
    states). Continuous: simulate's wall time over (the integrator's right-hand-side evaluations,
    ``traj.meta["integrator_evaluations"]``, x the mean ``rates()`` time on the states it visited).
    """
    params = man.params_for(name)
    out: dict[str, dict[str, Any]] = {}
    for method in ("sampled", "continuous"):
        counter = Counting(qpsteer.laws.get(name, **params))
        traj = qpsteer.simulate(man.array, counter, man, method=method)
        law = qpsteer.laws.get(name, **params)
        sim, calls = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            qpsteer.simulate(man.array, law, man, method=method)
            sim.append(time.perf_counter() - t0)
            calls.append(rates_loop_time(law, man.array, counter.calls))
        per_call = float(np.median(calls)) / len(counter.calls)
        integrator = traj.meta.get("integrator_evaluations")
        denominator = traj.t.size if method == "sampled" else integrator
        out[method] = {
            "samples": traj.t.size,
            "law_evaluations": len(counter.calls),
            "integrator_evaluations": integrator,
            "sim_ms": 1e3 * float(np.median(sim)),
            "per_call_us": 1e6 * per_call,
            "ratio": float(np.median(sim)) / (denominator * per_call),
        }
    return out


#: Issue 29's target for one closed-form step: ``law.rates`` within 2x its own arithmetic.
FLOOR_TARGET = 2.0


def arithmetic_times(law: SteeringLaw, array, thetas, hdots, repeat: int) -> np.ndarray:
    """Microseconds per state of the law's own plain-float arithmetic: the floor of its step.

    ``ArrayState`` (J, J J^T, m), the SR schedule, the damped solve and the null term, exactly what
    ``law.rates`` computes, without the input checks, the call chain and the ``Step`` it returns.
    """
    from qpsteer.model.kinematics import ArrayState

    gain, null, h_ref = law.gain, law.null, array.h_ref  # type: ignore[attr-defined]
    per_step = []
    for th, hd in zip(thetas, hdots):
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter_ns()
            state = ArrayState(array, th)
            k = gain(state.m / state.scale3)
            state.solve(hd.tolist(), k * h_ref * h_ref)
            null.compute(state)
            best = min(best, time.perf_counter_ns() - t0)
        per_step.append(best / 1e3)
    return np.array(per_step)


def tables(steps: int = 300, repeat: int = 5, speed_table: bool = True) -> list[str]:
    """The benchmark's tables as markdown lines (columns headed "this machine" are timings)."""
    man = qpsteer.load_maneuver("x_axis")
    ref = qpsteer.simulate(man.array, "sr+null", man)
    idx = np.linspace(0, ref.t.size - 1, min(steps, ref.t.size)).astype(int)
    thetas = [np.ascontiguousarray(ref.theta[i]) for i in idx]
    hdots = [np.ascontiguousarray(ref.hdot[i]) for i in idx]
    times = [float(ref.t[i]) for i in idx]
    tm = "(this machine)"
    lines = [
        f"| law ({len(idx)} states of an x_axis sr+null run, best of {repeat}) | median us {tm} "
        f"| p99 us {tm} |",
        "|---|---:|---:|",
    ]
    for name in CLOSED_FORM_LAWS:
        law = qpsteer.laws.get(name, **man.params_for(name))
        for th, hd in zip(thetas[:20], hdots[:20]):  # warm-up (CasADi builds its functions here)
            law.rates(man.array, th, hd)
        us = step_times(law, man.array, thetas, hdots, times, repeat)
        lines.append(f"| {name} | {np.median(us):.1f} | {np.percentile(us, 99):.1f} |")
    law = qpsteer.laws.get("sr+null", **man.params_for("sr+null"))
    whole = float(np.median(step_times(law, man.array, thetas, hdots, times, repeat)))
    floor = float(np.median(arithmetic_times(law, man.array, thetas, hdots, repeat)))
    met = "yes" if whole <= FLOOR_TARGET * floor else "no"
    lines += [
        "",
        f"| `sr+null` step | median us {tm} | / its arithmetic {tm} | target | met {tm} |",
        "|---|---:|---:|---:|---|",
        f"| `law.rates` (checks, call chain, `Step`) | {whole:.2f} | {whole / floor:.2f}x "
        f"| <= {FLOOR_TARGET:g}x | {met} |",
        f"| its arithmetic alone (`ArrayState`, schedule, solve, null term) | {floor:.2f} | 1.00x | | |",
    ]
    lines += [
        "",
        f"| method (x_axis, sr+null, median of {repeat}) | samples | law evaluations "
        f"| integrator evaluations | simulate ms {tm} | rates() us {tm} | ratio {tm} |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for method, r in simulator_ratios(man, "sr+null", repeat).items():
        integ = r["integrator_evaluations"] if r["integrator_evaluations"] is not None else "-"
        lines.append(
            f"| {method} | {r['samples']} | {r['law_evaluations']} | {integ} | {r['sim_ms']:.2f} | "
            f"{r['per_call_us']:.2f} | {r['ratio']:.2f} |"
        )
    if speed_table:
        lines += ["", f"| maneuver | law | method | status | sim s / wall s {tm} |", "|---|---|---|---|---:|"]
        for mname, m in qpsteer.builtin_maneuvers().items():
            for name in PAPER_LAWS:
                for method in ("continuous", "sampled"):
                    law = qpsteer.laws.get(name, **m.params_for(name))
                    t0 = time.perf_counter()
                    traj = qpsteer.simulate(m.array, law, m, method=method)
                    wall = time.perf_counter() - t0
                    lines.append(f"| {mname} | {name} | {method} | {traj.status} | {traj.t[-1] / wall:.1f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--steps", type=int, default=300, help="steps sampled from the x_axis run (default 300)"
    )
    parser.add_argument(
        "--repeat", type=int, default=5, help="timings per step or run, fastest/median kept (default 5)"
    )
    parser.add_argument(
        "--no-table", action="store_true", help="skip the simulated-seconds-per-wall-second table"
    )
    args = parser.parse_args(argv)
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
        f"numpy {np.__version__}\n"
    )
    print("\n".join(tables(args.steps, args.repeat, not args.no_table)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
