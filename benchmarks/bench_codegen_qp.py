"""Per-step cost of the generated C QP law against the Python QP law, on the same states.

    python benchmarks/bench_codegen_qp.py [--repeat R] [--random N]

The states are every sample of the x_axis and corner maneuvers (each simulated once with the
Python law, sampled, dt = 0.01 s) followed by N random states (angles uniform, requests of 0.1, 1
and 3 N m: the box active on about a third). Every row steps the whole sequence in order, after a
reset, R times; each step is timed on its own. Python rows time ``law.rates(array, theta, hdot)``
(input checks, kinematics, the closed-form check, the OSQP solve and refinement, the Step); C rows
time one ``<prefix>rates`` call in a small C driver compiled with ``-O2`` (one ``clock_gettime``
pair per step, whose own cost is printed): the generated law (its active-set method started from
the closed-form rates) and, for comparison, the same source with ``-DQP_WARM_START=1`` (started
from the previous step's rates). The C rates are checked against the Python law's on every state.

Prints a markdown table (median and p99 in us, all steps and box-active steps) and the ratio
Python / C of the medians; the goal is at least 5x.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import qpsteer
from qpsteer.codegen.qp_sources import emit_qp, include_dirs

PREFIX = "bq_"

#: What both timing drivers start with: the C library headers and a monotonic clock in ns.
TIMER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}
"""

#: The timing driver: ``driver STATES OUT PASSES``; STATES holds rows of N angles and 3 torques.
DRIVER = (
    TIMER
    + r"""
#include "bq_steer.h"
#define ROW (BQ_N + 3)
int main(int argc, char **argv) {
    long count = 0, cap = 1024, p, s, passes = atol(argv[3]);
    double *st = malloc(sizeof(double) * ROW * cap), *times, *rates, *extra, empty = 0.0;
    FILE *f = fopen(argv[1], "rb"), *o;
    while (fread(st + ROW * count, sizeof(double), ROW, f) == ROW) {
        if (++count == cap) st = realloc(st, sizeof(double) * ROW * (cap *= 2));
    }
    fclose(f);
    times = malloc(sizeof(double) * passes * count);
    rates = malloc(sizeof(double) * BQ_N * count);
    extra = malloc(sizeof(double) * 3 * count);
    for (p = 0; p < passes; ++p) {
        bq_reset();
        for (s = 0; s < count; ++s) {
            double td[BQ_N], t0, t1, t2;
            bq_info info;
            t0 = now();
            t1 = now();
            bq_rates(st + ROW * s, st + ROW * s + BQ_N, 0.0, td, &info);
            t2 = now();
            times[p * count + s] = t2 - t1;
            empty += t1 - t0;
            if (p == passes - 1) {
                int j;
                for (j = 0; j < BQ_N; ++j) rates[BQ_N * s + j] = td[j];
                extra[3 * s] = info.iterations;
                extra[3 * s + 1] = info.bound_active;
                extra[3 * s + 2] = info.fallback;
            }
        }
    }
    empty /= (double)(passes * count);
    o = fopen(argv[2], "wb");
    fwrite(&empty, sizeof(double), 1, o);
    fwrite(times, sizeof(double), passes * count, o);
    fwrite(rates, sizeof(double), BQ_N * count, o);
    fwrite(extra, sizeof(double), 3 * count, o);
    fclose(o);
    return 0;
}
"""
)

