"""Plan a maneuver offline before flight: the global IKP against the local steering laws.

Solves the global inverse kinematic problem (exact momentum at every sample, gimbal rates within
the limit, smallest singularity measure maximised) for a maneuver, runs the local laws on the same
maneuver, and writes a figure and a comparison table::

    python examples/offline_trajectory.py --problem x_axis --out results/offline
    python examples/offline_trajectory.py --problem my_maneuver.toml --samples 151
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from qpsteer import load_maneuver
from qpsteer.laws import COMPARISON_LAWS
from qpsteer.offline import optimize_maneuver


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--problem", default="x_axis", help="built-in maneuver name or a problem TOML file (default x_axis)"
    )
    parser.add_argument(
        "--out", default="results/offline", type=Path, help="output directory (default results/offline)"
    )
    parser.add_argument(
        "--samples",
        type=int,
        default=None,
        help="IKP samples (default: the maneuver's dt grid, 301 for x_axis)",
    )
    parser.add_argument(
        "--rate-limit",
        type=float,
        default=None,
        help="gimbal rate limit, rad/s (default: the problem file's rate_limit, 2 for the built-in ones)",
    )
    parser.add_argument(
        "--laws",
        default=None,
        help=f"comma-separated local laws (default {','.join(COMPARISON_LAWS)})",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress messages")
    args = parser.parse_args(argv)

    maneuver = load_maneuver(args.problem)
    laws = args.laws.split(",") if args.laws else None
    progress = None if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    optimize_maneuver(
        maneuver, args.out, laws=laws, progress=progress, n_samples=args.samples, rate_limit=args.rate_limit
    )
    print((args.out / "optimize_summary.md").read_text(encoding="utf-8"))
    print(
        f"wrote {args.out}/optimize_summary.md, optimize_summary.csv, "
        f"optimize_{maneuver.name}.png, ikp_{maneuver.name}.csv"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
