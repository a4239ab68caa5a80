"""``qpsteer reproduce`` against its own computation: the ratio the command pays for its outputs.

Usage: ``python benchmarks/bench_reproduce.py [--repeat 3]``. In one process, R times interleaved:
the 22 runs of ``qpsteer reproduce`` (and the IKP) computed without output (the baseline), and the
whole campaign with its figures, summaries and report into a temporary folder, with the figures
drawn by one process and by one per core (``run_campaign(workers=...)``). Prints markdown:
the median and p99 of each (s) and the median over the repetitions of its ratio to the same
repetition's baseline.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time

import numpy as np

import qpsteer
from qpsteer import campaign
from qpsteer.maneuvers import PAPER_MANEUVERS


def tables(repeat: int = 3) -> list[str]:
    """The benchmark's table as markdown lines (columns headed "this machine" are timings).

    ``repeat=0`` measures nothing and prints the rows with ``-`` (what ``docs/_numbers.py --check``
    compares: the rows, not the times).
    """
    mans = [qpsteer.load_maneuver(m) for m in PAPER_MANEUVERS]
    plan = campaign.plan_runs(mans, list(campaign.REPRODUCE_LAWS))
    cores = os.cpu_count() or 1
    names = {
        "baseline": f"`qpsteer reproduce`'s {len(plan.runs)} runs alone (baseline)",
        "one": "the whole campaign, its figures drawn by one process after the runs",
        "all": "the same, figures drawn by one process per core as the runs finish (what `reproduce` does)",
    }
    times: dict[str, list[float]] = {key: [] for key in names}
    for _ in range(repeat):
        t0 = time.perf_counter()
        for planned in plan.runs:
            campaign.execute(planned)
        times["baseline"].append(time.perf_counter() - t0)
        for workers, key in ((1, "one"), (cores, "all")):
            out = tempfile.mkdtemp(prefix="bench_reproduce_")
            try:
                t0 = time.perf_counter()
                campaign.run_campaign(plan, out, workers=workers)
                times[key].append(time.perf_counter() - t0)
            finally:
                shutil.rmtree(out, ignore_errors=True)
    tm = "(this machine)"
    lines = [f"| step | median s {tm} | p99 s {tm} | / baseline {tm} |", "|---|---:|---:|---:|"]
    for key, values in times.items():
        if not values:
            lines.append(f"| {names[key]} | - | - | - |")
            continue
        med = statistics.median(values)
        # each repetition against its own baseline (measured just before it), then the median: the
        # machine's speed drifts over a minute, and a ratio of two medians would carry the drift
        ratio = statistics.median(v / b for v, b in zip(values, times["baseline"], strict=True))
        lines.append(f"| {names[key]} | {med:.2f} | {np.percentile(values, 99):.2f} | {ratio:.1f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="repetitions (default: 3)")
    args = parser.parse_args(argv)
    print("\n".join(tables(args.repeat)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
