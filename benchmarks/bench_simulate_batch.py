"""Batched simulation against a loop of sampled single runs: runs per second and law steps per second.

Usage: ``python benchmarks/bench_simulate_batch.py [--quick] [--sizes 100,1000,10000] [--loop-runs 200]``.

For each law (``sr+null`` and the QP law ``qp-sr``) and each N, N constant unit torque requests on
a Fibonacci sphere, 3 s at dt = 0.01 s (301 samples) from theta = 0 on the unit pyramid:

- ``qpsteer.simulate_batch`` over all N runs (one ``law.rates_batch`` call per dt for the live runs);
- a Python loop of ``qpsteer.simulate(..., method="sampled")``, timed on the first
  ``min(N, --loop-runs)`` runs (its cost is linear in the runs, so its rates are per run);

and prints a markdown table: wall time, runs per second, law steps (evaluations) per second, the
speed-up, and whether every timed run of the loop equals its batched run (status and final angles
to 1e-12 rad). ``--quick`` runs N = 100 and 1,000 with a 50-run loop (about a minute).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import qpsteer
from qpsteer.model.atlas import fibonacci_sphere

LAWS = ("sr+null", "qp-sr")
T_END, DT = 3.0, 0.01


def bench(law: str, n_runs: int, loop_runs: int) -> dict[str, float | bool | str]:
    """One row: the batch over ``n_runs`` runs and the loop over the first ``loop_runs`` of them."""
    array = qpsteer.pyramid()
    hdots = fibonacci_sphere(n_runs)
    wall = time.perf_counter()
    batch = qpsteer.simulate_batch(array, law, hdots, T_END, DT)
    batch_wall = time.perf_counter() - wall
    count = min(n_runs, loop_runs)
    same = True
    steps = 0
    wall = time.perf_counter()
    trajs = [qpsteer.simulate(array, law, hdots[i], T_END, DT, method="sampled") for i in range(count)]
    loop_wall = time.perf_counter() - wall
    for i, traj in enumerate(trajs):
        steps += len(traj.t)
        same &= traj.status == batch.status[i]
        same &= bool(np.max(np.abs(traj.theta[-1] - batch.final_theta[i])) <= 1e-12)
    batch_steps = int(batch.n_samples.sum())
    return {
        "law": law,
        "N": n_runs,
        "batch_s": batch_wall,
        "batch_runs_per_s": n_runs / batch_wall,
        "batch_steps_per_s": batch_steps / batch_wall,
        "loop_runs": count,
        "loop_runs_per_s": count / loop_wall,
        "loop_steps_per_s": steps / loop_wall,
        "speedup": (n_runs / batch_wall) / (count / loop_wall),
        "vectorized": batch.vectorized,
        "equal": same,
    }


def tables(sizes: tuple[int, ...] = (100, 1000, 10000), loop_runs: int = 200) -> list[str]:
    """The benchmark's table as markdown lines (columns headed "this machine" are timings)."""
    tm = "(this machine)"
    lines = [
        f"| law | N | batch wall s {tm} | batch runs/s {tm} | batch law steps/s {tm} | loop runs timed "
        f"| loop runs/s {tm} | loop law steps/s {tm} | speed-up {tm} | vectorised | runs equal |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    for law in LAWS:
        for n_runs in sizes:
            r = bench(law, n_runs, loop_runs)
            lines.append(
                f"| `{r['law']}` | {r['N']:,} | {r['batch_s']:.2f} | {r['batch_runs_per_s']:,.0f} "
                f"| {r['batch_steps_per_s']:,.0f} | {r['loop_runs']} | {r['loop_runs_per_s']:,.1f} "
                f"| {r['loop_steps_per_s']:,.0f} | {r['speedup']:.1f}x | {r['vectorized']} | {r['equal']} |"
            )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 100, 1000 and a 50-run loop")
    parser.add_argument("--sizes", default="100,1000,10000", help="comma-separated N")
    parser.add_argument("--loop-runs", type=int, default=200, help="runs timed in the simulate() loop")
    args = parser.parse_args()
    sizes = (100, 1000) if args.quick else tuple(int(s) for s in args.sizes.split(","))
    loop_runs = 50 if args.quick else args.loop_runs
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"numpy {np.__version__}; {T_END:g} s at dt = {DT:g} s ({int(T_END / DT) + 1} samples), unit pyramid"
    )
    print()
    print("\n".join(tables(sizes, loop_runs)))


if __name__ == "__main__":
    main()
