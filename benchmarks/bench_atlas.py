"""Time of the singular-surface atlas (qpsteer.model.atlas.singular_surfaces), and of writing its files.

Usage: ``python benchmarks/bench_atlas.py [--directions N] [--repeat R] [--no-files]``. Prints markdown:

- median and p99 seconds of ``singular_surfaces(array, N)`` over ``R`` repeats (after one warm-up
  call) for the 54.73 deg pyramid (16 sign sets) and a six-CMG cone at 60 deg (64 sign sets), with
  the number of states (the counts of each kind are ``docs/_numbers.py``'s ``atlas`` block);
- the time of ``write_atlas`` (two figures, ``atlas.npz`` and ``report.html``) for the pyramid's
  atlas, ``R`` times, each after computing that atlas: the ratio is the median of each round's
  against its own computation.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time

import numpy as np

import qpsteer
from qpsteer.maneuvers import load_array
from qpsteer.model.atlas import singular_surfaces
from qpsteer.plots.atlas import write_atlas


def atlas_times(
    array: qpsteer.CMGArray, n_directions: int, repeat: int
) -> tuple[np.ndarray, dict[str, int], int]:
    """Seconds per ``singular_surfaces`` call (``repeat`` calls after a warm-up), the counts and the size."""
    s = singular_surfaces(array, n_directions)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        singular_surfaces(array, n_directions)
        times.append(time.perf_counter() - t0)
    return np.array(times), s.counts(), len(s)


#: The arrays timed (``--array`` specs, :func:`qpsteer.maneuvers.load_array`).
ARRAYS = ("pyramid", "cone:6,beta_deg=60")


def tables(
    n_directions: int = 20_000, repeat: int = 5, files: bool = True, arrays: tuple[str, ...] = ARRAYS
) -> list[str]:
    """The benchmark's tables as markdown lines (columns headed "this machine" are timings)."""
    tm = "(this machine)"
    lines = [
        f"| array | sign sets | states | median s {tm} | p99 s {tm} |",
        "|---|---:|---:|---:|---:|",
    ]
    for spec in arrays:
        arr, where = load_array(spec)
        t, _, size = atlas_times(arr, n_directions, repeat)
        lines.append(
            f"| `{where}` | {2**arr.n} | {size:,} | {np.median(t):.3f} | {np.percentile(t, 99):.3f} |"
        )
    if files:
        walls, ratios, written = [], [], []
        for _ in range(max(1, repeat)):
            # each round: the atlas computed, then its files written; the ratio is the round's own
            # (the machine's speed drifts between rounds, and the computation varies 2x call to call)
            t0 = time.perf_counter()
            s = singular_surfaces(qpsteer.pyramid(), n_directions, label="54.73 deg pyramid")
            base = time.perf_counter() - t0
            with tempfile.TemporaryDirectory() as out:
                t0 = time.perf_counter()
                written = write_atlas(s, out)
                walls.append(time.perf_counter() - t0)
            ratios.append(walls[-1] / base)
        lines += [
            "",
            f"| `write_atlas` of the pyramid's atlas | files | median s {tm} | p99 s {tm} "
            f"| / computing the atlas {tm} |",
            "|---|---:|---:|---:|---:|",
            f"| two figures at dpi 100 (one process each), `atlas.npz` and `report.html` meanwhile "
            f"| {len(written)} | {np.median(walls):.2f} | {np.percentile(walls, 99):.2f} "
            f"| {np.median(ratios):.1f} |",
        ]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--directions", type=int, default=20_000, help="Fibonacci directions (default 20000)")
    parser.add_argument("--repeat", type=int, default=5, help="timed calls per array (default 5)")
    parser.add_argument("--no-files", action="store_true", help="skip timing write_atlas")
    args = parser.parse_args(argv)
    print(
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
        f"numpy {np.__version__}"
    )
    print(f"\n### singular_surfaces, {args.directions} directions, {args.repeat} calls after a warm-up\n")
    print("\n".join(tables(args.directions, args.repeat, not args.no_files)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
