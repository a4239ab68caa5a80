"""The figures of a campaign: one per run, one overview per maneuver, drawn in parallel where it pays.

:func:`draw_figures` draws a list of jobs (:func:`_draw` each: a run's figure or a maneuver's
overview) by :func:`qpsteer.plots.parallel.map_figures`; :func:`figure_jobs` lists a campaign's,
and :func:`record_figures` puts each outcome on its run.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from qpsteer.campaign import RunResult

__all__ = ["draw_figures", "figure_jobs", "record_figures", "safe_name"]


def safe_name(name: str) -> str:
    """A law or maneuver name as a file-name part: ``'+'`` becomes ``'_plus_'``, odd characters ``'_'``.

    >>> safe_name("qp-sr+null")
    'qp-sr_plus_null'
    """
    return re.sub(r"[^A-Za-z0-9._-]", "_", name.replace("+", "_plus_"))


def _draw(job: tuple[str, Any, str, int]) -> str:
    """Draw one figure and save it; ``""``, or why it failed (in a worker process or here).

    ``job``: ``("run", (trajectory, rate limit), path, dpi)`` or
    ``("overview", (trajectories, rate limit, title), path, dpi)``.
    """
    from qpsteer import plots

    kind, payload, path, dpi = job
    try:
        if kind == "run":
            traj, limit = payload
            fig = plots.plot_trajectory(traj, rate_limit=limit)
        else:
            trajs, limit, title = payload
            fig = plots.plot_comparison(trajs, rate_limit=limit, title=title)
        fig.savefig(path, dpi=dpi)
    except Exception as exc:  # a plotting bug must not lose the other runs
        return f"figure failed: {type(exc).__name__}: {exc}"
    return ""


def draw_figures(
    jobs: Sequence[tuple[str, Any, str, int]],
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


def figure_jobs(
    runs: Sequence[RunResult], maneuvers: dict[str, Any], folder: Path, fmt: str, dpi: int
) -> tuple[list[tuple[str, Any, str, int]], list[RunResult | str]]:
    """A campaign's figures (one per run with a trajectory, one overview per maneuver), and what each is."""
    jobs: list[tuple[str, Any, str, int]] = []
    drawn: list[RunResult | str] = []
    for r in runs:
        if r.trajectory is not None:
            jobs.append(("run", (r.trajectory, r.rate_limit), str(folder / f"{r.stem}.{fmt}"), dpi))
            drawn.append(r)
    for name, man in maneuvers.items():
        trajs = [r.trajectory for r in runs if r.maneuver == name and r.trajectory is not None]
        if trajs:
            overview = f"{safe_name(name)}_overview.{fmt}"
            title = f"{name} — law comparison"
            jobs.append(("overview", (trajs, man.rate_limit, title), str(folder / overview), dpi))
            drawn.append(overview)
    return jobs, drawn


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
