"""The ``qpsteer`` command line: reproduce the paper's figures, run one problem, optimise offline.

Subcommands (``qpsteer COMMAND --help`` for each):

``reproduce``
    The three maneuvers under the paper's four laws and the two rate-limited QP laws (plus the
    offline IKP on ``x_axis``): one figure per run, one overview per maneuver, ``summary.csv`` and
    ``summary.md``.
``run PROBLEM --law NAME``
    One problem file (or built-in name) under one law.
``optimize PROBLEM``
    The offline CasADi optimisation of :func:`qpsteer.offline.optimize_maneuver`.
``laws``
    The registered law names.

This module builds the parser and runs ``reproduce``, ``run`` and ``compare``; the other commands
are the modules in :data:`PLUGINS` (``optimize``, ``atlas``, ``law_list`` for ``laws``, ``sweep``,
``slew``, ``codegen``, ``report``). It parses arguments and dispatches: the runs are
:mod:`qpsteer.campaign`, the summary files :mod:`qpsteer.report`, the figures :mod:`qpsteer.plots`,
the interactive page :mod:`qpsteer.htmlreport`. Errors in the input (an unknown law, a malformed
problem file, an option out of range, an output directory that cannot be written, a law that
rejects the problem's first state, a selection with no runs) print
``qpsteer: error: ...`` and exit with status 2, before any run starts; see :data:`EPILOG` for the
other exit codes.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import qpsteer
from qpsteer import laws
from qpsteer.campaign import (
    DEFAULT_TIMEOUT,
    IKP,
    IKP_MANEUVER,
    REPRODUCE_LAWS,
    Plan,
    PlannedRun,
    check_first_steps,
    check_law_names,
    make_law,
    plan_runs,
    run_campaign,
    run_single,
)
from qpsteer.cli import atlas as atlas_cli
from qpsteer.cli import codegen as codegen_cli
from qpsteer.cli import law_list as laws_cli
from qpsteer.cli import optimize as optimize_cli
from qpsteer.cli import report as report_cli
from qpsteer.cli import slew as slew_cli
from qpsteer.cli import sweep as sweep_cli
from qpsteer.cli.common import (
    BAD_INPUT_EPILOG,
    EXIT_FAILED,
    EXIT_OK,
    EXIT_SINGULAR,
    EXIT_USAGE,
    QpsteerParser,
    add_array_option,
    add_figure_options,
    add_verbosity,
    command_locks,
    configure_logging,
    log,
    maneuvers_on_array,
    progress_stream,
    split_list,
    timeout_option,
    writable_dir,
)
from qpsteer.errors import ParameterError, QpsteerError, SolverUnavailableError
from qpsteer.maneuvers import PAPER_MANEUVERS, load_maneuver
from qpsteer.sim.simulator import METHODS

__all__ = [
    "DEFAULT_LAWS", "EXIT_FAILED", "EXIT_OK", "EXIT_SINGULAR", "EXIT_USAGE", "build_parser", "main",
]  # fmt: skip

#: Modules that add subcommands: each has ``register(subparsers)``, which adds its parsers (built
#: with :mod:`qpsteer.cli.common`) and sets ``func`` on them when the parser is built.
PLUGINS: tuple[ModuleType, ...] = (
    optimize_cli, atlas_cli, laws_cli, sweep_cli, slew_cli, codegen_cli, report_cli,
)  # fmt: skip

#: Laws run by ``qpsteer reproduce`` by default: :data:`qpsteer.campaign.REPRODUCE_LAWS`.
DEFAULT_LAWS = REPRODUCE_LAWS

EPILOG = """\
exit status:
  0  success. For 'reproduce': every run completed its simulation, with status "success" or
     "singular" (the pseudoinverse ending at the elliptic singularity on x_axis is the paper's
     result, not a failure). Laws whose QP solver is not installed are skipped with a warning.
  1  a run failed: status "failed" (integrator or law failure, IKP solver failure), it raised,
     or it exceeded --timeout.
  2  bad input: unknown law, maneuver or method, malformed problem file, bad option
     (--dpi outside 10..600, --timeout not a finite number >= 0, an empty --out), an output
     directory that cannot be written or that another command is writing (it holds
     OUT/qpsteer.lock while it runs), a law that rejects the problem's first state, or a
     selection with no runs. Checked before any run starts.
  3  'run' only: the run ended early with status "singular".

