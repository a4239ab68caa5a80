"""``qpsteer reproduce`` against its own computation: the ratio the command pays for its outputs.

Usage: ``python benchmarks/bench_reproduce.py [--repeat 3]``. In one process, R times interleaved:
the 22 runs of ``qpsteer reproduce`` (and the IKP) computed without output (the baseline), and the
whole campaign with its figures, summaries and report into a temporary folder, with the figures
drawn by one process and by one per core (:func:`qpsteer.campaign.draw_figures`). Prints markdown:
the median and p99 of each (s) and the ratio to the baseline.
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


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="repetitions (default: 3)")
    args = parser.parse_args(argv)
    mans = [qpsteer.load_maneuver(m) for m in PAPER_MANEUVERS]
    plan = campaign.plan_runs(mans, list(campaign.REPRODUCE_LAWS))
    times: dict[str, list[float]] = {"baseline: the runs alone": [], "reproduce, figures in 1 process": []}
    cores = os.cpu_count() or 1
    times[f"reproduce, figures in {cores} processes"] = []
    real = campaign.draw_figures
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        for planned in plan.runs:
            campaign.execute(planned)
        times["baseline: the runs alone"].append(time.perf_counter() - t0)
        for workers, name in (
            (1, "reproduce, figures in 1 process"),
            (cores, f"reproduce, figures in {cores} processes"),
        ):
            out = tempfile.mkdtemp(prefix="bench_reproduce_")
            campaign.draw_figures = lambda jobs, w=workers: real(jobs, workers=w)  # type: ignore[misc]
            try:
                t0 = time.perf_counter()
                campaign.run_campaign(plan, out)
                times[name].append(time.perf_counter() - t0)
            finally:
                campaign.draw_figures = real
                shutil.rmtree(out, ignore_errors=True)
    base = statistics.median(times["baseline: the runs alone"])
    print("| step | median s | p99 s | / baseline |")
    print("|---|---:|---:|---:|")
    for name, values in times.items():
        med = statistics.median(values)
        print(f"| {name} | {med:.2f} | {np.percentile(values, 99):.2f} | {med / base:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
