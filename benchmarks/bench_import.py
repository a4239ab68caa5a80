"""Start-up: ``import qpsteer`` and ``qpsteer --help`` against ``import numpy, scipy.linalg``.

Usage: ``python benchmarks/bench_import.py [--repeat 15]``. Each command runs in a fresh interpreter,
the three interleaved R times, so the ratio is measured under the same load. Prints markdown: the
median and p99 of each (seconds of wall time, interpreter start included) and the ratio of the
medians to the baseline. The integrator (``scipy.integrate``) and the plotting (matplotlib) are
imported on first use, so neither the package nor the command line's ``--help`` pays for them.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

import numpy as np

CASES = {
    "import numpy, scipy.linalg (baseline)": [sys.executable, "-c", "import numpy, scipy.linalg"],
    "import qpsteer": [sys.executable, "-c", "import qpsteer"],
    "qpsteer --help": [sys.executable, "-m", "qpsteer", "--help"],
}


def tables(repeat: int = 15) -> list[str]:
    """The benchmark's table as markdown lines (timings "this machine"; ``repeat=0``: rows only)."""
    times: dict[str, list[float]] = {name: [] for name in CASES}
    for _ in range(repeat):
        for name, cmd in CASES.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            times[name].append(time.perf_counter() - t0)
    tm = "(this machine)"
    lines = [f"| command | median s {tm} | p99 s {tm} | / baseline {tm} |", "|---|---:|---:|---:|"]
    base = statistics.median(next(iter(times.values()))) if repeat else float("nan")
    for name, values in times.items():
        if not values:
            lines.append(f"| `{name}` | - | - | - |")
            continue
        med = statistics.median(values)
        lines.append(f"| `{name}` | {med:.3f} | {np.percentile(values, 99):.3f} | {med / base:.2f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15, help="runs of each command (default: 15)")
    args = parser.parse_args(argv)
    print("\n".join(tables(args.repeat)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
