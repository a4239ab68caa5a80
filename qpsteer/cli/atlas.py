"""``qpsteer atlas [SPEC]``: the singular surfaces of an array (figures and data)."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import qpsteer
from qpsteer.cli.common import (
    EXIT_OK,
    add_array_option,
    add_figure_options,
    log,
    progress_stream,
    writable_dir,
)
from qpsteer.errors import ParameterError, QpsteerError
from qpsteer.maneuvers import load_array, load_maneuver
from qpsteer.model.array import describe_array, failure_note
from qpsteer.model.atlas import MAX_STATES

EPILOG = (
    "exit status:\n  0  the atlas was written\n"
    "  2  bad input: an array spec, file or option that is "
    "not valid, an\n     output directory that cannot be written\n\noutput files in --out: atlas_3d.<fmt>, "
    "atlas_cuts.<fmt>, atlas.npz (every singular state: points,\ndirections, signs, angles, kind, m), "
    "report.html with plotly.min.js (turn, toggle and cut\nthe surfaces in a browser; "
    "--no-report leaves it out).\n"
)

__all__ = ["EPILOG", "cmd_atlas", "register"]


def _start_state(target: str | None, array: Any) -> Any:
    """The problem file's ``theta0`` when the target is a maneuver with this array, else None."""
    if target is None:
        return None
    try:
        man = load_maneuver(target)
    except QpsteerError:
        return None  # an array spec, a sweep or an attitude problem: zero angles
    return man.theta0 if man.array.n == array.n else None


def cmd_atlas(args: argparse.Namespace) -> int:
    """``qpsteer atlas``: the singular surfaces of an array (figures and NPZ)."""
    from qpsteer.plots.atlas import run_atlas

    if args.directions < 1:
        raise ParameterError(f"--directions must be an integer >= 1, got {args.directions}")
    if args.array is not None and args.target is not None:
        raise ParameterError(
            f"give the array once: ARRAY_OR_PROBLEM {args.target!r} or --array {args.array!r}"
        )
    target = args.array if args.array is not None else args.target
    array, _ = (qpsteer.pyramid(), "") if target is None else load_array(target)
    states = args.directions * 2**array.n
    if states > MAX_STATES:  # before the output folder, the log line and the bar
        raise ParameterError(
            f"--directions {args.directions} x {2**array.n} sign sets = {states} singular states exceeds "
            f"MAX_STATES = {MAX_STATES}: use at most {MAX_STATES // 2**array.n} directions"
        )
    theta0 = _start_state(target, array)
    failure = failure_note(array)
    label = describe_array(array) + (f"; {failure}" if failure else "")
    out = writable_dir(args.out)
    log.info(f"atlas of {label}, {args.directions} directions, writing to {out}")
    t0 = time.perf_counter()
    bar = None
    if progress_stream(args) is not None:
        from tqdm import tqdm

        bar = tqdm(total=args.directions, desc="atlas", unit="direction", file=sys.stderr, leave=False)

    def advance(done: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.update(done - bar.n)

    try:
        files = run_atlas(
            array, out, args.directions, args.format, args.dpi, label=label, progress=advance,
            report=args.report, theta0=theta0,
        )  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    for path in files:
        sys.stdout.write(f"{path}\n")
    log.info(f"{len(files)} file(s) in {time.perf_counter() - t0:.1f} s")
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add the ``atlas`` subcommand to ``qpsteer``'s subparsers."""
    p = subparsers.add_parser(
        "atlas",
        help="the singular surfaces of an array: 3D views, plane cuts, data (NPZ)",
        description="Find the singular states of an array for directions on a Fibonacci sphere and every "
        "sign set (qpsteer.model.singularity.singular_surfaces), classify them (external, elliptic, "
        "hyperbolic) and write atlas_3d.<fmt>, atlas_cuts.<fmt> and atlas.npz into --out.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "target",
        nargs="?",
        default=None,
        metavar="ARRAY_OR_PROBLEM",
        help="an array spec (pyramid, cone:6,locked=5, ...; default: the 54.73 deg pyramid, h0 = 1) or a "
        "file with an [array] table (a problem, attitude problem, sweep spec, or that table alone) or a "
        "shipped one's name, whose array is used",
    )
    add_array_option(p, "the pyramid")
    add_figure_options(p, "results/atlas")
    p.add_argument("--directions", type=int, default=20_000, metavar="N", help="directions (default 20000)")
    p.set_defaults(func=cmd_atlas)