#: The timing driver of OSQP's generated solver: ``osqp_driver QPS OUT PASSES``; QPS holds rows of the
#: upper triangle of P (column by column) and q of the normalised QP (box [-1, 1]^N).
OSQP_DRIVER = (
    TIMER
    + r"""
#include "osqp.h"
#include "qo_workspace.h"
#define NV @N@
#define NP (NV * (NV + 1) / 2)
int main(int argc, char **argv) {
    long count = 0, cap = 1024, p, s, passes = atol(argv[3]);
    double *st = malloc(sizeof(double) * (NP + NV) * cap), *times, *out;
    FILE *f = fopen(argv[1], "rb"), *o;
    while (fread(st + (NP + NV) * count, sizeof(double), NP + NV, f) == NP + NV) {
        if (++count == cap) st = realloc(st, sizeof(double) * (NP + NV) * (cap *= 2));
    }
    fclose(f);
    times = malloc(sizeof(double) * passes * count);
    out = malloc(sizeof(double) * (NV + 2) * count);
    for (p = 0; p < passes; ++p) {
        for (s = 0; s < count; ++s) {
            double t0 = now();
            int j;
            osqp_update_data_mat(&qo_solver, st + (NP + NV) * s, OSQP_NULL, NP, OSQP_NULL, OSQP_NULL, 0);
            osqp_update_data_vec(&qo_solver, st + (NP + NV) * s + NP, OSQP_NULL, OSQP_NULL);
            osqp_solve(&qo_solver);
            times[p * count + s] = now() - t0;
            for (j = 0; j < NV; ++j) out[(NV + 2) * s + j] = qo_solver.solution->x[j];
            out[(NV + 2) * s + NV] = (double)qo_solver.info->iter;
            out[(NV + 2) * s + NV + 1] = (double)(qo_solver.info->status_val == OSQP_SOLVED);
        }
    }
    o = fopen(argv[2], "wb");
    fwrite(times, sizeof(double), passes * count, o);
    fwrite(out, sizeof(double), (NV + 2) * count, o);
    fclose(o);
    return 0;
}
"""
)

HEADER = """#define BQ_N {n}
typedef struct {{ double particular[{n}]; double null[{n}]; double torque_error[3]; double m; double k;
    double lam; int singular; int fallback; int status; int iterations; int bound_active; }} bq_info;
int bq_rates(const double theta[{n}], const double hdot[3], double t, double theta_dot[{n}], bq_info *info);
void bq_reset(void);
"""


def states_of(law_name: str, random: int, seed: int = 7) -> tuple[qpsteer.CMGArray, np.ndarray]:
    """The maneuver samples (x_axis, corner) and ``random`` random states as rows (theta, hdot), (S, 7)."""
    rows = []
    array = None
    for name in ("x_axis", "corner"):
        man = qpsteer.load_maneuver(name)
        law = qpsteer.laws.get(law_name, **man.params_for(law_name))
        traj = qpsteer.simulate(man.array, law, man, method="sampled")
        array = man.array
        rows += [np.concatenate([th, man.hdot(float(t))]) for t, th in zip(traj.t, traj.theta)]
    assert array is not None
    rng = np.random.default_rng(seed)
    for s in rng.choice([0.1, 1.0, 3.0], size=random):
        rows.append(np.concatenate([rng.uniform(-np.pi, np.pi, array.n), rng.normal(size=3) * s]))
    return array, np.array(rows)


def run_c(
    law: Any, array: qpsteer.CMGArray, rows: np.ndarray, repeat: int, folder: Path, warm: bool, cc: str
) -> dict[str, Any]:
    """Compile the law with the driver and step ``rows`` ``repeat`` times; times in ns, rates, extras."""
    n = array.n
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{PREFIX}steer.h").write_text(HEADER.format(n=n))
    (folder / "driver.c").write_text(DRIVER)
    sources = [str(p) for p in emit_qp(law, array, folder, PREFIX)]
    exe = folder / ("driver_warm" if warm else "driver_cold")
    flags = ["-O2", "-std=c99", "-ffp-contract=off", f"-DQP_WARM_START={int(warm)}"]
    incs = [f"-I{d}" for d in include_dirs(folder)]
    subprocess.run([cc, *flags, *incs, str(folder / "driver.c"), *sources, "-o", str(exe), "-lm"], check=True)
    (folder / "states.bin").write_bytes(np.ascontiguousarray(rows, dtype="<f8").tobytes())
    out = folder / "out.bin"
    subprocess.run([str(exe), str(folder / "states.bin"), str(out), str(repeat)], check=True, timeout=600)
    data = np.frombuffer(out.read_bytes(), dtype="<f8")
    count = rows.shape[0]
    times = data[1 : 1 + repeat * count].reshape(repeat, count)
    rest = data[1 + repeat * count :]
    rates = rest[: n * count].reshape(count, n)
    extra = rest[n * count :].reshape(count, 3)
    return {"empty_ns": float(data[0]), "times": times, "rates": rates, "iterations": extra[:, 0],
            "active": extra[:, 1] > 0, "fallback": extra[:, 2] > 0}  # fmt: skip


