"""Time of the singular-surface atlas (qpsteer.model.atlas.singular_surfaces), and of writing its files.

Usage: ``python benchmarks/bench_atlas.py [--directions N] [--repeat R] [--no-files]``. Prints markdown:

- median and p99 seconds of ``singular_surfaces(array, N)`` over ``R`` repeats (after one warm-up
  call) for the 54.73 deg pyramid (16 sign sets) and a six-CMG cone (64 sign sets), with the number
  of states and the count of each kind;
- the time of ``write_atlas`` (two figures and ``atlas.npz``) for the pyramid's atlas, once.
"""

from __future__ import annotations

import argparse
import math
import platform
import tempfile
import time

import numpy as np

import qpsteer
from qpsteer.model.atlas import singular_surfaces
from qpsteer.plots.atlas import write_atlas


def six_cmg_cone(beta_deg: float = 60.0) -> qpsteer.CMGArray:
    """Six CMGs, gimbal axes equally spaced in azimuth at ``beta_deg`` from z (as tests/conftest.py)."""
    b = math.radians(beta_deg)
    gimbal, rotor = [], []
    for i in range(6):
        a = 2 * math.pi * i / 6
        gimbal.append([math.sin(b) * math.cos(a), math.sin(b) * math.sin(a), math.cos(b)])
        rotor.append([-math.sin(a), math.cos(a), 0.0])
    return qpsteer.CMGArray(gimbal, rotor, 1.0)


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
    print("| array | sign sets | states | median s | p99 s | external | elliptic | hyperbolic | degenerate |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, arr in (("pyramid 54.73 deg", qpsteer.pyramid()), ("six-CMG cone 60 deg", six_cmg_cone())):
        t, counts, size = atlas_times(arr, args.directions, args.repeat)
        print(
            f"| {name} | {2**arr.n} | {size:,} | {np.median(t):.3f} | {np.percentile(t, 99):.3f} | "
            + " | ".join(f"{counts[k]:,}" for k in ("external", "elliptic", "hyperbolic", "degenerate"))
            + " |"
        )
    if not args.no_files:
        s = singular_surfaces(qpsteer.pyramid(), args.directions, label="54.73 deg pyramid")
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            written = write_atlas(s, out)
            wall = time.perf_counter() - t0
        print(
            f"\nwrite_atlas (pyramid, {len(written)} files: figures at dpi 100 and atlas.npz): {wall:.2f} s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
