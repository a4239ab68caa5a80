"""Closed-loop attitude simulation speed: simulated seconds per CPU second, and closed loop / open loop.

Runs every registered law (or ``--laws``) on the shipped attitude problems at their full settings
(RK4 at 1 ms, steering at 100 Hz) and prints two Markdown tables (:func:`tables`; the
``attitude-bench`` block of docs/attitude.md quotes them, its timing columns headed "this machine"):

1. per problem and law: the run's status, simulated seconds, CPU seconds (``time.process_time``,
   best of ``--repeat``; other processes disturb it less than the wall clock), simulated seconds per
   CPU second, and whether the plant ran the compiled kernel (``Plant.native``);
2. per law on the first problem: the closed loop's CPU time against the open-loop simulation of the
   same law (``qpsteer.simulate``, sampled at the control interval, the same number of law steps,
   the problem's array and start), measured in the same run: issue 29's target is closed / open <= 4.

    .venv/bin/python benchmarks/bench_attitude.py
    .venv/bin/python benchmarks/bench_attitude.py --problems slew_60deg --laws mp,sr+null,qp-sr --repeat 3
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import numpy as np

import qpsteer
from qpsteer import laws
from qpsteer.attitude.plant import Plant
from qpsteer.attitude.problem import load_attitude_problem, run_problem
from qpsteer.cli.slew import plan_slew

TM = "(this machine)"


def _best_cpu(run, repeat: int, *args):  # type: ignore[no-untyped-def]
    best, out = float("inf"), None
    for _ in range(max(repeat, 1)):
        start = time.process_time()
        out = run(*args)
        best = min(best, time.process_time() - start)
    return out, best


def _closed(problem, name):  # type: ignore[no-untyped-def]
    return run_problem(problem, laws.get(name, **problem.maneuver.params_for(name)))


def _open(problem, name):  # type: ignore[no-untyped-def]
    request = np.asarray(problem.maneuver.hdot(0.0))
    law = laws.get(name, **problem.maneuver.params_for(name))
    return qpsteer.simulate(
        problem.array, law, lambda t: request, t_end=problem.t_end, dt=problem.control_dt,
        theta0=problem.theta0, method="sampled",
    )  # fmt: skip


def tables(
    problems: Sequence[str] = ("valk_x_clipped", "slew_60deg"),
    names: Sequence[str] | None = None,
    repeat: int = 1,
    ratio_laws: Sequence[str] = ("mp", "sr", "sr+null", "qp-sr+null"),
) -> list[str]:
    """Both tables' lines (a blank line between them)."""
    lines = [
        f"| problem | law | status | simulated s | CPU s {TM} | simulated s / CPU s {TM} | compiled plant |",
        "|---|---|---|---:|---:|---:|---|",
    ]
    for problem_name in problems:
        problem = load_attitude_problem(problem_name)
        plan = plan_slew(problem, None if names is None else list(names))
        external = None if problem.external_moment is None else np.zeros  # any moment: the Python plant
        compiled = "yes" if Plant(problem.spacecraft, problem.servo(), external).native else "no"
        for name, _ in plan.laws:
            traj, cpu = _best_cpu(_closed, repeat, problem, name)
            simulated = float(traj.t[-1])
            lines.append(
                f"| {problem.name} | {name} | {traj.status} | {simulated:.2f} | {cpu:.3f} "
                f"| {simulated / cpu:.1f} | {compiled} |"
            )
        for name, why in plan.skipped.items():
            lines.append(f"| {problem.name} | {name} | does not apply: {why} | | | | |")
    problem = load_attitude_problem(problems[-1])
    lines += [
        "",
        f"| law ({problem.name}) | closed loop CPU s {TM} | open loop CPU s {TM} | closed / open {TM} "
        "| target |",
        "|---|---:|---:|---:|---:|",
    ]
    for name in ratio_laws:
        _, c = _best_cpu(_closed, repeat, problem, name)
        _, o = _best_cpu(_open, repeat, problem, name)
        lines.append(f"| {name} | {c:.3f} | {o:.3f} | {c / o:.1f} | <= 4 |")
    return lines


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
    parser.add_argument("--repeat", type=int, default=1, help="runs per law; the best CPU time is reported")
    args = parser.parse_args()
    names = args.laws.split(",") if args.laws else None
    print("\n".join(tables(args.problems.split(","), names, args.repeat)))


if __name__ == "__main__":
    main()
