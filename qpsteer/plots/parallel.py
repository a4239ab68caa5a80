"""Figures drawn by several processes: matplotlib's layout and rendering are single-threaded.

:func:`map_figures` calls a drawing function on every job, in worker processes when there are
enough jobs to pay for starting them (forked where the platform can, so they start at once and
inherit what the caller set up), else here. :class:`FigureStream` takes the jobs one at a time, so
that the first figures are drawn while the caller computes the rest. Each figure is independent,
so the result is the same either way; the order of the results is the order of the jobs.

Data that every job reads (a sweep's table, an atlas's surfaces) is passed once as ``shared`` and
read in the job by :func:`shared`: a forked worker inherits it, instead of each job carrying its own
pickled copy through the pool's pipe (an atlas's 320,000 states took longer to send than a figure
to start).

In a pool, :meth:`FigureStream.submit` pickles each job (with ``fn``) itself and the pool carries
the bytes: a job that cannot be pickled is refused there, with an :class:`~qpsteer.errors.InputTypeError`,
before the pool sees it (CPython's pool, given a work item its feeder thread cannot pickle, can
hang in its shutdown).
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import pickle
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from qpsteer.errors import InputTypeError, SignatureError

__all__ = ["FIGURES_PER_WORKER", "FigureStream", "map_figures", "shared"]

#: Figures are drawn in worker processes when there are at least this many per worker.
FIGURES_PER_WORKER = 2

R = TypeVar("R")


#: The ``shared`` value of the jobs this process draws (:func:`shared`).
_SHARED: Any = None


def shared() -> Any:
    """The ``shared`` value of the :func:`map_figures` or :class:`FigureStream` whose job is running.

    In a worker, the value it was started with (inherited where it was forked, sent once where it
    was spawned); here, while :meth:`FigureStream.results` draws the jobs itself. None otherwise.
    """
    return _SHARED


def _call(blob: bytes) -> Any:
    """A worker's call of one job: ``fn(job)`` of the pickled ``(fn, job)`` (:meth:`FigureStream.submit`)."""
    fn, job = pickle.loads(blob)
    return fn(job)


def _sendable(fn: Callable[..., Any]) -> None:
    """Refuse an ``fn`` a worker process could not be sent (a lambda, a function defined in another)."""
    try:
        pickle.dumps(fn, pickle.HIGHEST_PROTOCOL)
    except Exception as exc:
        name = getattr(fn, "__qualname__", repr(fn))
        raise SignatureError(
            f"the figure function {name} cannot be sent to a worker process ({type(exc).__name__}: "
            f"{exc}); it must be a function defined at the top level of a module"
        ) from None


def _worker_start(value: Any = None) -> None:
    """A figure worker's start: its ``shared`` value, and what it inherited kept out of the collector's scans.

    Drawing allocates many short-lived objects, so the collector runs often; without this, each
    full collection would walk every object the worker inherited from the caller as well
    (``gc.freeze``; it also spares their pages the copy a forked process makes when it writes
    their reference counts). Measured: a few per cent of the drawing time.
    """
    global _SHARED
    _SHARED = value
    gc.freeze()


