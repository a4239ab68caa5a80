"""Watching long runs: one progress line per run, and a time limit per run.

:class:`Progress` writes ``[ i/n] maneuver / law ... outcome (seconds)`` lines (on a terminal the
line also counts up the run's percentage, fed by the simulator's ``progress`` callback);
:func:`time_limit` stops a run that takes too long with :class:`RunTimeoutError`.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, TextIO

from qpsteer.errors import QpsteerError

__all__ = ["Progress", "RunTimeoutError", "time_limit"]


class RunTimeoutError(QpsteerError, TimeoutError):
    """A run took longer than its time limit (reported as an error row, ``qpsteer`` exit status 1)."""


@contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`RunTimeoutError` inside the block once ``seconds`` (s) have passed.

    Uses ``SIGALRM``, so it limits only on Unix and in the main thread; elsewhere, or with
    ``seconds <= 0``, the block runs without a limit.
    """
    usable = (
        seconds > 0 and hasattr(signal, "SIGALRM") and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield
        return

    def expire(signum: int, frame: Any) -> None:
        raise RunTimeoutError(f"stopped after the time limit of {seconds:g} s (--timeout)")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


class Progress:
    """One line per run on ``stream``; on a terminal, the line also counts up the run's percentage.

    Args:
        total: Number of runs (for the ``[ i/total]`` counter).
        stream: Where the lines go (``sys.stderr`` for the command line), or None for none.
    """

    def __init__(self, total: int, stream: TextIO | None) -> None:
        self.total = total
        self.stream = stream
        self.index = 0
        self.width = len(str(max(total, 1)))
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self.prefix = ""
        self._last = -1

    def _write(self, text: str) -> None:
        if self.stream is not None:
            self.stream.write(text)
            self.stream.flush()

    def start(self, maneuver: str, law: str, note: str = "") -> None:
        """Begin the next run's line: ``[ i/n] maneuver / law ...`` and an optional note."""
        self.index += 1
        self.prefix = f"[{self.index:>{self.width}}/{self.total}] {maneuver} / {law} ..."
        self._last = -1
        if note:
            self._write(f"{self.prefix} {note}\n")
        elif self.tty:
            self._write(self.prefix)

    def update(self, t: float, t_end: float) -> None:
        """The simulator's progress callback: the run has reached ``t`` of ``t_end`` s."""
        if not self.tty or t_end <= 0:
            return
        pct = int(100 * min(max(t / t_end, 0.0), 1.0))
        if pct != self._last:
            self._last = pct
            self._write(f"\r{self.prefix} {pct:3d}%")

    def done(self, outcome: str, seconds: float) -> None:
        """End the run's line with its outcome and wall time, s."""
        clear = "\r\033[K" if self.tty else ""
        self._write(f"{clear}{self.prefix} {outcome} ({seconds:.2f} s)\n")
