"""``qpsteer codegen --law NAME (--problem FILE | --array pyramid) --out DIR``: write a law as C.

A plugin of :mod:`qpsteer.cli` (``register(subparsers)``). With ``--problem`` the law takes the
problem file's parameters (``[laws.NAME]``, its rate limit) and the array and start state are the
problem's; ``--array pyramid`` is the 54.73 deg pyramid with unit rotor momentum, at zero angles.
``--build`` also compiles the folder's shared library (:func:`qpsteer.codegen.build_shared`).
"""

from __future__ import annotations

import argparse
import re
from typing import Any

from qpsteer.cli.common import EXIT_FAILED, EXIT_OK, out_option, writable_dir
from qpsteer.errors import CompileError, ParameterError

__all__ = ["cmd_codegen", "register"]

EPILOG = """\
exit status:
  0  the folder was written (and built, with --build)
  1  --build: the C compiler is missing or failed (its output is printed)
  2  usage error: unknown law or variant, a law with no C generator, a bad problem file or prefix,
     an unwritable --out
"""


def _prefix(text: str) -> str:
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,30}", text):
        raise argparse.ArgumentTypeError(f"expected a C identifier of at most 31 characters, got {text!r}")
    return text


def register(subparsers: Any) -> None:
    """Add the ``codegen`` subcommand to ``qpsteer``'s subparsers."""
    p = subparsers.add_parser(
        "codegen",
        help="write a steering law as dependency-free C (sources, header, Makefile, CMake, main.c)",
        description="Write the steering law NAME on an array as a C99 folder: the law's sources, "
        "PREFIXsteer.h (PREFIXrates(theta, hdot, t, theta_dot, &info)), main.c, bench.c, a Makefile "
        "and a CMakeLists.txt. The closed-form laws are generated through CasADi, the QP law through "
        "qpsteer.codegen.qp_sources.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--law", required=True, metavar="NAME", help="law name, or NAME:VARIANT (null:normalized)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--problem", metavar="FILE", help="a problem .toml file or built-in maneuver name")
    where.add_argument("--array", choices=("pyramid",), help="the 54.73 deg pyramid, h0 = 1 N m s")
    p.add_argument("--out", type=out_option, required=True, metavar="DIR", help="output folder")
    p.add_argument("--prefix", type=_prefix, default="qpsteer_", help="C name prefix (default: qpsteer_)")
    p.add_argument("--build", action="store_true", help="also compile the shared library")
    p.set_defaults(func=cmd_codegen)


def cmd_codegen(args: argparse.Namespace) -> int:
    """Run ``qpsteer codegen``; returns the exit status (:data:`EPILOG`)."""
    import sys

    from qpsteer import laws
    from qpsteer.campaign import make_law
    from qpsteer.campaign.lawspec import IKP, split_law_spec
    from qpsteer.codegen.build import build_shared
    from qpsteer.codegen.generate import generate
    from qpsteer.maneuvers import load_maneuver
    from qpsteer.model.array import pyramid

    if split_law_spec(args.law)[0] == IKP:
        raise ParameterError("the offline IKP is a trajectory optimisation, not a steering law: no C")
    out = writable_dir(args.out)
    if args.problem is not None:
        man = load_maneuver(args.problem)
        law, array, theta0 = make_law(man, args.law), man.array, man.theta0
    else:
        base, variant = split_law_spec(args.law)
        law, array, theta0 = laws.get(base, **variant), pyramid(), None
        law.name = args.law
    gen = generate(law, array, out, prefix=args.prefix, theta0=theta0)
    print(f"wrote {law.name} ({gen.n} CMGs) as C to {out}: {', '.join(p.name for p in gen.files)}")
    if args.build:
        try:
            lib = build_shared(out)
        except CompileError as exc:
            sys.stderr.write(f"qpsteer: error: {exc}\n")
            return EXIT_FAILED
        print(f"built {lib}")
    return EXIT_OK
