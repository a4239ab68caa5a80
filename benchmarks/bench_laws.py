"""Per-step cost of the closed-form steering laws and simulated-seconds-per-wall-second of reproduce.

Usage: ``python benchmarks/bench_laws.py [--steps N] [--repeat R]``. Prints markdown tables:
median and p99 microseconds per ``law.rates`` call on the state sequence of a real x_axis run, and
simulated seconds per wall second for each paper law and maneuver (continuous and sampled methods).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import qpsteer
from qpsteer.laws import PAPER_LAWS


def step_times(law: qpsteer.laws.SteeringLaw, array, thetas, hdots, repeat: int) -> np.ndarray:
    per_step = []
    for th, hd in zip(thetas, hdots):
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter_ns()
            law.rates(array, th, hd)
            best = min(best, time.perf_counter_ns() - t0)
        per_step.append(best / 1e3)
    return np.array(per_step)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--steps", type=int, default=300, help="steps sampled from the x_axis run (default 300)"
    )
    parser.add_argument(
        "--repeat", type=int, default=5, help="timings per step, the fastest kept (default 5)"
    )
    args = parser.parse_args(argv)
    man = qpsteer.load_maneuver("x_axis")
    ref = qpsteer.simulate(man.array, "sr+null", man)
    idx = np.linspace(0, ref.t.size - 1, min(args.steps, ref.t.size)).astype(int)
    thetas = [np.ascontiguousarray(ref.theta[i]) for i in idx]
    hdots = [np.ascontiguousarray(ref.hdot[i]) for i in idx]
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
        f"numpy {np.__version__}"
    )
    print(f"\n### Closed-form law step, {len(idx)} states from x_axis (sr+null run), best of {args.repeat}\n")
    print("| law | median us | p99 us |")
    print("|---|---:|---:|")
    for name in PAPER_LAWS:
        law = qpsteer.laws.get(name, **man.params_for(name))
        for th, hd in zip(thetas[:20], hdots[:20]):  # warm-up
            law.rates(man.array, th, hd)
        us = step_times(law, man.array, thetas, hdots, args.repeat)
        print(f"| {name} | {np.median(us):.1f} | {np.percentile(us, 99):.1f} |")
    print("\n### Simulated seconds per wall second\n")
    print("| maneuver | law | method | status | sim s / wall s |")
    print("|---|---|---|---|---:|")
    for mname, m in qpsteer.builtin_maneuvers().items():
        for name in PAPER_LAWS:
            for method in ("continuous", "sampled"):
                law = qpsteer.laws.get(name, **m.params_for(name))
                t0 = time.perf_counter()
                traj = qpsteer.simulate(m.array, law, m, method=method)
                wall = time.perf_counter() - t0
                print(f"| {mname} | {name} | {method} | {traj.status} | {traj.t[-1] / wall:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
