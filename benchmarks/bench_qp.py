"""Per-step cost of the QP steering law against the closed-form SR law, on a real maneuver.

    python benchmarks/bench_qp.py [--steps N] [--repeat R]

The step sequence is the x_axis maneuver from zero gimbal angles, simulated once with ``qp-sr+null``
(sampled, dt = 0.01 s, so the rate box is active on part of it). Every row then evaluates the same
sequence of (theta, hdot) in order, after a reset, R times; the rows are interleaved per
repetition so background load hits them alike. Law rows time ``law.rates(...)`` (input checks,
kinematics, the closed-form check, QP set-up, solve, refinement, Step); backend rows time
``backend._solve(P, q, lb, ub)`` alone (``qpsteer.qp.backends``: the solver call the law makes, without
the input checks of the public ``backend.solve``) on the QP of the box-active steps.
The "native frame" rows are ``qpsteer.codegen.NativeQPSteering``, the same law (the same rates,
bit for bit) with its step around the solver compiled; it is compiled before any step is timed.

Prints a markdown table of median and p99 microseconds per step, over all steps and split by
whether the box is active (the closed-form ``sr+null`` rates exceed 2 rad/s) or inactive (they stay
within it), the accuracy against the exact solution (``qpsteer.qp.solve_exact``), and the target
ratios, each measured in this one run against the closed-form ``sr+null`` step on the same states
(:data:`TARGETS`). :func:`tables` returns both tables; ``docs/_numbers.py``'s ``qp-bench`` block
quotes them (columns headed "this machine" are timings, the others results).
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import subprocess
import sys
import time
import warnings
from typing import Any

import numpy as np

import qpsteer
from qpsteer.codegen.frame import NativeQPSteering
from qpsteer.laws import NondirectionalNull, SRInverse
from qpsteer.laws.qp import BOX_INACTIVE, QPSteering
from qpsteer.qp import available_solvers, make_backend, solve_exact

warnings.filterwarnings("ignore")

CLOSED = "closed-form SR + null (`sr+null`)"
#: The rows of the QP law with its step around the solver compiled (qpsteer.codegen.frame).
NATIVE = "qp-sr+null native frame (`NativeQPSteering`)"


def machine() -> str:
    try:
        cpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        model = next(
            (ln.split(":", 1)[1].strip() for ln in cpu.splitlines() if ln.startswith("Model name")), "?"
        )
    except OSError:
        model = platform.processor() or "?"
    return f"{model}, {os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}"


def us(times: np.ndarray) -> tuple[float, float]:
    """Median and p99 of times in ns, in us."""
    if times.size == 0:
        return float("nan"), float("nan")
    return float(np.median(times)) / 1e3, float(np.quantile(times, 0.99)) / 1e3


#: The ratios ``tables`` checks: (which steps, the law's row, the column, the largest ratio to the
#: closed-form ``sr+null`` step on the same states). Box inactive: the QP law's closed-form check;
#: box active: issue 29's targets (OSQP within 3x, DAQP within 2x).
TARGETS = (
    ("box inactive", "qp-sr+null, solver='osqp'", 1, 1.5),
    ("box active", "qp-sr+null, solver='osqp'", 2, 3.0),
    ("box active", "qp-sr+null, solver='daqp'", 2, 2.0),
    ("box inactive", f"{NATIVE}, solver='osqp'", 1, 1.5),
    ("box active", f"{NATIVE}, solver='osqp'", 2, 3.0),
    ("box active", f"{NATIVE}, solver='daqp'", 2, 2.0),
)


def _rows() -> dict[str, dict[str, Any]]:
    rows: dict[str, dict[str, Any]] = {}
    rows[CLOSED] = {"kind": "closed", "law": SRInverse(null=NondirectionalNull())}
    rows["closed-form SR (`sr`)"] = {"kind": "closed", "law": SRInverse()}
    for name in available_solvers():
        rows[f"qp-sr+null, solver={name!r}"] = {
            "kind": "law",
            "law": QPSteering(null=NondirectionalNull(), solver=name),
        }
    rows["qp-sr+null, 'osqp', refine=False"] = {
        "kind": "law",
        "law": QPSteering(null=NondirectionalNull(), refine=False),
    }
    for name in ("osqp", "daqp"):
        if name in available_solvers():
            law = NativeQPSteering(null=NondirectionalNull(), solver=name)
            why = law.prepare(qpsteer.pyramid())  # compiled (or loaded) before any step is timed
            label = f"{NATIVE}, solver={name!r}" + ("" if why is None else " (in Python: no compiler)")
            rows[label] = {"kind": "law", "law": law}
    for name in available_solvers():
        rows[f"backend only: {name}"] = {"kind": "backend", "backend": make_backend(name)}
    for row in rows.values():
        row["times"] = []
    return rows


def _accuracy(
    rows: dict[str, dict[str, Any]], array: Any, thetas: list, hdots: list, problems: list, active: Any
) -> None:
    """Per-row accuracy, fallbacks, iterations and closed-form (solver-free) steps: one untimed pass."""
    exact = [solve_exact(p) for p in problems]
    active_problems = [p for p, a in zip(problems, active, strict=True) if a]
    for row in rows.values():
        errs, fallbacks, iters, fast = [], 0, [], 0
        if row["kind"] == "backend":
            for p in active_problems:
                res = row["backend"].solve(p.P, p.q, p.lb, p.ub)
                errs.append(float(np.max(np.abs(np.asarray(res.x) - solve_exact(p)))))
        else:
            law = row["law"]
            law.reset()
            for th, hd, xe in zip(thetas, hdots, exact, strict=True):
                s = law.rates(array, th, hd)
                errs.append(float(np.max(np.abs(s.theta_dot - xe))))
                fallbacks += s.fallback
                fast += s.status == BOX_INACTIVE
                if s.status != BOX_INACTIVE:
                    iters.append(s.iterations)
        row.update(err=max(errs), fallbacks=fallbacks, fast=fast,
                   iters=float(np.median(iters)) if iters else float("nan"))  # fmt: skip


def _time(
    rows: dict[str, dict[str, Any]], array: Any, thetas: list, hdots: list, active_problems: list, repeat: int
) -> None:
    clock = time.perf_counter_ns
    gc.collect()
    gc.disable()  # as timeit does: no collector pauses inside the timed steps
    try:
        for _ in range(repeat):
            for row in rows.values():
                times = row["times"]
                if row["kind"] == "backend":
                    backend = row["backend"]
                    backend.reset()
                    for p in active_problems:
                        t0 = clock()
                        backend._solve(p.P, p.q, p.lb, p.ub)
                        times.append(clock() - t0)
                else:
                    law = row["law"]
                    law.reset()
                    law.rates(array, thetas[0], hdots[0])  # the workspace set-up is not a step
                    law.reset()
                    for th, hd in zip(thetas, hdots, strict=True):
                        t0 = clock()
                        law.rates(array, th, hd)
                        times.append(clock() - t0)
    finally:
        gc.enable()


def tables(steps: int = 300, repeat: int = 5) -> list[str]:
    """The per-step table and the targets table (a blank line between them), measured now."""
    array = qpsteer.pyramid()
    man = qpsteer.builtin_maneuvers()["x_axis"]
    traj = qpsteer.simulate(array, QPSteering(null=NondirectionalNull()), man, method="sampled")
    n_steps = min(steps, len(traj.t))
    thetas = [np.array(th) for th in traj.theta[:n_steps]]
    hdots = [np.array(hd) for hd in traj.hdot[:n_steps]]
    closed_law = SRInverse(null=NondirectionalNull())
    active = np.array([np.max(np.abs(closed_law.rates(array, th, hd).theta_dot)) > 2.0
                       for th, hd in zip(thetas, hdots, strict=True)])  # fmt: skip
    ref_law = QPSteering(null=NondirectionalNull())
    problems = [ref_law.box_qp(array, th, hd) for th, hd in zip(thetas, hdots, strict=True)]
    rows = _rows()
    _accuracy(rows, array, thetas, hdots, problems, active)
    _time(rows, array, thetas, hdots, [p for p, a in zip(problems, active, strict=True) if a], repeat)
    mask = np.tile(active, repeat)
    tm = "(this machine)"
    lines = [
        f"| step ({n_steps} steps, box active on {int(active.sum())}) | all: median us {tm} | p99 {tm} "
        f"| box inactive: median {tm} | p99 {tm} | box active: median {tm} | p99 {tm} "
        "| max abs error vs exact, rad/s | fallbacks | solver-free steps | median iterations |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    med: dict[str, tuple[float, float, float]] = {}
    for label, row in rows.items():
        t = np.array(row["times"], dtype=float)
        if row["kind"] == "backend":
            cells = ["", "", "", "", *(f"{v:.1f}" for v in us(t))]
            extra = ["", "", ""]
        else:
            cells = [f"{v:.1f}" for v in (*us(t), *us(t[~mask]), *us(t[mask]))]
            med[label] = (us(t)[0], us(t[~mask])[0], us(t[mask])[0])
            extra = [str(row["fallbacks"]), str(row["fast"]),
                     "" if row["kind"] == "closed" else f"{row['iters']:g}"]  # fmt: skip
        err = "(reference law)" if row["kind"] == "closed" else f"{row['err']:.1e}"
        lines.append(f"| {label} | {' | '.join(cells)} | {err} | {' | '.join(extra)} |")
    lines += [
        "",
        f"| steps | law | median us {tm} | closed-form `sr+null` us {tm} | ratio {tm} | target | met {tm} |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for what, label, col, limit in TARGETS:
        if label not in med:
            lines.append(f"| {what} | {label} (not installed) | | | | <= {limit:g}x | |")
            continue
        ref = med[CLOSED][col]
        ratio = med[label][col] / ref
        lines.append(
            f"| {what} | {label} | {med[label][col]:.1f} | {ref:.1f} | {ratio:.2f}x | <= {limit:g}x "
            f"| {'yes' if ratio <= limit else 'no'} |"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300, help="steps taken from the maneuver (default 300)")
    ap.add_argument("--repeat", type=int, default=5, help="passes over the steps per row (default 5)")
    args = ap.parse_args(argv)
    print(f"Machine: {machine()}\n")
    print("\n".join(tables(args.steps, args.repeat)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
