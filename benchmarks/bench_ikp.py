"""IKP solve time against the number of samples on the x_axis maneuver.

    python benchmarks/bench_ikp.py                   # 50, 100, 300, 1000 samples
    python benchmarks/bench_ikp.py --samples 50 200 --repeat 3

Prints a markdown table: samples, dt, build time (problem + sr+null warm start), IPOPT solve time
(median of --repeat), iterations, status, min m, max rate, constraint violation.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics

from qpsteer import load_maneuver
from qpsteer.errors import SolverError
from qpsteer.offline import ikp_for_maneuver


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="IKP solve time vs number of samples")
    parser.add_argument("--samples", type=int, nargs="+", default=[50, 100, 300, 1000])
    parser.add_argument("--problem", default="x_axis")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--objective", default="maxmin", choices=["maxmin", "barrier"])
    args = parser.parse_args(argv)
    man = load_maneuver(args.problem)
    cpu = platform.processor() or platform.machine()
    print(f"Maneuver {man.name}, objective {args.objective}, warm start sr+null; {cpu}, ", end="")
    print(f"{os.cpu_count()} CPUs, Python {platform.python_version()}")
    print()
    print("| samples | dt (s) | build (s) | solve (s) | iterations | status | min m ", end="")
    print("| max rate (rad/s) | violation (N m s) |")
    print("|---:|---:|---:|---:|---:|---|---:|---:|---:|")
    for n in args.samples:
        times, res = [], None
        for _ in range(args.repeat):
            try:
                res = ikp_for_maneuver(man, n_samples=n, objective=args.objective)
            except SolverError as exc:
                res = exc.result
            times.append(res.solve_time)
        assert res is not None
        print(
            f"| {n} | {res.dt:.4g} | {res.build_time:.3f} | {statistics.median(times):.3f} "
            f"| {res.iterations} "
            f"| {res.status} | {res.min_m:.4f} | {res.max_rate:.4f} | {res.constraint_violation:.1e} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
