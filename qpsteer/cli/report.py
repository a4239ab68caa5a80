"""``qpsteer report DIR``: the interactive HTML report of a folder of results (``qpsteer.htmlreport``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from qpsteer.cli.common import BAD_INPUT_EPILOG, EXIT_OK, array_option, log, out_option, writable_dir

__all__ = ["EPILOG", "cmd_report", "register"]

EPILOG = (
    "exit status:\n  0  the report was written\n"
    + BAD_INPUT_EPILOG
    + "     Here also: DIR holds no results, its runs have no saved trajectories, or --spec does not\n"
    "     match its sweep.\n"
    "\noutput: --out/report.html and --out/plotly.min.js (default --out: DIR). Open report.html in a\n"
    "browser; it needs no network. reproduce, compare, run, atlas and sweep write the same page\n"
    "themselves (unless --no-report); this command makes it again from their files.\n"
)


def cmd_report(args: argparse.Namespace) -> int:
    """``qpsteer report``: read the folder, write ``report.html``."""
    from qpsteer.htmlreport import report_folder

    folder = Path(args.folder)
    if args.out is not None:
        out = writable_dir(args.out)
    else:  # the page goes into the results folder: held, as any writer's (a missing one: report_folder says)
        out = writable_dir(args.folder) if folder.is_dir() else folder
    page = report_folder(folder, out, spec=args.spec, array=array_option(args))
    sys.stdout.write(f"{page}\n")
    log.info(f"wrote {page} (open it in a browser; {page.parent / 'plotly.min.js'} beside it)")
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add the ``report`` subcommand to ``qpsteer``'s subparsers."""
    from qpsteer.cli.common import add_array_option

    p = subparsers.add_parser(
        "report",
        help="the interactive HTML report of a results folder (runs, atlas, sweep), opens offline",
        description="Read the results in DIR (summary.csv with data/*.npz from reproduce, compare or "
        "run with --save-data; atlas.npz from atlas; sweep.parquet from sweep) and write report.html: "
        "the runs' table and time histories, the singular surfaces in 3-D with plane cuts, the sweep's "
        "ranking and reach maps with the case behind each direction.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("folder", metavar="DIR", help="the --out folder of a qpsteer command")
    p.add_argument(
        "--out", type=out_option, default=None, metavar="DIR", help="where to write (default: DIR)"
    )
    p.add_argument(
        "--spec", default=None, metavar="SPEC",
        help="the sweep spec DIR was made with (default: the one its sweep.json names)",
    )  # fmt: skip
    add_array_option(p, "the sweep spec's array (the --array the sweep ran with)")
    p.set_defaults(func=cmd_report)