def run_python(law: Any, array: qpsteer.CMGArray, rows: np.ndarray, repeat: int) -> dict[str, Any]:
    """Step ``rows`` with the Python law ``repeat`` times (after a reset each); times in ns and the rates."""
    n = array.n
    clock = time.perf_counter_ns
    times = np.zeros((repeat, rows.shape[0]))
    rates = np.zeros((rows.shape[0], n))
    active = np.zeros(rows.shape[0], dtype=bool)
    fallback = np.zeros(rows.shape[0], dtype=bool)
    for p in range(repeat):
        law.reset()
        for s, row in enumerate(rows):
            theta, hdot = row[:n], row[n:]
            t0 = clock()
            step = law.rates(array, theta, hdot)
            times[p, s] = clock() - t0
            rates[s], active[s] = step.theta_dot, step.bound_active
            fallback[s] |= step.fallback
    return {"times": times, "rates": rates, "active": active, "fallback": fallback}


def summary(
    law: str, row: str, times: np.ndarray, rates: np.ndarray, py: dict[str, Any], **more: Any
) -> dict[str, Any]:
    """One row of :func:`bench_qp_c`: times (passes, steps) in ns, rates against the Python law's ``py``."""
    active = py["active"]
    act = times[:, active]
    return {
        "law": law,
        "row": row,
        "steps": times.shape[1],
        "active_steps": int(active.sum()),
        "median_us": float(np.median(times)) / 1e3,
        "p99_us": float(np.quantile(times, 0.99)) / 1e3,
        "active_median_us": float(np.median(act)) / 1e3,
        "active_p99_us": float(np.quantile(act, 0.99)) / 1e3,
        "max_diff": float(np.max(np.abs(rates - py["rates"])[~py["fallback"]])),
        "python_fallbacks": int(py["fallback"].sum()),
        **more,
    }


