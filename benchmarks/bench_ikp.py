"""IKP solve time against the number of samples on the x_axis maneuver.

    python benchmarks/bench_ikp.py                   # 50, 100, 300, 1000 samples
    python benchmarks/bench_ikp.py --samples 50 200 --repeat 3

Prints a markdown table: samples, dt, build time (problem + sr+null warm start), IPOPT solve time
(median of --repeat), iterations, status, min m, max rate, constraint violation; then the CPU time
of the whole call (``ikp_for_maneuver``, median of --repeat) with the block Hessian of the
Lagrangian (``hessian="blocks"``, the default) against CasADi's own (``"casadi"``, the baseline),
measured in the same run, and whether the two took the same iterates.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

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
    print()
    print(
        "| samples | CPU s, block Hessian | CPU s, CasADi's (baseline) | ratio | iterations | same optimum |"
    )
    print("|---:|---:|---:|---:|---:|---|")
    for n in args.samples:
        cpu: dict[str, list[float]] = {"blocks": [], "casadi": []}
        found = {}
        for _ in range(args.repeat):
            for hessian in ("casadi", "blocks"):
                start = time.process_time()
                try:
                    found[hessian] = ikp_for_maneuver(
                        man, n_samples=n, objective=args.objective, hessian=hessian
                    )
                except SolverError as exc:
                    found[hessian] = exc.result
                cpu[hessian].append(time.process_time() - start)
        b, c = statistics.median(cpu["blocks"]), statistics.median(cpu["casadi"])
        same = abs(found["blocks"].objective - found["casadi"].objective) <= 1e-9 * abs(
            found["casadi"].objective
        )
        its = f"{found['blocks'].iterations} / {found['casadi'].iterations}"
        print(f"| {n} | {b:.3f} | {c:.3f} | {b / c:.2f} | {its} | {'yes' if same else 'no'} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
