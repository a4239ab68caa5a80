"""Closed-loop attitude simulation speed: simulated seconds per CPU second, and closed loop / open loop.

Runs every registered law (or ``--laws``) on the shipped attitude problems at their full settings
(RK4 at 1 ms, steering at 100 Hz) and prints two Markdown tables (:func:`tables`; the
``attitude-bench`` block of docs/attitude.md quotes them, its timing columns headed "this machine"):

1. per problem and law: the run's status, simulated seconds, CPU seconds (``time.process_time``,
   best of ``--repeat``; other processes disturb it less than the wall clock), simulated seconds per
   CPU second, and whether the plant ran the compiled kernel (``Plant.native``);
2. per law on the first problem: the closed loop's CPU time against the open-loop simulation of the
   same law (``qpsteer.simulate``, sampled at the control interval, the same number of law steps,
   the problem's array and start), measured in the same run: issue 29's target is closed / open <= 4;
3. ``simulate_attitude_batch`` of 16 eigenaxis slews like the last problem's (random axes, 10 to 90
   degrees) against ``simulate_attitude`` slew by slew: the outcomes, the largest difference of the
   attitudes and gimbal angles, and both CPU times.

    .venv/bin/python benchmarks/bench_attitude.py
    .venv/bin/python benchmarks/bench_attitude.py --problems slew_60deg --laws mp,sr+null,qp-sr --repeat 3
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from collections.abc import Sequence

import numpy as np

import qpsteer
from qpsteer import laws
from qpsteer.attitude import EigenaxisSlew, simulate_attitude, simulate_attitude_batch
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
    batch_laws: Sequence[str] = ("mp", "sr+null"),
    slews: int = 16,
) -> list[str]:
    """The three tables' lines (a blank line between them)."""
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
    return [*lines, "", *batch_table(problem, batch_laws, slews)]


def _slews(problem, count: int) -> list[EigenaxisSlew]:  # type: ignore[no-untyped-def]
    """``count`` eigenaxis slews like the problem's, about random axes by 10 to 90 degrees (seeded)."""
    rng = np.random.default_rng(2029)
    c = problem.controller()
    return [
        EigenaxisSlew(rng.normal(size=3), np.radians(rng.uniform(10.0, 90.0)), c.rate_limit, c.accel_limit)
        for _ in range(count)
    ]


def batch_table(problem, names: Sequence[str], count: int) -> list[str]:  # type: ignore[no-untyped-def]
    """``simulate_attitude_batch`` of ``count`` slews against ``simulate_attitude`` slew by slew."""
    lines = [
        f"| law ({count} slews like {problem.name}) | outcomes | q, theta within 1e-6 "
        f"| largest difference in q, theta {TM} | one by one CPU s {TM} | batch CPU s {TM} "
        f"| one by one / batch {TM} |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    kw = {
        "control_dt": problem.control_dt, "dt": problem.dt, "q0": problem.q0, "omega0": problem.omega0,
        "theta0": problem.theta0,
    }  # fmt: skip
    for name in names:
        controllers = _slews(problem, count)
        start = time.process_time()
        one = [
            simulate_attitude(problem.spacecraft, name, c, problem.t_end, servo=problem.servo(), **kw)
            for c in controllers
        ]
        single = time.process_time() - start
        start = time.process_time()
        many = simulate_attitude_batch(
            problem.spacecraft, name, controllers, problem.t_end, servo=problem.servo(), **kw
        )
        batched = time.process_time() - start
        same = all((a.status, len(a.t)) == (b.status, len(b.t)) for a, b in zip(one, many, strict=True))
        diff = max(
            max(float(np.max(np.abs(a.q - b.q))), float(np.max(np.abs(a.theta - b.theta))))
            for a, b in zip(one, many, strict=True)
        )
        counts = Counter(t.status for t in many)
        outcome = ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + ("" if same else " (differ)")
        lines.append(
            f"| {name} | {outcome} | {'yes' if diff <= 1e-6 else 'no'} | {diff:.1e} | {single:.2f} "
            f"| {batched:.2f} | {single / batched:.1f} |"
        )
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
