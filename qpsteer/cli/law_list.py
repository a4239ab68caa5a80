"""``qpsteer laws [--check] [--array SPEC]``: the registered laws and the arrays each applies to."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from qpsteer import laws
from qpsteer.campaign import IKP
from qpsteer.cli.common import EXIT_OK, add_array_option, array_option
from qpsteer.errors import QpsteerError, SolverUnavailableError

EPILOG = (
    "exit status:\n  0  always (--check: also when a law cannot be built; its line says why)\n"
    "  2  bad input: an array spec that is not valid\n"
)

__all__ = ["EPILOG", "cmd_laws", "register"]


def _cannot_build(name: str) -> bool:
    try:
        laws.get(name)
    except QpsteerError:
        return True
    return False


def cmd_laws(args: argparse.Namespace) -> int:
    """``qpsteer laws``: the registered law names, one a line, with a description."""
    names = laws.available()
    width = max(len(n) for n in [*names, IKP])
    array = array_option(args)
    for name in names:
        desc = laws.DESCRIPTIONS.get(name, "")
        try:
            desc += f"; arrays: {laws.applies_to(name)}"
            if array is not None:
                why = laws.applies(name, array)
                desc += "  [applies]" if why is None else "  [does not apply]"
        except SolverUnavailableError as exc:
            desc += f"  [unavailable: {exc}]"
        if args.check:
            try:
                laws.get(name)
            except SolverUnavailableError as exc:
                desc += f"  [unavailable: {exc}]"
            except QpsteerError as exc:
                desc += f"  [{type(exc).__name__}: {exc}]"
        sys.stdout.write(f"{name:<{width}}  {desc}".rstrip() + "\n")
    sys.stdout.write(f"{IKP:<{width}}  offline inverse-kinematics optimum (qpsteer.offline; run/reproduce)\n")
    if args.check:
        bad = [n for n in names if _cannot_build(n)]
        sys.stdout.write(
            f"checked {len(names)} laws: each built with its default parameters; "
            + ("all built" if not bad else f"{len(names) - len(bad)} built, not: {', '.join(bad)}")
            + "\n"
        )
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add the ``laws`` subcommand to ``qpsteer``'s subparsers."""
    p = subparsers.add_parser(
        "laws",
        help="list the registered steering laws and the arrays each applies to",
        description="The registered laws, one a line: the name, what it is, and the arrays it is defined "
        "on (the nondirectional null motion of eq. (5) needs four free CMGs). With --array, whether each "
        "applies to that array (and why not).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--check", action="store_true", help="also try to construct each law")
    add_array_option(p, "none")
    p.set_defaults(func=cmd_laws)
