"""What every ``qpsteer`` subcommand shares: exit codes, option types, the parser class.

The subcommands of :mod:`qpsteer.cli` and of the packages that add their own (``sweep``, ``slew``,
``codegen``: each a module with ``register(subparsers)``, listed in :data:`qpsteer.cli.PLUGINS`)
use these so that every command validates ``--out``, ``--dpi`` and ``--timeout`` the same way and
exits with the same codes.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import tempfile
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from qpsteer._outlock import writer_lock
from qpsteer.errors import ParameterError
from qpsteer.report import output_dir

#: The command line's messages (``qpsteer: ...`` on stderr), through :mod:`logging`: ``--quiet``
#: shows warnings and errors only, ``--verbose`` debug messages too.
log = logging.getLogger("qpsteer.cli")

__all__ = [
    "BAD_INPUT_EPILOG", "DPI_RANGE", "EXIT_FAILED", "EXIT_OK", "EXIT_SINGULAR", "EXIT_USAGE", "FORMATS",
    "QpsteerParser", "add_array_option", "add_figure_options", "add_format", "add_verbosity",
    "array_option", "command_locks", "configure_logging", "dpi_option", "log", "maneuvers_on_array",
    "out_option", "progress_stream", "split_list", "timeout_option", "writable_dir",
]  # fmt: skip

#: Figure formats of every command that draws.
FORMATS = ("png", "pdf", "svg")

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_SINGULAR = 3

#: The accepted ``--dpi`` range: below it a figure has no legible text, above it a png of the
#: default figure size needs gigabytes.
DPI_RANGE = (10, 600)


class QpsteerParser(argparse.ArgumentParser):
    """argparse, with the usage error message in the ``qpsteer: error:`` form."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        """Print the usage and ``qpsteer: error: MESSAGE`` on stderr; exit with status 2."""
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"qpsteer: error: {message}\n")


def add_verbosity(p: argparse.ArgumentParser) -> None:
    """Add ``-q/--quiet`` and ``-v/--verbose`` (every subcommand has them)."""
    group = p.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only (no progress)")
    group.add_argument("-v", "--verbose", action="store_true", help="also print debug messages")


def configure_logging(args: argparse.Namespace) -> None:
    """Send :data:`log` to the current stderr, at the level ``--quiet`` / ``--verbose`` ask for."""
    level = logging.WARNING if getattr(args, "quiet", False) else logging.INFO
    if getattr(args, "verbose", False):
        level = logging.DEBUG
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("qpsteer: %(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(level)
    log.propagate = False


def progress_stream(args: argparse.Namespace) -> Any:
    """Where a command's progress lines go: stderr, or nowhere with ``--quiet``."""
    return None if getattr(args, "quiet", False) else sys.stderr


def add_format(p: argparse.ArgumentParser) -> None:
    """Add ``--format`` (png, pdf or svg) to the subcommand's parser ``p``."""
    p.add_argument("--format", default="png", choices=FORMATS, help="figure format (default: png)")


def add_figure_options(
    p: argparse.ArgumentParser, out: str, report: bool = True, figures: bool = False
) -> None:
    """Add the options of every command that draws: ``--out DIR``, ``--format``, ``--dpi``, ``--no-report``.

    Args:
        p: The subcommand's parser.
        out: The default output directory.
        report: Add ``--no-report`` (the command writes ``report.html``).
        figures: Add ``--no-figures`` (the command's figures are optional: its results are tables).
    """
    p.add_argument(
        "--out", type=out_option, default=out, metavar="DIR", help=f"output directory (default: {out})"
    )
    add_format(p)
    p.add_argument(
        "--dpi",
        type=dpi_option,
        default=100,
        help=f"figure resolution for png, {DPI_RANGE[0]}..{DPI_RANGE[1]} (default: 100)",
    )
    if report:
        p.add_argument(
            "--no-report",
            dest="report",
            action="store_false",
            help="do not write report.html (the interactive page of the results; plotly.min.js beside it)",
        )
    if figures:
        p.add_argument(
            "--no-figures",
            dest="figures",
            action="store_false",
            help="do not draw the figures (the summaries, the data and the report are still written): "
            "matplotlib's drawing is most of the command's time",
        )


