"""Per-step cost of the QP steering law against the closed-form SR law, on a real maneuver.

    python benchmarks/bench_qp.py [--steps N] [--repeat R]

The step sequence is the x_axis maneuver from zero gimbal angles, simulated once with ``qp-sr+null``
(sampled, dt = 0.01 s, so the rate box is active on part of it). Every row then evaluates the same
sequence of (theta, hdot) in order, after a reset, R times; the rows are interleaved per
repetition so background load hits them alike. Law rows time ``law.rates(...)`` (input checks,
Jacobian, QP set-up, solve, refinement, Step); solver rows time the solver call alone on the QP of
each step. Prints a markdown table of median and p99 microseconds per step, the accuracy against
the exact solution (``qpsteer.qp.solve_exact``), and the two target ratios.
"""

from __future__ import annotations

import argparse
import gc
import platform
import subprocess
import sys
import time
import warnings
from collections.abc import Callable
from ctypes import c_int
from typing import Any

import numpy as np

import qpsteer
from qpsteer.laws import NondirectionalNull, SRInverse
from qpsteer.qp import QPSteering, available_solvers, solve_exact

warnings.filterwarnings("ignore")


def machine() -> str:
    try:
        cpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        model = next(
            (ln.split(":", 1)[1].strip() for ln in cpu.splitlines() if ln.startswith("Model name")), "?"
        )
    except OSError:
        model = platform.processor() or "?"
    import os

    return f"{model}, {os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300, help="steps taken from the maneuver (default 300)")
    ap.add_argument("--repeat", type=int, default=5, help="passes over the steps per row (default 5)")
    args = ap.parse_args(argv)

    array = qpsteer.pyramid()
    man = qpsteer.builtin_maneuvers()["x_axis"]
    traj = qpsteer.simulate(array, QPSteering(null=NondirectionalNull()), man, method="sampled")
    n_steps = min(args.steps, len(traj.t))
    thetas = [np.array(th) for th in traj.theta[:n_steps]]
    hdots = [np.array(hd) for hd in traj.hdot[:n_steps]]

    ref_law = QPSteering(null=NondirectionalNull())
    problems = [ref_law.problem(array, th, hd) for th, hd in zip(thetas, hdots, strict=True)]
    exact = [solve_exact(p) for p in problems]
    active = sum(bool(np.any(np.abs(np.abs(x) - 2.0) <= 1e-9)) for x in exact)

    rows: dict[str, dict[str, Any]] = {}

    def law_row(label: str, law: Any, kind: str) -> None:
        rows[label] = {"kind": kind, "law": law, "times": []}

    law_row("closed-form SR + null (`sr+null`)", SRInverse(null=NondirectionalNull()), "closed")
    law_row("closed-form SR (`sr`)", SRInverse(), "closed")
    for name in available_solvers():
        law_row(f"qp-sr+null, solver={name!r}", QPSteering(null=NondirectionalNull(), solver=name), "law")
    law_row("qp-sr+null, 'osqp', refine=False", QPSteering(null=NondirectionalNull(), refine=False), "law")

    # Solver-only rows on the same problems.
    import osqp
    import qpsolvers
    from scipy import sparse

    n = 4
    tri = ref_law._tri
    indptr = ref_law._indptr
    P0 = sparse.csc_matrix((np.where(tri[0] == tri[1], 4.0, 0.5), tri[0], indptr), shape=(n, n))
    ws = osqp.OSQP()
    ws.setup(P0, np.zeros(n), sparse.identity(n, format="csc"), -2 * np.ones(n), 2 * np.ones(n),
             **{"eps_abs": 1e-8, "eps_rel": 1e-8, "check_dualgap": False, "max_iter": 10000,
                "polishing": False, "warm_starting": True, "verbose": False})  # fmt: skip

    def osqp_persistent(p: Any) -> Any:
        ws.update(Px=p.P[tri], q=p.q, l=p.lb, u=p.ub)
        return ws.solve(raise_error=False).x

    solver_calls: dict[str, Callable[[Any], Any]] = {
        "solver only: persistent OSQP update + solve": osqp_persistent,
        "solver only: qpsolvers solve_problem(osqp)": lambda p: (
            qpsolvers.solve_problem(
                p, "osqp", eps_abs=1e-8, eps_rel=1e-8, check_dualgap=False, max_iter=10000, polishing=False
            ).x
        ),
    }
    if "daqp" in qpsolvers.available_solvers:
        import daqp

        A0, sense = np.zeros((0, n)), np.zeros(n, dtype=c_int)
        solver_calls["solver only: daqp.solve"] = lambda p: daqp.solve(p.P, p.q, A0, p.ub, p.lb, sense)[0]
        solver_calls["solver only: qpsolvers solve_problem(daqp)"] = lambda p: (
            qpsolvers.solve_problem(p, "daqp").x
        )
    if "quadprog" in qpsolvers.available_solvers:
        import quadprog

        C = np.hstack((np.eye(n), -np.eye(n)))
        solver_calls["solver only: quadprog.solve_qp"] = lambda p: quadprog.solve_qp(
            p.P, -p.q, C, np.concatenate((p.lb, -p.ub)), 0
        )[0]
    for label, fn in solver_calls.items():
        rows[label] = {"kind": "solver", "fn": fn, "times": []}

    # Per-row accuracy, fallbacks and iterations from one untimed pass.
    for row in rows.values():
        errs, fallbacks, iters = [], 0, []
        if row["kind"] == "solver":
            for p, xe in zip(problems, exact, strict=True):
                x = np.asarray(row["fn"](p), dtype=float)
                errs.append(float(np.max(np.abs(x - xe))))
        else:
            law = row["law"]
            law.reset()
            for th, hd, xe in zip(thetas, hdots, exact, strict=True):
                s = law.rates(array, th, hd)
                errs.append(float(np.max(np.abs(s.theta_dot - xe))))
                fallbacks += s.fallback
                iters.append(s.iterations)
        row["err"] = max(errs)
        row["fallbacks"] = fallbacks
        row["iters"] = float(np.median(iters)) if iters else float("nan")

    clock = time.perf_counter_ns
    gc.collect()
    gc.disable()  # as timeit does: no collector pauses inside the timed steps
    for _ in range(args.repeat):
        for row in rows.values():
            times = row["times"]
            if row["kind"] == "solver":
                fn = row["fn"]
                for p in problems:
                    t0 = clock()
                    fn(p)
                    times.append(clock() - t0)
            else:
                law = row["law"]
                law.reset()
                law.rates(array, thetas[0], hdots[0])  # the workspace set-up is not a step
                for th, hd in zip(thetas, hdots, strict=True):
                    t0 = clock()
                    law.rates(array, th, hd)
                    times.append(clock() - t0)

    gc.enable()
    print(f"Machine: {machine()}")
    print(f"Steps: {n_steps} of the x_axis maneuver (qp-sr+null, sampled, dt = 0.01 s), box active on "
          f"{active}; {args.repeat} passes per row.\n")  # fmt: skip
    print("| step | median us | p99 us | max abs error vs exact, rad/s | fallbacks | median iterations |")
    print("|---|---:|---:|---:|---:|---:|")
    med = {}
    for label, row in rows.items():
        t = np.array(row["times"]) / 1e3
        med[label] = float(np.median(t))
        err = "exact (reference law)" if row["kind"] == "closed" else f"{row['err']:.1e}"
        fb = "" if row["kind"] == "solver" else str(row["fallbacks"])
        it = "" if row["kind"] != "law" else f"{row['iters']:g}"
        print(f"| {label} | {med[label]:.1f} | {np.quantile(t, 0.99):.1f} | {err} | {fb} | {it} |")

    persistent = med["qp-sr+null, solver='osqp'"]
    oneshot = med.get("qp-sr+null, solver='qpsolvers:osqp'")
    closed = med["closed-form SR + null (`sr+null`)"]
    exact_rows = {
        lb: m for lb, m in med.items()
        if rows[lb]["kind"] == "law" and rows[lb]["err"] <= 1e-5 and rows[lb]["fallbacks"] == 0
    }  # fmt: skip
    fastest = min(exact_rows, key=exact_rows.__getitem__)
    print()
    if oneshot is not None:
        ratio = oneshot / persistent
        verdict = "met" if ratio >= 8 else "NOT met"
        print(f"Target 1: persistent OSQP law step {persistent:.1f} us vs qpsolvers one-shot OSQP law step "
              f"{oneshot:.1f} us: {ratio:.1f}x faster (target >= 8x) -> {verdict}")  # fmt: skip
        s1 = med["solver only: persistent OSQP update + solve"]
        s2 = med["solver only: qpsolvers solve_problem(osqp)"]
        print(f"          solver calls alone: {s1:.1f} us vs {s2:.1f} us: {s2 / s1:.1f}x")
    ratio2 = exact_rows[fastest] / closed
    verdict = "met" if ratio2 <= 3 else "NOT met"
    print(f"Target 2: fastest exact backend law step ({fastest}) {exact_rows[fastest]:.1f} us vs closed-form "
          f"SR + null step {closed:.1f} us: {ratio2:.2f}x (target <= 3x) -> {verdict}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
