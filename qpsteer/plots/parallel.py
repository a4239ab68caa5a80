"""Figures drawn by several processes: matplotlib's layout and rendering are single-threaded.

:func:`map_figures` calls a drawing function on every job, in worker processes when there are
enough jobs to pay for starting them (forked where the platform can, so they start at once and
inherit what the caller set up), else here. Each figure is independent, so the result is the same
either way; the order of the results is the order of the jobs.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

__all__ = ["FIGURES_PER_WORKER", "map_figures"]

#: Figures are drawn in worker processes when there are at least this many per worker.
FIGURES_PER_WORKER = 2

R = TypeVar("R")


def map_figures(
    fn: Callable[[Any], R],
    jobs: Sequence[Any],
    workers: int | None = None,
    meanwhile: Callable[[], object] | None = None,
) -> list[R]:
    """``[fn(job) for job in jobs]``, by ``workers`` processes (default: the cores) when it pays.

    ``fn`` must be a module-level function (it is sent to the workers by name) that catches its own
    errors and returns what went wrong, as :func:`qpsteer.campaign.draw_figures` does.
    ``meanwhile`` is called here while the workers draw (after the figures when there are none):
    other output of the same run, such as a report.
    """
    n = max(1, workers if workers is not None else (os.cpu_count() or 1))
    if n == 1 or len(jobs) < FIGURES_PER_WORKER * n:
        results = [fn(job) for job in jobs]
        if meanwhile is not None:
            meanwhile()
        return results
    # what every worker needs, imported once here (forked workers inherit it)
    import matplotlib.backends.backend_agg  # noqa: F401
    import PIL.PngImagePlugin  # noqa: F401

    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else None)
    with ProcessPoolExecutor(max_workers=min(n, len(jobs)), mp_context=context) as pool:
        futures = [pool.submit(fn, job) for job in jobs]
        if meanwhile is not None:
            meanwhile()
        return [f.result() for f in futures]
