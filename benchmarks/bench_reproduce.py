"""``qpsteer reproduce`` against its own computation: the ratio the command pays for its outputs.

Usage: ``python benchmarks/bench_reproduce.py [--repeat 3]``. R times interleaved, two pairs:

- **The command as a user runs it**: a new process computes the 22 runs of ``qpsteer reproduce``
  (and the IKP) without output (:data:`RUNS_ALONE`: its start, imports and first uses included; the
  baseline), and a new process runs ``python -m qpsteer reproduce --out TMP -q``, figures, summaries
  and report included.
- **In this process** (imports and first uses paid once, before the first repetition): the same runs
  (the baseline), and the whole campaign into a temporary folder, with the figures drawn by one
  process and by one per core (``run_campaign(workers=...)``): what drawing them in parallel saves.

Prints markdown: the median and p99 of each (s) and the median over the repetitions of its ratio to
its baseline of the same repetition.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import qpsteer
from qpsteer import campaign
from qpsteer.maneuvers import PAPER_MANEUVERS

#: What a new process computes for the command's baseline: ``qpsteer reproduce``'s plan, each run
#: executed, no output (as :func:`tables` does in this process).
RUNS_ALONE = """
import qpsteer
from qpsteer import campaign
from qpsteer.maneuvers import PAPER_MANEUVERS
plan = campaign.plan_runs([qpsteer.load_maneuver(m) for m in PAPER_MANEUVERS], list(campaign.REPRODUCE_LAWS))
for planned in plan.runs:
    campaign.execute(planned)
"""


def _new_process(argv: list[str]) -> float:
    """The wall time of ``argv`` run as a new process, s (its output discarded; it must succeed)."""
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def tables(repeat: int = 3) -> list[str]:
    """The benchmark's table as markdown lines (columns headed "this machine" are timings).

    ``repeat=0`` measures nothing and prints the rows with ``-`` (what ``docs/_numbers.py --check``
    compares: the rows, not the times).
    """
    mans = [qpsteer.load_maneuver(m) for m in PAPER_MANEUVERS]
    plan = campaign.plan_runs(mans, list(campaign.REPRODUCE_LAWS))
    cores = os.cpu_count() or 1
    names = {
        "fresh": f"a new process: `qpsteer reproduce`'s {len(plan.runs)} runs alone (the command's baseline)",
        "command": "a new process: `python -m qpsteer reproduce` (imports, runs, figures, summaries, report)",
        "baseline": f"in this process: the {len(plan.runs)} runs alone (baseline)",
        "one": "in this process: the whole campaign, its figures drawn by one process after the runs",
        "all": "in this process: the same, figures drawn by one process per core as the runs finish",
    }
    # each row's baseline: the new process's runs for the command, this process's for the campaign
    against = {key: "fresh" if key in ("fresh", "command") else "baseline" for key in names}
    times: dict[str, list[float]] = {key: [] for key in names}
    for _ in range(repeat):
        times["fresh"].append(_new_process([sys.executable, "-c", RUNS_ALONE]))
        out = tempfile.mkdtemp(prefix="bench_reproduce_")
        try:
            argv = [sys.executable, "-m", "qpsteer", "reproduce", "--out", out, "-q"]
            times["command"].append(_new_process(argv))
        finally:
            shutil.rmtree(out, ignore_errors=True)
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
        ratio = statistics.median(v / b for v, b in zip(values, times[against[key]], strict=True))
        lines.append(f"| {names[key]} | {med:.2f} | {np.percentile(values, 99):.2f} | {ratio:.2f} |")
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
