"""``qpsteer codegen --law NAME (--problem FILE | --array SPEC) --out DIR``: write a law as C.

A plugin of :mod:`qpsteer.cli` (``register(subparsers)``). With ``--problem`` (a maneuver problem
file or an attitude problem file, the flight case) the law takes the file's parameters
(``[laws.NAME]``, its rate limit) and the array and start state are the file's; ``--array SPEC``
(the one array syntax of every command, :data:`qpsteer.model.spec.ARRAY_SPEC_HELP`) sets or
replaces the array. ``--failures single`` writes the nominal law and one variant per single CMG
failure with a run-time dispatcher (:func:`qpsteer.codegen.failover.generate_failover`).
``--build`` also compiles the folder's shared library. ``--basilisk`` writes the law as a Basilisk
C++ module instead (:func:`qpsteer.codegen.basilisk.generate_basilisk`); with ``--build`` it is
compiled with bsk-sdk and CMake (:func:`qpsteer.basilisk.native.build_steering`).
"""

from __future__ import annotations

import argparse
import re
from typing import Any

from qpsteer.cli.common import (
    EXIT_FAILED,
    EXIT_OK,
    add_array_option,
    array_option,
    log,
    out_option,
    writable_dir,
)
from qpsteer.errors import CompileError, ParameterError

__all__ = ["cmd_codegen", "load_problem_maneuver", "register"]