output file names: <maneuver>_<law>.<fmt>, with '+' in a law name spelt '_plus_'
(x_axis_sr_plus_null.png); <maneuver>_overview.<fmt>; summary.csv; summary.md; data/*.npz.
Each run is scored and drawn against its problem file's rate_limit (default 2 rad/s).
"""


#: The exit statuses and outputs of each command's ``--help`` (its own, not ``reproduce``'s).
_RUNS_OUTPUT = """
output files in --out: <maneuver>_<law>.<fmt> (one per run; '+' in a law name spelt '_plus_';
--no-figures leaves the figures out),
{extra}summary.csv, summary.md, data/*.npz (--save-data), report.html with plotly.min.js (the
interactive report: a table of the runs and their time histories; --no-report leaves it out).
Each run is scored and drawn against its problem file's rate_limit (default 2 rad/s).
A law that does not apply to the array is left out and listed (stderr and summary.md);
-q/--quiet prints warnings and errors only, -v/--verbose more.
"""
COMMAND_EPILOGS = {
    "reproduce": "exit status:\n"
    '  0  every run completed, with status "success" or "singular" (the pseudoinverse ending at the\n'
    "     elliptic singularity on x_axis is the paper's result, not a failure)\n"
    '  1  a run failed (status "failed", it raised, or it exceeded --timeout)\n'
    + BAD_INPUT_EPILOG
    + _RUNS_OUTPUT.format(extra="<maneuver>_overview.<fmt>, "),
    "compare": 'exit status:\n  0  every run completed ("success" or "singular")\n  1  a run failed\n'
    + BAD_INPUT_EPILOG
    + _RUNS_OUTPUT.format(extra="<maneuver>_overview.<fmt>, "),
    "run": "exit status:\n  0  the run reached t_end\n"
    '  1  it failed (status "failed", it raised or timed out)\n'
    + BAD_INPUT_EPILOG
    + '  3  the run ended early with status "singular"\n'
    + _RUNS_OUTPUT.format(extra="<maneuver>_<law>.csv (the trajectory), "),
}


def _builtin_problems() -> str:
    """The shipped problem names, for ``run --help``."""
    from qpsteer._problem_reader import shipped_files

    return ", ".join(p.stem for p in shipped_files(""))


def _output_options(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "fmt": args.format, "dpi": args.dpi, "save_data": args.save_data, "timeout": args.timeout,
        "report": args.report, "figures": args.figures,
    }  # fmt: skip


def cmd_reproduce(args: argparse.Namespace) -> int:
    """``qpsteer reproduce``: every maneuver under every law; figures and the summary."""
    law_names = split_list(args.laws, "laws")
    maneuvers = maneuvers_on_array([load_maneuver(m) for m in split_list(args.maneuvers, "maneuvers")], args)
    plan = plan_runs(maneuvers, law_names, ikp=not args.no_ikp)
    nothing = (
        f"--laws {args.laws} on --maneuvers {args.maneuvers} gives 0 runs "
        f"({IKP!r} runs on {IKP_MANEUVER!r} only, and laws whose solver is missing are skipped)"
    )
    return _run_plan(plan, args, nothing)


def _compare_laws(method: str) -> tuple[list[str], list[str]]:
    """Every registered law that can run under ``method``, and the stateful ones left out."""
    names: list[str] = []
    left: list[str] = []  # the stateful ones under the continuous method
    for name in laws.available():
        try:
            stateful = getattr(laws.get(name), "stateful", False)
        except QpsteerError:  # a law whose solver is missing: plan_runs reports it
            stateful = False
        (left if stateful and METHODS.get(method) == "continuous" else names).append(name)
    return names, left


def cmd_compare(args: argparse.Namespace) -> int:
    """``qpsteer compare``: any set of laws on one problem; figures, overview and the summary."""
    (man,) = maneuvers_on_array([load_maneuver(args.problem)], args)
    if args.laws is None:
        law_names, left = _compare_laws(args.method)
        for name in left:
            log.info(f"note: law {name!r} is stateful and runs only with --method sampled; left out")
    else:
        law_names = split_list(args.laws, "laws")
    plan = plan_runs([man], law_names, ikp=IKP in law_names, ikp_maneuvers=(man.name,))
    return _run_plan(plan, args, f"--laws {args.laws} on {man.name} gives 0 runs")


def _run_plan(plan: Plan, args: argparse.Namespace, nothing: str) -> int:
    """Run a plan for ``reproduce`` or ``compare``: checks, the campaign, the summary lines."""
    for name, why in plan.skipped.items():
        log.warning(f"warning: skipping law {name!r}: {why}")
    for man, name, why in plan.left_out:
        log.info(f"note: law {name!r} does not apply to {man}; left out: {why}")
    if not plan.runs:
        reasons = "".join(f"; {name!r} on {man}: {why}" for man, name, why in plan.left_out)
        raise ParameterError(f"nothing to run: {nothing}{reasons}")
    check_first_steps(plan.runs)
    writable_dir(args.out)
    stream = progress_stream(args)
    result = run_campaign(plan, args.out, method=args.method, stream=stream, **_output_options(args))
    failed = result.failed
    runs = f"{len(result.runs)} runs in {result.elapsed:.1f} s, {len(failed)} failed"
    log.info(f"{runs}; wrote {result.out}/summary.md")
    for r in failed:
        why = r.error or (r.trajectory.message if r.trajectory is not None else "")
        log.warning(f"failed: {r.maneuver} / {r.law}: {why}")
    return EXIT_FAILED if failed else EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    """``qpsteer run``: one problem under one law."""
    check_law_names([args.law])
    (man,) = maneuvers_on_array([load_maneuver(args.problem)], args)
    law = None
    if args.law != IKP:
        try:
            law = make_law(man, args.law)
        except SolverUnavailableError as exc:
            raise ParameterError(f"law {args.law!r} is not available: {exc}") from exc
        why = laws.applies(law, man.array)
        if why is not None:
            raise ParameterError(f"law {args.law!r} does not apply to {man.name}: {why}")
    planned = PlannedRun(man, args.law, law)
    check_first_steps([planned])
    writable_dir(args.out)
    run = run_single(
        planned, args.out, method=args.method, stream=progress_stream(args),
        **_output_options(args),
    )  # fmt: skip
    if run.trajectory is not None and not run.error:
        log.info(f"{run.trajectory.message}; wrote {Path(args.out) / run.figure}")
    else:
        log.warning(f"failed: {run.error}")
    if run.failed:
        return EXIT_FAILED
    return EXIT_SINGULAR if run.status == "singular" else EXIT_OK


def _add_output(p: argparse.ArgumentParser, default: str) -> None:
    add_figure_options(p, default, figures=True)
    p.add_argument("--save-data", action="store_true", help="also write the trajectories as .npz")
    p.add_argument(
        "--timeout",
        type=timeout_option,
        default=DEFAULT_TIMEOUT,
        metavar="S",
        help=f"stop a run that takes longer than S seconds and report it failed; 0: no limit "
        f"(default: {DEFAULT_TIMEOUT:g})",
    )
    methods = sorted(set(METHODS.values()))
    p.add_argument(
        "--method", default="continuous", choices=methods, help="integration (default: continuous)"
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``qpsteer`` command."""
    fmt = argparse.RawDescriptionHelpFormatter
    parser = QpsteerParser(
        prog="qpsteer",
        description="Steering laws for redundant single-gimbal CMG arrays (Bedrossian et al.).",
        epilog=EPILOG,
        formatter_class=fmt,
    )
    parser.add_argument("--version", action="version", version=f"qpsteer {qpsteer.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=QpsteerParser)

    p = sub.add_parser(
        "reproduce",
        help="the paper's maneuvers under every law: figures, summary.csv, summary.md",
        description="Run every maneuver under every law and write one figure per run "
        "(<maneuver>_<law>.png), one overview per maneuver (<maneuver>_overview.png), "
        "summary.csv and summary.md into --out. Progress goes to stderr, one line per run.",
        epilog=COMMAND_EPILOGS["reproduce"],
        formatter_class=fmt,
    )
    _add_output(p, "results")
    p.add_argument(
        "--laws",
        default=",".join(DEFAULT_LAWS),
        metavar="LIST",
        help=f"comma-separated law names (default: {','.join(DEFAULT_LAWS)})",
    )
    p.add_argument(
        "--maneuvers",
        default=",".join(PAPER_MANEUVERS),
        metavar="LIST",
        help=f"comma-separated built-in names or .toml paths (default: {','.join(PAPER_MANEUVERS)})",
    )
    p.add_argument("--no-ikp", action="store_true", help=f"skip the offline IKP on {IKP_MANEUVER}")
    add_array_option(p, "each maneuver's array")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "run",
        help="one problem under one law",
        description=f"Simulate PROBLEM (a .toml file or a built-in name: {_builtin_problems()}) under "
        "one law with the problem file's law parameters; write <maneuver>_<law>.png, the trajectory "
        "<maneuver>_<law>.csv, summary.csv and summary.md into --out.",
        epilog=COMMAND_EPILOGS["run"],
        formatter_class=fmt,
    )
    p.add_argument(
        "problem", metavar="PROBLEM", help=f"problem .toml file or built-in name ({_builtin_problems()})"
    )
    p.add_argument("--law", required=True, metavar="NAME", help="law name (see 'qpsteer laws')")
    add_array_option(p)
    _add_output(p, "results")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        "compare",
        help="any set of laws on one problem: figures, overview, summary.csv, summary.md",
        description="Run PROBLEM under every law in --laws (default: every registered law that can run "
        "with --method; 'ikp' in the list adds the offline IKP on PROBLEM) and write one figure per law, "
        "<maneuver>_overview.<fmt>, summary.csv and summary.md into --out, as 'reproduce' does.",
        epilog=COMMAND_EPILOGS["compare"],
        formatter_class=fmt,
    )
    p.add_argument("problem", metavar="PROBLEM", help="problem .toml file or built-in maneuver name")
    p.add_argument(
        "--laws",
        default=None,
        metavar="LIST",
        help="comma-separated law names, NAME:VARIANT allowed (default: every registered law that "
        "applies to the array; 'qpsteer laws' says which do)",
    )
    add_array_option(p)
    _add_output(p, "results/compare")
    p.set_defaults(func=cmd_compare)

    for module in PLUGINS:
        module.register(sub)
    for command in sub.choices.values():
        add_verbosity(command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``qpsteer`` command line; returns the exit status (see :data:`EPILOG`)."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(argv) if argv is not None else None)
    except SystemExit as exc:  # --help, --version, usage errors
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_USAGE)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    configure_logging(args)
    if func is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    try:
        with _terminate_as_interrupt(), command_locks():
            return func(args)
    except QpsteerError as exc:
        log.error(f"error: {exc}")
        return EXIT_USAGE
    except OSError as exc:  # writing the results (a full disk, permissions changed during the run)
        where = f" {exc.filename}" if exc.filename else ""
        log.error(f"error: cannot write{where}: {exc.strerror or exc}")
        return EXIT_USAGE
    except KeyboardInterrupt:
        log.error("interrupted")
        return 130
    except _Terminated:
        log.error("terminated (SIGTERM): the finished work is kept; the same command resumes")
        return 143


#: Seconds between the re-sends of a SIGTERM or Ctrl-C that a finalizer swallowed.
RESEND_DELAY = 0.01


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that a command stops as it does on Ctrl-C."""


class _Resender:
    """Raises a swallowed SIGTERM or Ctrl-C again until it is raised where it can propagate.

    A signal that lands while a finalizer runs (a ParquetWriter's ``__del__``) raises there, where
    Python ignores the exception and hands it to ``sys.unraisablehook``. The hook marks the signal
    pending, and a thread sends it again every :data:`RESEND_DELAY` s until a handler raises it
    outside the hook. A raise inside the hook would be ignored too, so a handler whose interrupted
    frame is the hook's, or called from it, leaves the signal pending (told by the frames, not by a
    flag the hook sets: a handler may run at the hook's first or last bytecodes, outside such a
    flag). Should it land in another finalizer, the hook marks it again.
    """

    def __init__(self, previous_hook: Any) -> None:
        self.previous_hook = previous_hook
        self.pending: int | None = None
        self.done = threading.Event()
        self.thread: threading.Thread | None = None

    def hook(self, unraisable: Any) -> None:
        exc = unraisable.exc_value
        if not isinstance(exc, (_Terminated, KeyboardInterrupt)):
            self.previous_hook(unraisable)
            return
        self.pending = signal.SIGTERM if isinstance(exc, _Terminated) else signal.SIGINT
        if self.thread is None:
            self.thread = threading.Thread(target=self._send, name="qpsteer-resend", daemon=True)
            self.thread.start()

    def _send(self) -> None:
        while not self.done.wait(RESEND_DELAY):
            sig = self.pending
            if sig is not None:
                os.kill(os.getpid(), sig)

    def raise_for(self, signum: int, exc: type[BaseException], frame: Any) -> None:
        """The handlers' body: raise ``exc``, unless ``frame`` is in the hook (then it stays pending)."""
        hook = _Resender.hook.__code__
        while frame is not None:
            if frame.f_code is hook:
                self.pending = signum
                return
            frame = frame.f_back
        self.pending = None
        raise exc()


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """While a command runs, SIGTERM (a job scheduler's stop) ends it as Ctrl-C does.

    The sweep's pool is shut down and its lock released, the finished chunks kept (their workers
    also end with their parent, :func:`qpsteer.sweep.engine._exit_with_parent`); exit status 143.
    A SIGTERM or Ctrl-C that a finalizer swallows is raised again (:class:`_Resender`). Only in
    the main thread of the main interpreter, where Python can set signal handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    resender = _Resender(sys.unraisablehook)

    def stop(signum: int, frame: object) -> None:
        resender.raise_for(signum, _Terminated, frame)

    def interrupt(signum: int, frame: object) -> None:
        resender.raise_for(signum, KeyboardInterrupt, frame)

    previous = signal.signal(signal.SIGTERM, stop)
    # Ctrl-C keeps its meaning; only Python's own handler is replaced (an ignored SIGINT stays so).
    own_interrupt = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if own_interrupt:
        signal.signal(signal.SIGINT, interrupt)
    sys.unraisablehook = resender.hook
    try:
        yield
    finally:
        resender.done.set()
        sys.unraisablehook = resender.previous_hook
        signal.signal(signal.SIGTERM, previous)
        if own_interrupt:
            signal.signal(signal.SIGINT, signal.default_int_handler)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