class FigureStream:
    """Figures drawn while the caller goes on: :meth:`submit` each job, then :meth:`results`.

    The results come in the order the jobs were submitted.
    With ``workers`` (default: the cores) above 1 and at least ``per_worker`` (default
    :data:`FIGURES_PER_WORKER`; 1 for figures that each take much longer than a process start) of
    the ``expected`` jobs per worker, the jobs go to a pool of worker processes at once, so the first
    figures are drawn while the caller computes the next runs; else they are drawn here, by
    :meth:`results` (and always in a daemonic process, which may not start others). ``fn`` must be
    a module-level function that catches its own errors and returns
    what went wrong (:func:`qpsteer.campaign.draw_figures`). Use it as a context manager (or call
    :meth:`close`), so the pool is shut down if the caller fails. ``shared``: what every job reads,
    given to the workers once (:func:`shared`), not with each job.

    Raises:
        SignatureError: ``fn`` cannot be pickled (on any number of workers, so that a script that
            runs on one core runs on many).
        InputTypeError: From :meth:`submit`, in a pool: a job that cannot be pickled.
    """

    def __init__(
        self,
        fn: Callable[[Any], R],
        expected: int,
        workers: int | None = None,
        per_worker: int = FIGURES_PER_WORKER,
        shared: Any = None,
    ) -> None:
        n = max(1, workers if workers is not None else (os.cpu_count() or 1))
        _sendable(fn)
        self._fn = fn
        self._shared = shared
        self._items: list[Any] = []
        self._pool: ProcessPoolExecutor | None = None
        # a daemonic process (a multiprocessing pool's worker, say) may not start processes: here
        if n > 1 and expected >= per_worker * n and not multiprocessing.current_process().daemon:
            # what every worker needs, imported once here (forked workers inherit it)
            import matplotlib.backends.backend_agg  # noqa: F401
            import PIL.PngImagePlugin  # noqa: F401

            methods = multiprocessing.get_all_start_methods()
            context = multiprocessing.get_context("fork" if "fork" in methods else None)
            self._pool = ProcessPoolExecutor(
                max_workers=min(n, expected), mp_context=context, initializer=_worker_start,
                initargs=(shared,),
            )  # fmt: skip

    @property
    def parallel(self) -> bool:
        """Whether the jobs go to worker processes."""
        return self._pool is not None

    def submit(self, job: Any) -> None:
        """Queue one job (a worker starts on it at once when there is a pool).

        Raises:
            InputTypeError: There is a pool, and ``job`` cannot be pickled (nothing is queued).
        """
        if self._pool is None:
            self._items.append(job)
            return
        try:
            blob = pickle.dumps((self._fn, job), pickle.HIGHEST_PROTOCOL)
        except Exception as exc:
            raise InputTypeError(
                f"figure job {len(self._items)} cannot be sent to a worker process "
                f"({type(exc).__name__}: {exc}); a job must be picklable (numbers, strings, paths, "
                "arrays, tuples of them, instances of module-level classes)"
            ) from None
        self._items.append(self._pool.submit(_call, blob))

    def results(self, meanwhile: Callable[[], object] | None = None) -> list[Any]:
        """Every job's result, in order, and the pool shut down.

        ``meanwhile`` is called here while the workers draw (after the figures when they are drawn
        here).
        """
        global _SHARED
        try:
            if self._pool is None:
                before, _SHARED = _SHARED, self._shared
                try:
                    out = [self._fn(job) for job in self._items]
                finally:
                    _SHARED = before
                if meanwhile is not None:
                    meanwhile()
                return out
            if meanwhile is not None:
                meanwhile()
            return [future.result() for future in self._items]
        finally:
            self.close()

    def close(self) -> None:
        """Shut the pool down (jobs not started are cancelled)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> FigureStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def map_figures(
    fn: Callable[[Any], R],
    jobs: Sequence[Any],
    workers: int | None = None,
    meanwhile: Callable[[], object] | None = None,
    per_worker: int = FIGURES_PER_WORKER,
    shared: Any = None,
) -> list[R]:
    """``[fn(job) for job in jobs]``, by ``workers`` processes (default: the cores) when it pays.

    ``fn`` must be a module-level function (it is sent to the workers by name) that catches its own
    errors and returns what went wrong, as :func:`qpsteer.campaign.draw_figures` does.
    ``meanwhile`` is called here while the workers draw (after the figures when there are none):
    other output of the same run, such as a report. ``per_worker``: as :class:`FigureStream` has it.
    ``shared``: what every job reads, :func:`shared` in the job (given to each worker once).
    :class:`FigureStream` with every job at once.

    Raises:
        SignatureError: ``fn`` cannot be pickled.
        InputTypeError: A job cannot be pickled, when the jobs go to worker processes.
    """
    with FigureStream(fn, len(jobs), workers, per_worker, shared) as stream:
        for job in jobs:
            stream.submit(job)
        return stream.results(meanwhile)