def add_array_option(p: argparse.ArgumentParser, what: str = "the problem's array") -> None:
    """Add ``--array SPEC``: an array spec or a file with an [array] table, replacing ``what``."""
    from qpsteer.maneuvers import ARRAY_SPEC_HELP

    p.add_argument(
        "--array",
        default=None,
        metavar="SPEC",
        help=f"run on this array instead of {what}: {ARRAY_SPEC_HELP}",
    )


def array_option(args: argparse.Namespace) -> Any:
    """The ``--array`` of ``args`` as a :class:`~qpsteer.CMGArray`, or None when it was not given."""
    from qpsteer.maneuvers import load_array

    text = getattr(args, "array", None)
    return None if text is None else load_array(text)[0]


def split_list(text: str, what: str) -> list[str]:
    """The names of a comma-separated option ``--WHAT``; a ParameterError if there are none."""
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise ParameterError(f"--{what} needs at least one name, got {text!r}")
    return items


def dpi_option(text: str) -> int:
    """``--dpi``: an integer in :data:`DPI_RANGE`."""
    lo, hi = DPI_RANGE
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer in {lo}..{hi}, got {text!r}") from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"expected an integer in {lo}..{hi}, got {value}")
    return value


def timeout_option(text: str) -> float:
    """``--timeout``: a finite number of seconds >= 0 (``nan`` and ``inf`` are refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds >= 0, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(
            f"expected a finite number of seconds >= 0 (0: no limit), got {text!r}"
        )
    return value


def out_option(text: str) -> str:
    """``--out``: a non-empty directory path (``""`` would write into the current directory)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a directory path, got an empty string")
    return text


#: The writer locks of the running command (:func:`command_locks`), innermost last.
_COMMANDS: list[ExitStack] = []


@contextmanager
def command_locks() -> Iterator[None]:
    """Hold, until the block ends, the writer lock of every folder :func:`writable_dir` checks in it.

    :func:`qpsteer.cli.main` runs each command inside it, so that a command holds its ``--out``
    (``OUT/qpsteer.lock``, :mod:`qpsteer._outlock`) from its checks to its last file, however it
    ends, and a second command into the same folder meanwhile is refused (exit 2).
    """
    with ExitStack() as stack:
        _COMMANDS.append(stack)
        try:
            yield
        finally:
            _COMMANDS.pop()


def writable_dir(path: str, what: str = "command") -> Path:
    """``path`` created if needed, checked writable (a file is created and removed there), and locked.

    Inside :func:`command_locks` (every command run by :func:`qpsteer.cli.main`) the folder's writer
    lock is taken and held until the command ends; ``what`` (``"sweep"``) is what a command refused
    meanwhile is told writes the folder.

    Raises:
        ParameterError: It cannot be created or written; the message says why.
        OutputLockedError: Another command is writing to it (the message names its process).
    """
    out = output_dir(path)
    try:
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise ParameterError(f"cannot write to output directory {out}: {exc.strerror or exc}") from exc
    if _COMMANDS:
        _COMMANDS[-1].enter_context(writer_lock(out, what=what))
    return out


#: The exit-status-2 paragraph every command's epilog shares.
BAD_INPUT_EPILOG = (
    "  2  bad input, before any run: unknown law, maneuver or method, malformed problem file or array\n"
    "     spec, bad option, an output directory that cannot be written or that another command is\n"
    "     writing (it holds OUT/qpsteer.lock), a law named that does not apply, or a selection with no\n"
    "     runs.\n"
)


def maneuvers_on_array(maneuvers: list[Any], args: argparse.Namespace) -> list[Any]:
    """The maneuvers on ``--array``'s array, if given (:meth:`~qpsteer.Maneuver.with_array`)."""
    array = array_option(args)
    return maneuvers if array is None else [m.with_array(array) for m in maneuvers]
