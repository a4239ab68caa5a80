"""Sweep cases per second: in one process, over a local process pool, and on a 2-worker LocalCluster.

Usage: ``python benchmarks/bench_sweep.py [--directions K] [--law NAME] [--t-end S] [--workers N]
[--batch-size B] [--batch-sizes 500,2000,5000] [--paper-2000]``. Prints markdown: for a sweep of
``--law`` (default ``sr+null``) over ``K`` Fibonacci directions (default 10,000) of 3 s at 1 N m
from zero gimbal angles, the wall time and cases per second of each execution (no output
directory, so no Parquet or figures; the goal of issue 11: 10,000 x 3 s of sr+null in under 30 s
on the 2-core machine), then the one-process rate at each of ``--batch-sizes`` (cases per
``simulate_batch`` call). ``--paper-2000 [--repeat R]`` also times ``problems/sweeps/paper_2000.toml``
(10,000 cases, five laws) with its files against its cases alone (:func:`outputs_table`).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time

import numpy as np

import qpsteer
import qpsteer.sweep
from qpsteer.sweep.mapcells import clear_map_caches
from qpsteer.sweep.spec import loads_spec

SPEC = """
name = "bench"
torque = 1.0
t_end = {t_end}
dt = 0.01
[array]
type = "pyramid"
[directions]
kind = "fibonacci"
count = {k}
[initial]
kind = "zero"
[laws."{law}"]
"""


def timed(label: str, spec: qpsteer.sweep.SweepSpec, **kwargs: object) -> tuple[str, float, float]:
    t0 = time.perf_counter()
    table = qpsteer.sweep.run(spec, progress=False, **kwargs)  # type: ignore[arg-type]
    wall = time.perf_counter() - t0
    assert table.num_rows == spec.n_cases
    return label, wall, spec.n_cases / wall


def tables(
    directions: int = 10_000,
    law: str = "sr+null",
    t_end: float = 3.0,
    workers: int = 2,
    batch_size: int | None = None,
    batch_sizes: tuple[int, ...] = (500, 2000, 5000),
    measure: bool = True,
) -> list[str]:
    """The benchmark's two tables as markdown lines (columns headed "this machine" are timings).

    ``measure=False`` runs nothing and prints the rows with ``-`` (every column but the first is a
    timing: what ``docs/_numbers.py --check`` compares).
    """
    spec = loads_spec(SPEC.format(t_end=t_end, k=directions, law=law), "bench.toml")
    labels = [
        ("one process (`workers=1`)", {"workers": 1}),
        (f"process pool, {workers} workers", {"workers": workers}),
        (
            f"Dask LocalCluster, {workers} workers (its start included)",
            {"scheduler": "local", "workers": workers},
        ),
    ]
    tm = "(this machine)"
    what = f"`{law}`, {spec.n_cases:,} directions x {t_end:g} s"
    lines = [f"| execution ({what}) | wall s {tm} | cases/s {tm} |", "|---|---:|---:|"]
    for label, kwargs in labels:
        if not measure:
            lines.append(f"| {label} | - | - |")
            continue
        _, wall, rate = timed(label, spec, batch_size=batch_size, **kwargs)  # type: ignore[arg-type]
        lines.append(f"| {label} | {wall:.1f} | {rate:.0f} |")
    lines += ["", f"| batch size (one process) | wall s {tm} | cases/s {tm} |", "|---:|---:|---:|"]
    for size in batch_sizes:
        if not measure:
            lines.append(f"| {size} | - | - |")
            continue
        _, wall, rate = timed("", spec, workers=1, batch_size=size)
        lines.append(f"| {size} | {wall:.1f} | {rate:.0f} |")
    return lines


#: The outputs :func:`outputs_table` times besides the cases: (row label, ``run_sweep`` keywords).
OUTPUTS: tuple[tuple[str, dict[str, bool]], ...] = (
    ("the whole sweep: table, summaries, figures, report", {}),
    ("without the figures (`--no-figures`): table, summaries, report", {"figures": False}),
    ("without the report (`--no-report`): table, summaries, figures", {"report": False}),
    ("table and summaries alone (`--no-figures --no-report`)", {"figures": False, "report": False}),
)


def outputs_table(spec: str = "paper_2000", repeat: int = 3, workers: int = 2) -> list[str]:
    """A shipped sweep with its files against its cases alone (issue 29's target: 1.5x), markdown.

    Each of ``repeat`` rounds runs the sweep once per row of :data:`OUTPUTS` (the whole sweep, and
    without the figures, the report or both), each into a new folder and with the figures' map
    cells found anew (:func:`~qpsteer.sweep.mapcells.clear_map_caches`, as in a new process): the cases
    (``SweepRun.compute_time``, the chunks' writing included), then the files. A row's ratio is each
    sweep's against its own cases, the median over the rounds; the baseline row is the whole
    sweep's cases. ``repeat=0`` measures nothing and prints the rows with ``-`` (what
    ``docs/_numbers.py --check`` compares).
    """
    cases: list[list[float]] = [[] for _ in OUTPUTS]
    whole: list[list[float]] = [[] for _ in OUTPUTS]
    n_cases = qpsteer.sweep.load_spec(spec).n_cases
    for _ in range(repeat):
        for i, (_, kwargs) in enumerate(OUTPUTS):
            clear_map_caches()  # each sweep finds its map cells, as a new `qpsteer sweep` does
            with tempfile.TemporaryDirectory() as out:
                result = qpsteer.sweep.run_sweep(spec, out=out, workers=workers, progress=False, **kwargs)
            cases[i].append(result.compute_time)
            whole[i].append(result.elapsed)
    tm = "(this machine)"
    lines = [
        f"| `{spec}` ({n_cases:,} cases, {workers} workers) | median s {tm} | p99 s {tm} | / cases {tm} |",
        "|---|---:|---:|---:|",
    ]
    rows = [("the cases alone (baseline)", cases[0], cases[0])]
    rows += [(label, whole[i], cases[i]) for i, (label, _) in enumerate(OUTPUTS)]
    for label, values, own in rows:
        if not values:
            lines.append(f"| {label} | - | - | - |")
            continue
        med = statistics.median(values)
        p99 = float(np.percentile(values, 99))
        # each sweep against its own cases, then the median (the machine's speed drifts between runs)
        ratio = statistics.median(v / c for v, c in zip(values, own, strict=True))
        lines.append(f"| {label} | {med:.2f} | {p99:.2f} | {ratio:.1f} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--directions", type=int, default=10_000)
    parser.add_argument("--law", default="sr+null")
    parser.add_argument("--t-end", type=float, default=3.0)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--batch-sizes", default="500,2000,5000", help="one-process runs per batch size")
    parser.add_argument("--paper-2000", action="store_true", help="also paper_2000 with its files")
    parser.add_argument("--repeat", type=int, default=3, help="runs of --paper-2000 (default: 3)")
    args = parser.parse_args()
    machine = platform.processor() or platform.machine()
    print(f"{machine}, {os.cpu_count()} cores, Python {platform.python_version()}\n")
    sizes = tuple(int(x) for x in args.batch_sizes.split(",") if x.strip())
    print("\n".join(tables(args.directions, args.law, args.t_end, args.workers, args.batch_size, sizes)))
    if args.paper_2000:
        print()
        print("\n".join(outputs_table("paper_2000", args.repeat, args.workers)))


if __name__ == "__main__":
    main()
