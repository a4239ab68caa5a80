"""Batched steering laws: state evaluations per second of ``law.rates_batch`` against a per-call loop.

Usage: ``python benchmarks/bench_batch.py [--quick] [--sizes 1000,10000,100000] [--loop 3000]``.
Prints a markdown table, one row per registered law, all measured in this one run:

- ``loop us``: the mean cost of one ``law.rates(array, theta, hdot)`` call over ``--loop`` states
  (a user's Python loop over states), and the evaluations per second it gives;
- ``batch N``: evaluations per second of one ``law.rates_batch`` call on N states (best of
  ``--repeat``); the laws that loop (``vectorized`` False: dsea, extended-jacobian, qp-mpc) are
  timed at the smallest N only, and over at most 300 loop steps;
- ``ratio``: batched evaluations per second at the largest N over the loop's;
- ``kernel``: what evaluated the batch (``StepBatch.kernel``): ``c`` (the compiled kernel of
  ``qpsteer.native``), ``numpy`` or ``loop``. The laws the kernel computes get a second row with it
  disabled (``kernel`` numpy), so both paths are measured in the same run.

States: gimbal angles uniform in [-pi, pi), torque requests of 1 N m in uniformly random
directions, on the unit pyramid (the timed laws at t = 0.3 s); the QP laws get a second row at
``--qp-torque`` N m (default 4), where their rate box is active on most states. ``--quick`` is a smoke run
(N = 1000 and 10000, 300 loop steps): its numbers are not measurements.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import qpsteer
from qpsteer import native

#: The laws the compiled kernel computes: timed a second time with it disabled (the numpy path).
NATIVE_LAWS = ("mp", "sr", "null", "sr+null")
QUICK_SIZES = (1000, 10000)
SIZES = (1000, 10000, 100000)


def states(n: int, N: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """N random gimbal states (rad) and unit torque requests (N m)."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-np.pi, np.pi, (N, n))
    hdot = rng.normal(size=(N, 3))
    return theta, hdot / np.linalg.norm(hdot, axis=1, keepdims=True)


def loop_rate(law, array, theta, hdot, t: float) -> float:
    """Per-call evaluations per second: one ``law.rates`` per state, in a Python loop."""
    law.reset()
    t0 = time.perf_counter()
    for i in range(theta.shape[0]):
        law.rates(array, theta[i], hdot[i], t)
    return theta.shape[0] / (time.perf_counter() - t0)


def batch_rate(law, array, theta, hdot, t: float, repeat: int) -> tuple[float, object]:
    """Batched evaluations per second (best of ``repeat`` calls) and the last StepBatch."""
    best, out = np.inf, None
    for _ in range(repeat):
        law.reset()
        t0 = time.perf_counter()
        out = law.rates_batch(array, theta, hdot, t)
        best = min(best, time.perf_counter() - t0)
    return theta.shape[0] / best, out


def tables(
    sizes: tuple[int, ...] = SIZES,
    n_loop: int = 3000,
    repeat: int = 3,
    names: list[str] | None = None,
    qp_torque: float = 4.0,
) -> list[str]:
    """The benchmark's table as markdown lines (columns headed "this machine" are timings)."""
    names = names or qpsteer.laws.available()
    array = qpsteer.pyramid()
    t = 0.3
    theta, unit = states(array.n, max(sizes))
    tm = "(this machine)"
    head = " | ".join(f"batch N={N:,} /s {tm}" for N in sizes)
    lines = [
        f"| law | kernel | loop us {tm} | loop /s {tm} | {head} | ratio {tm} | box active |",
        "|---|---|---:|---:|" + "---:|" * len(sizes) + "---:|---:|",
    ]
    rows = [(name, 1.0, True) for name in names]
    rows += [(name, qp_torque, True) for name in names if name.startswith("qp")]
    rows += [(name, 1.0, False) for name in names if name in NATIVE_LAWS and native.available()]
    try:
        for name, torque, use_native in rows:
            native.ENABLED = use_native
            law = qpsteer.laws.get(name)
            hdot = unit * torque
            cells, last, active, kernel, slow = [], np.nan, "", "loop", False
            for N in sizes:
                if slow:  # a loop inside rates_batch (StepBatch.vectorized False): the smallest N only
                    cells.append("-")
                    continue
                rate, out = batch_rate(law, array, theta[:N], hdot[:N], t, repeat)
                kernel, slow = out.kernel, not out.vectorized
                cells.append(f"{rate:,.0f}")
                last = rate
                if name.startswith("qp"):
                    active = f"{100 * np.mean(out.status != 'closed-form (box inactive)'):.0f} %"
            per_s = loop_rate(law, array, theta[: min(n_loop, 300) if slow else n_loop], hdot, t)
            label = name if torque == 1.0 else f"{name} ({torque:g} N m)"
            loop = f"{1e6 / per_s:.1f} | {per_s:,.0f}"
            lines.append(
                f"| {label} | {kernel} | {loop} | "
                + " | ".join(cells)
                + f" | {last / per_s:.0f} | {active} |"
            )
    finally:
        native.ENABLED = True
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small smoke run (not a measurement)")
    parser.add_argument("--sizes", default=None, help="comma-separated batch sizes N")
    parser.add_argument("--loop", type=int, default=None, help="per-call steps timed per law")
    parser.add_argument("--repeat", type=int, default=3, help="batched calls per size (best taken)")
    parser.add_argument(
        "--laws", default=None, help="comma-separated law names (default: every registered law)"
    )
    parser.add_argument("--qp-torque", type=float, default=4.0, help="N m of the QP laws' second row")
    parser.add_argument("--no-sweep", action="store_true", help="skip the sweep cases-per-second part")
    args = parser.parse_args()
    sizes = (
        tuple(int(s) for s in args.sizes.split(",")) if args.sizes else (QUICK_SIZES if args.quick else SIZES)
    )
    n_loop = args.loop or (300 if args.quick else 3000)
    print(
        f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"numpy {np.__version__}; load average {os.getloadavg()[0]:.2f} at start"
    )
    print(
        f"States: unit pyramid, uniform angles, 1 N m requests; loop {n_loop} steps; best of {args.repeat}\n"
    )
    print(native.status() + "\n")
    names = args.laws.split(",") if args.laws else None
    print("\n".join(tables(sizes, n_loop, args.repeat, names, args.qp_torque)))
    if not args.no_sweep:
        sweep_rates(2_000 if not args.quick else 100, os.cpu_count() or 1)
    print(f"\nload average {os.getloadavg()[0]:.2f} at the end")


def sweep_rates(directions: int, workers: int) -> None:
    """Sweep cases per second (sr+null, 3 s): one process, a process pool, a 2-worker LocalCluster."""
    from bench_sweep import SPEC, loads_spec, timed  # the sweep benchmark's spec and timer

    spec = loads_spec(SPEC.format(t_end=3.0, k=directions, law="sr+null"), "bench.toml")
    runs = [
        timed("one process", spec, workers=1),
        timed(f"process pool, {workers} workers", spec, workers=workers),
        timed(
            f"Dask LocalCluster, {workers} workers (start included)", spec, scheduler="local", workers=workers
        ),
    ]
    print(f"\nsweep of sr+null, {spec.n_cases} directions x 3 s (benchmarks/bench_sweep.py for more)\n")
    print("| execution | wall s | cases/s |")
    print("|---|---:|---:|")
    for label, wall, rate in runs:
        print(f"| {label} | {wall:.1f} | {rate:.0f} |")


if __name__ == "__main__":
    main()
