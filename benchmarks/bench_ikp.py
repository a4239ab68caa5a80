"""IKP solve time against the number of samples on the x_axis maneuver.

    python benchmarks/bench_ikp.py                   # 50, 100, 300, 1000 samples
    python benchmarks/bench_ikp.py --samples 50 200 --repeat 3

Prints two markdown tables (:func:`tables`; ``docs/_numbers.py``'s ``ikp-bench`` block quotes them):

1. samples, dt, build time (problem + sr+null warm start), IPOPT solve time (median of --repeat),
   iterations, status, min m, max rate, constraint violation;
2. the CPU time of the whole call (``ikp_for_maneuver``, median of --repeat) with the block Hessian
   of the Lagrangian (``hessian="blocks"``, the default) against CasADi's own (``"casadi"``, the
   baseline), measured in the same run, and whether the two reached the same optimum.

Columns headed "this machine" are timings; the others are results, the same on any machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Sequence

from qpsteer import load_maneuver
from qpsteer.errors import SolverError
from qpsteer.offline import ikp_for_maneuver
from qpsteer.offline.result import OfflineResult


def _solve(man: object, n: int, objective: str, hessian: str) -> tuple[OfflineResult, float]:
    start = time.process_time()
    try:
        res = ikp_for_maneuver(man, n_samples=n, objective=objective, hessian=hessian)  # type: ignore[arg-type]
    except SolverError as exc:
        res = exc.result
    return res, time.process_time() - start


def tables(
    samples: Sequence[int] = (50, 100, 300, 1000),
    repeat: int = 1,
    problem: str = "x_axis",
    objective: str = "maxmin",
) -> list[str]:
    """Both tables' lines (a blank line between them)."""
    man = load_maneuver(problem)
    for hessian in ("casadi", "blocks"):  # untimed: the first solves pay for imports and set-up
        _solve(man, min(samples), objective, hessian)
    first = [
        "| samples | dt (s) | build (s, this machine) | solve (s, this machine) | iterations | status "
        "| min m | max rate (rad/s) | violation (N m s) |",
        "|---:|---:|---:|---:|---:|---|---:|---:|---:|",
    ]
    second = [
        "| samples | CPU s, block Hessian (this machine) | CPU s, CasADi's (this machine) "
        "| ratio (this machine) | iterations | same optimum |",
        "|---:|---:|---:|---:|---:|---|",
    ]
    for n in samples:
        cpu: dict[str, list[float]] = {"blocks": [], "casadi": []}
        solve: list[float] = []
        found: dict[str, OfflineResult] = {}
        for _ in range(repeat):
            for hessian in ("casadi", "blocks"):
                found[hessian], seconds = _solve(man, n, objective, hessian)
                cpu[hessian].append(seconds)
            solve.append(found["blocks"].solve_time)
        res = found["blocks"]
        first.append(
            f"| {n} | {res.dt:.4g} | {res.build_time:.3f} | {statistics.median(solve):.3f} "
            f"| {res.iterations} | {res.status} | {res.min_m:.4f} | {res.max_rate:.4f} "
            f"| {res.constraint_violation:.1e} |"
        )
        b, c = statistics.median(cpu["blocks"]), statistics.median(cpu["casadi"])
        ref = found["casadi"]
        same = abs(res.objective - ref.objective) <= 1e-9 * abs(ref.objective)
        second.append(
            f"| {n} | {b:.3f} | {c:.3f} | {b / c:.2f} | {res.iterations} / {ref.iterations} "
            f"| {'yes' if same else 'no'} |"
        )
    return [*first, "", *second]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="IKP solve time vs number of samples")
    parser.add_argument("--samples", type=int, nargs="+", default=[50, 100, 300, 1000])
    parser.add_argument("--problem", default="x_axis")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--objective", default="maxmin", choices=["maxmin", "barrier"])
    args = parser.parse_args(argv)
    cpu = platform.processor() or platform.machine()
    print(f"Maneuver {args.problem}, objective {args.objective}, warm start sr+null; {cpu}, ", end="")
    print(f"{os.cpu_count()} CPUs, Python {platform.python_version()}")
    print()
    print("\n".join(tables(args.samples, args.repeat, args.problem, args.objective)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
