"""The figures of a campaign: one per run, one overview per maneuver, drawn in parallel where it pays.

:func:`draw_figures` draws a list of jobs (:func:`_draw` each: a run's figure or a maneuver's
overview) by :func:`qpsteer.plots.parallel.map_figures`. A campaign's jobs are :func:`run_job`'s
and :func:`overview_jobs`'s, :func:`figure_stream` draws them as the runs finish, and
:func:`record_figures` puts each outcome on its run.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from qpsteer._names import safe_name

if TYPE_CHECKING:
    from qpsteer.campaign import RunResult
    from qpsteer.plots.parallel import FigureStream

__all__ = [
    "draw_figures",
    "figure_stream",
    "overview_jobs",
    "record_figures",
    "run_job",
    "safe_name",
]


#: Per thread (and so per worker process): the last run figure, whose panels the next one reuses.
_reused = threading.local()


def _draw(job: Job) -> str:
    """Draw one figure and save it; ``""``, or why it failed (in a worker process or here).

    ``job``: ``("run", (trajectory, rate limit), path, dpi)`` or
    ``("overview", (trajectories, rate limit, title), path, dpi)``.
    """
    from qpsteer import plots
    from qpsteer.plots._layout import save_figure

    kind, payload, path, dpi = job
    try:
        if kind == "run":
            traj, limit = payload
            # one run figure per thread, its panels reused (plot_trajectory gives the same pixels)
            fig = _reused.figure = plots.plot_trajectory(
                traj, rate_limit=limit, fig=getattr(_reused, "figure", None)
            )
        else:
            trajs, limit, title = payload
            fig = plots.plot_comparison(trajs, rate_limit=limit, title=title)
        save_figure(fig, path, dpi)
    except Exception as exc:  # a plotting bug must not lose the other runs
        return f"figure failed: {type(exc).__name__}: {exc}"
    return ""


def draw_figures(
    jobs: Sequence[Job],
    workers: int | None = None,
    meanwhile: Callable[[], object] | None = None,
) -> list[str]:
    """Draw the figures of ``jobs`` (see :func:`_draw`), in parallel where it pays; one error text each.

    With ``workers`` (default: the number of cores) above 1 and enough figures per worker, the
    figures are drawn by that many processes (:func:`qpsteer.plots.parallel.map_figures`):
    matplotlib's rendering is most of ``reproduce``'s time, and each figure is independent.
    ``meanwhile`` is called here as they are drawn (the report).
    """
    from qpsteer.plots.parallel import map_figures

    return map_figures(_draw, jobs, workers, meanwhile)


Job = tuple[str, Any, str, int]


def run_job(result: RunResult, folder: Path, fmt: str, dpi: int) -> Job | None:
    """The job of one run's figure ``<stem>.<fmt>`` (None for a run without a trajectory)."""
    if result.trajectory is None:
        return None
    return ("run", (result.trajectory, result.rate_limit), str(folder / f"{result.stem}.{fmt}"), dpi)


def overview_jobs(
    runs: Sequence[RunResult], maneuvers: dict[str, Any], folder: Path, fmt: str, dpi: int
) -> list[tuple[Job, str]]:
    """The overview of each maneuver with a trajectory: its job and its file name."""
    jobs: list[tuple[Job, str]] = []
    for name, man in maneuvers.items():
        trajs = [r.trajectory for r in runs if r.maneuver == name and r.trajectory is not None]
        if trajs:
            overview = f"{safe_name(name)}_overview.{fmt}"
            title = f"{name} — law comparison"
            jobs.append((("overview", (trajs, man.rate_limit, title), str(folder / overview), dpi), overview))
    return jobs


def figure_stream(expected: int, workers: int | None = None) -> FigureStream:
    """A :class:`qpsteer.plots.parallel.FigureStream` of :func:`_draw`: figures drawn as runs finish.

    ``expected``: about how many figures there will be (it decides whether workers pay).
    """
    from qpsteer.plots.parallel import FigureStream

    return FigureStream(_draw, expected, workers)


def record_figures(drawn: Sequence[RunResult | str], errors: Sequence[str], fmt: str) -> list[str]:
    """Each run's figure (or its error) on its result; the overviews drawn, by file name."""
    overviews: list[str] = []
    for target, error in zip(drawn, errors, strict=True):
        if not isinstance(target, str):  # a run's RunResult
            if error:
                target.error = error
            else:
                target.figure = f"{target.stem}.{fmt}"
        elif not error:
            overviews.append(target)
    return overviews
