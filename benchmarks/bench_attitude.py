"""Closed-loop attitude simulation speed: simulated seconds per wall second, per steering law.

Runs every registered law (or ``--laws``) on the shipped attitude problems at their full settings
(RK4 at 1 ms, steering at 100 Hz) and prints a Markdown table: the run's status, its wall time
(best of ``--repeat``), simulated seconds per wall second, the wall time per control step, and
simulated seconds per CPU second of this process (``time.process_time``, best of ``--repeat``),
which other processes sharing the machine disturb less than the wall clock.

    .venv/bin/python benchmarks/bench_attitude.py
    .venv/bin/python benchmarks/bench_attitude.py --problems slew_60deg --laws mp,sr+null,qp-sr --repeat 3
"""

from __future__ import annotations

import argparse
import time

from qpsteer import laws
from qpsteer.attitude.problem import load_attitude_problem, run_problem
from qpsteer.cli.slew import plan_slew


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--problems", default="valk_x_clipped,slew_60deg", help="comma-separated attitude problems"
    )
    parser.add_argument(
        "--laws", default=None, help="comma-separated law names (default: every registered law)"
    )
    parser.add_argument("--repeat", type=int, default=1, help="runs per law; the best wall time is reported")
    args = parser.parse_args()
    names = args.laws.split(",") if args.laws else None
    print(
        "| problem | law | status | simulated s | wall s | simulated s / wall s | ms per control step "
        "| simulated s / CPU s |"
    )
    print("|---|---|---|---:|---:|---:|---:|---:|")
    for problem_name in args.problems.split(","):
        problem = load_attitude_problem(problem_name)
        plan = plan_slew(problem, names)
        for name, _ in plan.laws:
            best = cpu = float("inf")
            for _ in range(max(args.repeat, 1)):
                law = laws.get(name, **problem.maneuver.params_for(name))
                start, start_cpu = time.perf_counter(), time.process_time()
                traj = run_problem(problem, law)
                best = min(best, time.perf_counter() - start)
                cpu = min(cpu, time.process_time() - start_cpu)
            simulated = float(traj.t[-1])
            steps = max(len(traj.t) - 1, 1)
            print(
                f"| {problem.name} | {name} | {traj.status} | {simulated:.2f} | {best:.2f} "
                f"| {simulated / best:.1f} | {1e3 * best / steps:.2f} | {simulated / cpu:.1f} |",
                flush=True,
            )
        for name, why in plan.skipped.items():
            print(f"| {problem.name} | {name} | does not apply: {why} | | | | | |")


if __name__ == "__main__":
    main()