EPILOG = """\
exit status:
  0  the folder was written (and built, with --build)
  1  --build: the C compiler (or, with --basilisk, CMake or the C++ compiler) is missing or failed
     (its output is printed)
  2  usage error: unknown law or variant, a law with no C generator, a bad problem file, prefix or
     module name, an unwritable --out; --basilisk --build without the basilisk-native extra

--basilisk writes a Basilisk C++ module (a drop-in for vscmgVelocitySteering, the C form of
qpsteer.basilisk.CMGSteering): the law in law/, MODULE.h, MODULE.cpp, MODULE.i, CMakeLists.txt.
--build compiles it with bsk-sdk (pip install "qpsteer[basilisk-native]"; about a minute on
2 cores) into DIR/build/module; load it with qpsteer.basilisk.native.load_steering(DIR).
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
    p.add_argument(
        "--problem",
        metavar="FILE",
        help="a problem .toml file (a maneuver or an attitude problem) or a shipped name",
    )
    add_array_option(p, "the problem's array (without --problem: the array the law is generated for)")
    p.add_argument(
        "--failures",
        choices=("none", "single"),
        default="none",
        help="'single': also one variant per single CMG failure, chosen at run time by "
        "PREFIXrates_failover(failed, ...) (default: none)",
    )
    p.add_argument("--out", type=out_option, required=True, metavar="DIR", help="output folder")
    p.add_argument("--prefix", type=_prefix, default="qpsteer_", help="C name prefix (default: qpsteer_)")
    p.add_argument(
        "--basilisk",
        action="store_true",
        help="write a Basilisk C++ module around the law (see below; --prefix is then the module's)",
    )
    p.add_argument(
        "--module",
        default="qpsteerSteering",
        metavar="NAME",
        help="--basilisk: the module's name, lower camel case (default: qpsteerSteering)",
    )
    p.add_argument("--build", action="store_true", help="also compile the shared library (or the module)")
    p.set_defaults(func=cmd_codegen)


def cmd_codegen(args: argparse.Namespace) -> int:
    """Run ``qpsteer codegen``; returns the exit status (:data:`EPILOG`)."""
    from qpsteer import laws
    from qpsteer.campaign import make_law
    from qpsteer.campaign.lawspec import IKP, split_law_spec
    from qpsteer.codegen.build import build_shared
    from qpsteer.codegen.generate import generate

    if split_law_spec(args.law)[0] == IKP:
        raise ParameterError("the offline IKP is a trajectory optimisation, not a steering law: no C")
    if args.problem is None and args.array is None:
        raise ParameterError("give --problem FILE or --array SPEC (the array the law is generated for)")
    out = writable_dir(args.out)
    array = array_option(args)
    if args.problem is not None:
        man = load_problem_maneuver(args.problem)
        if array is not None:
            man = man.with_array(array)
        law, array, theta0 = make_law(man, args.law), man.array, man.theta0
    else:
        base, variant = split_law_spec(args.law)
        law, theta0 = laws.get(base, **variant), None
        law.name = args.law
    why = laws.applies(law, array)
    if why is not None:
        raise ParameterError(f"law {law.name!r} does not apply to the array: {why}")
    if args.basilisk:
        return _basilisk(args, law, array, out)
    if args.failures == "single":
        from qpsteer.codegen.failover import generate_failover, load_failover

        fo = generate_failover(law, array, out, prefix=args.prefix)
        names = ", ".join(v.folder.name for v in fo.variants)
        print(f"wrote {law.name} ({fo.n} CMGs) and its single-failure variants as C to {out}: {names}")
        for i, why in fo.unsupported.items():
            print(f"no variant for the failure of CMG {array.free[i] + 1}: {why}")
        if args.build:
            try:
                print(f"built {load_failover(out).library}")
            except CompileError as exc:
                log.error(f"error: {exc}")
                return EXIT_FAILED
        return EXIT_OK
    gen = generate(law, array, out, prefix=args.prefix, theta0=theta0)
    print(f"wrote {law.name} ({gen.n} CMGs) as C to {out}: {', '.join(p.name for p in gen.files)}")
    if args.build:
        try:
            lib = build_shared(out)
        except CompileError as exc:
            log.error(f"error: {exc}")
            return EXIT_FAILED
        print(f"built {lib}")
    return EXIT_OK


def _basilisk(args: argparse.Namespace, law: Any, array: Any, out: Any) -> int:
    """``--basilisk``: write (and with ``--build`` compile) the Basilisk C++ module."""
    from qpsteer.codegen.basilisk import generate_basilisk

    limit = getattr(law, "rate_limit", None) or 2.0
    mod = generate_basilisk(law, array, out, module=args.module, failures=args.failures, rate_limit=limit)
    print(
        f"wrote {law.name} ({mod.n_total} VSCMGs, free {list(mod.free)}) as the Basilisk module "
        f"{mod.module} (class {mod.class_name}) to {out}"
    )
    if args.build:
        import importlib.util

        from qpsteer.errors import OptionalDependencyError

        missing = [m for m in ("Basilisk", "bsk_sdk") if importlib.util.find_spec(m) is None]
        if missing:
            raise OptionalDependencyError(
                f'--basilisk --build needs {" and ".join(missing)}: pip install "qpsteer[basilisk-native]" '
                f"(the folder is written: build it later with qpsteer.basilisk.native.build_steering)"
            )
        from qpsteer.basilisk.native import build_steering

        log.info("building with bsk-sdk and CMake (about a minute on 2 cores)")
        try:
            folder = build_steering(None, None, out)
        except CompileError as exc:
            log.error(f"error: {exc}")
            return EXIT_FAILED
        print(f"built {folder / 'build' / 'module'}: qpsteer.basilisk.native.load_steering({str(folder)!r})")
    return EXIT_OK


def load_problem_maneuver(path: str) -> Any:
    """The maneuver of a problem file: a maneuver problem, or an attitude problem's (its flight array).

    An attitude problem file is recognised by its ``[spacecraft]`` table.

    Raises:
        ProblemFileError, UnknownNameError: As :func:`qpsteer.maneuvers.load_maneuver` and
            :func:`qpsteer.attitude.load_attitude_problem`.
    """
    from qpsteer._problem_reader import read_toml
    from qpsteer.attitude.problem import attitude_problem_path, load_attitude_problem
    from qpsteer.errors import UnknownNameError
    from qpsteer.maneuvers import load_maneuver, maneuver_path

    def resolve(name: str) -> Any:
        try:
            return maneuver_path(name)
        except UnknownNameError:
            return attitude_problem_path(name)

    data, found = read_toml(path, resolve)
    if "spacecraft" in data:
        return load_attitude_problem(found).maneuver
    return load_maneuver(found)
