"""What machine load does to a QP law's step: fallbacks and step times with busy processes beside it.

    python benchmarks/bench_load.py [--steps N] [--busy 0,1,2,4] [--budget S] [--solvers a,b]

Each installed backend runs ``qp-sr+null`` (rate limit 1 rad/s) over the same N box-active steps
(random gimbal angles, requests of 0.5-3 N m: the solver is called on nearly every step), as a
control loop calls it (one law, warm starts in use), with 0, 1, 2 and 4 CPU-bound processes
running beside it (started here, each stopping by itself after at most ``--max-busy`` s). Once with
the flight budget (``step_budget`` = 10 ms: the solver's time limit where it has one) and once with
``step_budget=None`` (no time limit, iteration limits only). Prints a markdown table per budget:
fallbacks (steps the law flagged), steps slower than the budget, median, p99 and max microseconds
per ``law.rates`` call. On a 2-core machine two busy processes take both cores: the law's process
then runs in time slices of a few milliseconds, and a solve that is preempted for longer than the
budget falls back (flagged, finite, in the box). With ``step_budget=None`` the fallbacks do not
depend on the load.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
import warnings

import numpy as np

import qpsteer
from qpsteer import laws
from qpsteer.laws.qp.solve import FLIGHT_STEP_BUDGET
from qpsteer.qp import available_solvers
from qpsteer.qp.backends import UNSAFE_FOR_FLIGHT

warnings.filterwarnings("ignore")


def _busy(seconds: float) -> None:
    """Spin for at most ``seconds`` (the benchmark also stops it when done)."""
    end = time.monotonic() + seconds
    x = 0
    while time.monotonic() < end:
        x += 1


def steps(count: int, seed: int = 22) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        hdot = rng.normal(size=3)
        out.append((rng.uniform(-np.pi, np.pi, 4), hdot / np.linalg.norm(hdot) * rng.uniform(0.5, 3.0)))
    return out


def run(solver: str, budget: float | None, states: list[tuple[np.ndarray, np.ndarray]]) -> dict:
    array = qpsteer.pyramid()
    law = laws.get("qp-sr+null", rate_limit=1.0, solver=solver, step_budget=budget)
    law.rates(array, *states[0])  # the workspace is set up before the timer starts
    times, fallbacks, inside = [], 0, True
    for theta, hdot in states:
        t0 = time.perf_counter()
        step = law.rates(array, theta, hdot)
        times.append(time.perf_counter() - t0)
        fallbacks += bool(step.fallback)
        inside &= bool(np.all(np.abs(step.theta_dot) <= 1.0) and np.all(np.isfinite(step.theta_dot)))
    t = np.array(times) * 1e6
    over = "-" if budget is None else str(int(np.count_nonzero(t > budget * 1e6)))
    return {
        "fallbacks": fallbacks, "over": over, "median": float(np.median(t)),
        "p99": float(np.percentile(t, 99)), "max": float(t.max()), "inside": inside,
    }  # fmt: skip


def _measured(solver: str, budget: float | None, busy: int, states: list, max_busy: float) -> dict:
    """:func:`run` with ``busy`` CPU-bound processes beside it (started and stopped here)."""
    procs = [multiprocessing.Process(target=_busy, args=(max_busy,)) for _ in range(busy)]
    for p in procs:
        p.start()
    time.sleep(0.2 if busy else 0.0)  # the busy processes are running
    try:
        return run(solver, budget, states)
    finally:
        for p in procs:
            p.terminate()
            p.join()


def tables(
    steps_count: int = 3000,
    busy: tuple[int, ...] = (0, 1, 2, 4),
    budget: float = FLIGHT_STEP_BUDGET,
    solvers: list[str] | None = None,
    max_busy: float = 600.0,
) -> list[str]:
    """The benchmark's table as markdown lines: one row per budget and backend, a cell per load.

    Every measured column is headed "this machine" (fallbacks under a time limit depend on the
    load by design); ``steps_count=0`` measures nothing and prints the rows with ``-`` (what
    ``docs/_numbers.py --check`` compares: the rows, not the measurements).
    """
    names = solvers if solvers else available_solvers()
    names = [s for s in names if s not in UNSAFE_FOR_FLIGHT]
    states = steps(steps_count) if steps_count else []
    loads = " / ".join(str(b) for b in busy)
    tm = "(this machine)"
    lines = [
        f"| step_budget | backend | fallbacks at {loads} busy {tm} | over budget {tm} | "
        f"median us {tm} | p99 us {tm} | max us {tm} | in box {tm} |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for limit in (budget, None):
        label = "None" if limit is None else f"{limit * 1e3:g} ms"
        for solver in names:
            if not states:
                lines.append(f"| {label} | {solver} | - | - | - | - | - | - |")
                continue
            rows = [_measured(solver, limit, load, states, max_busy) for load in busy]

            def cells(key: str, fmt: str = "{}", rows: list[dict] = rows) -> str:
                return " / ".join(fmt.format(r[key]) for r in rows)

            over = "-" if limit is None else cells("over")
            inside = "yes" if all(r["inside"] for r in rows) else "NO"
            lines.append(
                f"| {label} | {solver} | {cells('fallbacks')} | {over} | {cells('median', '{:.0f}')} | "
                f"{cells('p99', '{:.0f}')} | {cells('max', '{:.0f}')} | {inside} |"
            )
    return lines


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--busy", default="0,1,2,4", help="busy processes beside the law, comma-separated")
    parser.add_argument("--budget", type=float, default=FLIGHT_STEP_BUDGET)
    parser.add_argument("--solvers", default="", help="comma-separated (default: every installed one)")
    parser.add_argument("--max-busy", type=float, default=600.0, help="s a busy process may spin at most")
    args = parser.parse_args(argv)
    solvers = args.solvers.split(",") if args.solvers else None
    loads = tuple(int(b) for b in args.busy.split(","))
    print(f"{multiprocessing.cpu_count()} CPUs\n")
    for line in tables(args.steps, loads, args.budget, solvers, args.max_busy):
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
