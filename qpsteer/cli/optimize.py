"""``qpsteer optimize PROBLEM``: the offline optimisation of one problem (``qpsteer.offline``)."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from qpsteer import laws
from qpsteer.campaign import check_law_names, make_law
from qpsteer.cli.common import (
    BAD_INPUT_EPILOG,
    EXIT_FAILED,
    EXIT_OK,
    add_array_option,
    log,
    maneuvers_on_array,
    out_option,
    split_list,
    writable_dir,
)
from qpsteer.errors import ParameterError
from qpsteer.maneuvers import MAX_IKP_SAMPLES, load_maneuver
from qpsteer.report import format_number

EPILOG = (
    "exit status:\n  0  the IKP and every local law ran\n"
    "  1  a method failed (its row says how)\n"
    + BAD_INPUT_EPILOG
    + "\noutput files in --out: optimize_summary.csv, optimize_summary.md, optimize_<maneuver>.png\n"
    "(every method overlaid: m, the largest rate with the limit, one panel per gimbal),\n"
    "ikp_<maneuver>.csv.\n"
)

__all__ = ["EPILOG", "cmd_optimize", "register"]


def cmd_optimize(args: argparse.Namespace) -> int:
    """``qpsteer optimize``: the offline optimisation of one problem (qpsteer.offline)."""
    (man,) = maneuvers_on_array([load_maneuver(args.problem)], args)
    if args.samples is not None and not 2 <= args.samples <= MAX_IKP_SAMPLES:
        raise ParameterError(
            f"--samples must be an integer from 2 to {MAX_IKP_SAMPLES:,}, got {args.samples}"
        )
    local = None if args.laws is None else split_list(args.laws, "laws")
    if local is not None:
        check_law_names(local)
        for name in local:
            why = laws.applies(make_law(man, name), man.array)
            if why is not None:
                raise ParameterError(f"law {name!r} does not apply to {man.name}: {why}")
    from qpsteer.offline.warm_start import DEFAULT_WARM_STARTS  # the CLI loads CasADi only here

    starts: Any = DEFAULT_WARM_STARTS
    if args.warm_start is not None:
        starts = split_list(args.warm_start, "warm-start")
        check_law_names([s for s in starts if s != "zeros"])
    out = writable_dir(args.out)
    from qpsteer.offline import optimize_maneuver

    def report(message: str) -> None:
        log.info(f"  ... {message}")

    log.info(f"optimising {man.name} offline (CasADi/IPOPT), writing to {out}")
    t0 = time.perf_counter()
    rows = optimize_maneuver(man, out, local, progress=report, n_samples=args.samples, warm_start=starts)
    elapsed = time.perf_counter() - t0
    failed = 0
    for row in rows:
        failed += str(row["status"]) not in ("success", "singular")
        shown = ", ".join(f"{k}={format_number(v)}" for k, v in row.items() if k != "message")
        sys.stdout.write(f"{shown}\n")
    log.info(f"{len(rows)} result(s) in {elapsed:.1f} s, {failed} failed; wrote {out}")
    return EXIT_FAILED if failed else EXIT_OK


def register(subparsers: Any) -> None:
    """Add the ``optimize`` subcommand to ``qpsteer``'s subparsers."""
    p = subparsers.add_parser(
        "optimize",
        help="offline optimisation of one problem (CasADi/IPOPT)",
        description="Solve PROBLEM's global inverse-kinematics problem offline (CasADi/IPOPT, "
        "qpsteer.offline.optimize_maneuver), run the pointwise IKP and the local laws on the same request, "
        "and write the comparison into --out.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("problem", metavar="PROBLEM", help="problem .toml file or built-in maneuver name")
    p.add_argument(
        "--out", type=out_option, default="results/offline", metavar="DIR", help="output directory"
    )
    p.add_argument("--samples", type=int, default=None, metavar="N", help="number of time samples")
    p.add_argument(
        "--laws",
        default=None,
        metavar="LIST",
        help="comma-separated local laws to compare with the IKP (default: mp, sr, the null-motion laws "
        "of eq. (5) or, where they do not apply, their gradient twins lg/sr+lg/qp-sr+lg, qp-sr)",
    )
    p.add_argument(
        "--warm-start",
        default=None,
        metavar="LIST",
        help="local laws whose trajectories start the IKP, tried in turn, or 'zeros' (default: "
        "qpsteer.offline.DEFAULT_WARM_STARTS, sr+null,sr+lg,sr,null, less those that do not apply to the "
        "array)",
    )
    add_array_option(p)
    p.set_defaults(func=cmd_optimize)