def scaled_qps(law: Any, array: qpsteer.CMGArray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The normalised QPs (:func:`qpsteer.qp.problem.sr_scaled`) of ``rows`` (n = 4, moderate requests).

    Returns the rows ``(upper triangle of P column by column, q)`` and the exact solutions ``y``.
    """
    from qpsteer.qp import solve_exact
    from qpsteer.qp.problem import BoxQP, sr_scaled
    from qpsteer.qp.scaling import split_request

    n = array.n
    d = float(law.rate_limit)
    upper = [(i, j) for j in range(n) for i in range(j + 1)]
    out, exact = [], []
    for row in rows:
        state = array.state(row[:n])
        b, t = split_request(row[n:])
        k = law.gain(state.m / state.scale3) * array.h_ref**2
        xr = [0.0] * n if law.null is None else law.null.compute(state)[0]
        if t != 1.0:
            continue
        sq = sr_scaled(state, b, k, xr, [-d] * n, [d] * n)
        out.append([sq.Pl[i][j] for i, j in upper] + sq.ql)
        exact.append(solve_exact(BoxQP(sq.P, sq.q, -np.ones(n), np.ones(n))))
    return np.array(out), np.array(exact)


def run_osqp_codegen(
    law: Any, array: qpsteer.CMGArray, rows: np.ndarray, repeat: int, folder: Path, cc: str
) -> dict[str, Any]:
    """OSQP's generated solver (``parameters="matrices"``, the law's settings, -O2): P and q updated and
    solved warm on the box-active normalised QPs in order, ``repeat`` times; times in ns, its answers."""
    import osqp
    from scipy import sparse

    from qpsteer.qp.backends.osqp import OSQP_DEFAULTS

    n = array.n
    qps, exact = scaled_qps(law, array, rows)  # the box-active rows
    gen = folder / "osqp"
    P0 = sparse.csc_matrix(np.triu(np.full((n, n), 0.5) + n * np.eye(n)))
    solver = osqp.OSQP()
    settings = {k: v for k, v in OSQP_DEFAULTS.items()}
    solver.setup(P0, np.zeros(n), sparse.identity(n, format="csc"), -np.ones(n), np.ones(n), **settings)
    solver.codegen(str(gen), parameters="matrices", extension_name=None, prefix="qo_", force_rewrite=True)
    (gen / "driver.c").write_text(OSQP_DRIVER.replace("@N@", str(n)))
    srcs = [str(p) for p in sorted((gen / "src").glob("*.c"))] + [
        str(gen / "qo_workspace.c"),
        str(gen / "driver.c"),
    ]
    exe = gen / "osqp_driver"
    incs = ["-I", str(gen / "inc" / "public"), "-I", str(gen / "inc" / "private"), "-I", str(gen)]
    subprocess.run([cc, "-O2", *incs, *srcs, "-o", str(exe), "-lm"], check=True, capture_output=True)
    (gen / "qps.bin").write_bytes(np.ascontiguousarray(qps, dtype="<f8").tobytes())
    out = gen / "out.bin"
    subprocess.run([str(exe), str(gen / "qps.bin"), str(out), str(repeat)], check=True, timeout=600)
    data = np.frombuffer(out.read_bytes(), dtype="<f8")
    count = qps.shape[0]
    times = data[: repeat * count].reshape(repeat, count)
    res = data[repeat * count :].reshape(count, n + 2)
    return {"times": times, "y": res[:, :n], "iterations": res[:, n], "solved": res[:, n + 1] > 0,
            "exact": exact}  # fmt: skip


def bench_qp_c(
    laws: tuple[str, ...] = ("qp-sr", "qp-sr+null"),
    repeat: int = 5,
    random: int = 300,
    cc: str | None = None,
    out_dir: Path | None = None,
    osqp_codegen: bool = True,
) -> list[dict[str, Any]]:
    """Median and p99 per step of the generated C QP law and the Python QP law, on the same states.

    Args:
        laws: QP law names.
        repeat: Passes over the state sequence per row.
        random: Random states after the maneuver samples.
        cc: The C compiler (default ``cc`` or ``gcc`` on PATH).
        out_dir: Where to build (default a temporary folder).
        osqp_codegen: Also time OSQP's generated solver (``OSQP.codegen(..., parameters="matrices")``)
            on the box-active QPs (update of P and q, warm-started solve; its ``max_diff`` is against
            the exact solution, without the refinement the law adds).

    Returns:
        One dict per law and row: ``law``, ``row`` ("python", "C", "C (warm start)"),
        ``median_us``, ``p99_us``, ``active_median_us``, ``active_p99_us``, ``steps``, ``active_steps``,
        ``max_diff`` (rad/s, against the Python rates, on the steps where the Python law did not fall
        back), ``python_fallbacks`` (steps where it did in some pass: OSQP over its step budget on a
        loaded machine), ``max_iterations`` and ``empty_timer_us`` (C).
    """
    compiler = cc or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("no C compiler (cc or gcc) on PATH")
    rows_out: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(out_dir) if out_dir is not None else Path(tmp)
        for name in laws:
            array, rows = states_of(name, random)
            law = qpsteer.laws.get(name)
            py = run_python(law, array, rows, repeat)
            active = py["active"]

            rows_out.append(summary(name, "python", py["times"], py["rates"], py))
            for warm in (False, True):
                res = run_c(law, array, rows, repeat, base / f"{name}_{int(warm)}", warm, compiler)
                label = "C (warm start)" if warm else "C"
                iterations = res["iterations"]
                extra = {
                    "max_iterations": int(iterations.max()),
                    "mean_iterations": float(iterations[active].mean()),
                    "empty_timer_us": res["empty_ns"] / 1e3,
                    "same_flags": bool(np.all(res["active"] == active)),
                }
                rows_out.append(summary(name, label, res["times"], res["rates"], py, **extra))
            if osqp_codegen:
                og = run_osqp_codegen(law, array, rows[active], repeat, base / f"{name}_osqp", compiler)
                err = np.max(np.abs(og["y"] - og["exact"])) * float(law.rate_limit)
                times = og["times"]
                rows_out.append({
                    "law": name, "row": "OSQP generated (update + solve only)", "steps": times.shape[1],
                    "active_steps": times.shape[1], "median_us": float(np.median(times)) / 1e3,
                    "p99_us": float(np.quantile(times, 0.99)) / 1e3,
                    "active_median_us": float(np.median(times)) / 1e3,
                    "active_p99_us": float(np.quantile(times, 0.99)) / 1e3,
                    "max_diff": float(err), "max_iterations": int(og["iterations"].max()),
                    "mean_iterations": float(og["iterations"].mean()), "solved": int(og["solved"].sum()),
                })  # fmt: skip
    return rows_out


def tables(repeat: int = 5, random: int = 300) -> list[str]:
    """The benchmark's table as markdown lines (columns headed "this machine" are timings)."""
    rows = bench_qp_c(repeat=repeat, random=random)
    tm = "(this machine)"
    lines = [
        f"| law | row | steps (box active) | median us {tm} | p99 us {tm} | box active: median {tm} "
        f"| p99 {tm} | max diff rad/s | iterations (mean when active, max) |",
        "|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        its = f"{r['mean_iterations']:.2f}, {r['max_iterations']}" if "max_iterations" in r else ""
        lines.append(
            f"| {r['law']} | {r['row']} | {r['steps']} ({r['active_steps']}) | {r['median_us']:.3f} "
            f"| {r['p99_us']:.3f} | {r['active_median_us']:.3f} | {r['active_p99_us']:.3f} "
            f"| {r['max_diff']:.2g} | {its} |"
        )
    lines += [
        "",
        f"| law | Python / C, median {tm} | box active {tm} | goal | met {tm} |",
        "|---|---:|---:|---|---|",
    ]
    for name in dict.fromkeys(r["law"] for r in rows):
        py = next(r for r in rows if r["law"] == name and r["row"] == "python")
        c = next(r for r in rows if r["law"] == name and r["row"] == "C")
        ratio, active = py["median_us"] / c["median_us"], py["active_median_us"] / c["active_median_us"]
        met = "yes" if min(ratio, active) >= 5 else "no"
        lines.append(f"| {name} | {ratio:.0f}x | {active:.0f}x | >= 5x | {met} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="passes over the states per row (default 5)")
    ap.add_argument("--random", type=int, default=300, help="random states after the maneuvers (default 300)")
    args = ap.parse_args(argv)
    rows = bench_qp_c(repeat=args.repeat, random=args.random)
    print("| law | row | steps (box active) | median us | p99 us | active median | active p99 | "
          "max diff rad/s | iterations (mean active, max) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        its = f"{r['mean_iterations']:.2f}, {r['max_iterations']}" if "max_iterations" in r else ""
        print(f"| {r['law']} | {r['row']} | {r['steps']} ({r['active_steps']}) | {r['median_us']:.3f} | "
              f"{r['p99_us']:.3f} | {r['active_median_us']:.3f} | {r['active_p99_us']:.3f} | "
              f"{r['max_diff']:.2g} | {its} |")  # fmt: skip
    for name in dict.fromkeys(r["law"] for r in rows):
        py = next(r for r in rows if r["law"] == name and r["row"] == "python")
        c = next(r for r in rows if r["law"] == name and r["row"] == "C")
        print(f"{name}: Python / C median {py['median_us'] / c['median_us']:.0f}x, box active "
              f"{py['active_median_us'] / c['active_median_us']:.0f}x, p99 {py['p99_us'] / c['p99_us']:.0f}x "
              f"(goal >= 5x); C timer pair {c['empty_timer_us'] * 1e3:.0f} ns (included); Python fell back "
              f"on {py['python_fallbacks']} steps (excluded from max diff)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
