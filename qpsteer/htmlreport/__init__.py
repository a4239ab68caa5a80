"""The interactive HTML report: runs, the singular-surface atlas and sweeps, in one offline page.

:func:`write_report` writes ``report.html`` (and ``plotly.min.js`` beside it) into a folder from
what a command has in memory: the runs of ``reproduce``, ``compare`` or ``run``
(:func:`~qpsteer.htmlreport.runs.runs_section`), an atlas
(:func:`~qpsteer.htmlreport.atlas.atlas_section`), a sweep
(:func:`~qpsteer.htmlreport.sweeps.sweeps_section`). :func:`report_folder` builds the same page
from the files those commands wrote (``qpsteer report DIR``)::

    import qpsteer
    from qpsteer.htmlreport import write_report
    from qpsteer.htmlreport.runs import runs_section

    man = qpsteer.load_maneuver("x_axis")
    traj = qpsteer.simulate(man.array, qpsteer.laws.get("sr"), man)
    traj.law, traj.maneuver = "sr", man.name
    write_report("results/report", [runs_section([(traj, man.rate_limit)])])

The page opens offline in any browser: its data are inlined as JSON, the drawing code
(``report.js``) is inlined, and plotly.js is the file beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from qpsteer.htmlreport.page import PAGE, PLOTLY_JS, Section, write_page

__all__ = ["PAGE", "PLOTLY_JS", "Section", "report_folder", "write_report"]


def write_report(out: str | Path, sections: Sequence[Section], title: str = "qpsteer report") -> Path:
    """Write ``report.html`` of ``sections`` (in that order) into ``out``; returns its path.

    Raises:
        ParameterError: No section to write.
        OptionalDependencyError: plotly is not installed.
    """
    from qpsteer.errors import ParameterError

    if not sections:
        raise ParameterError("a report needs at least one section (runs, an atlas or a sweep)")
    what = ", ".join(s.title.lower() for s in sections)
    return write_page(out, sections, title, subtitle=f"Interactive report: {what}.")


def report_folder(
    folder: str | Path, out: str | Path | None = None, *, spec: str | None = None, array: object = None
) -> Path:
    """The report of the files in ``folder`` (written by reproduce, compare, run, atlas or sweep).

    Reads ``summary.csv`` with ``data/*.npz`` (runs saved with ``--save-data``; the trajectory files
    of ``run``), ``atlas.npz`` and ``sweep.parquet`` with ``sweep.json``, whichever are there, and
    writes ``report.html`` into ``out`` (default: ``folder``). A sweep's spec is the one its
    ``sweep.json`` names, or ``spec`` (on ``array``, a :class:`~qpsteer.CMGArray`, if the sweep had
    one).

    Raises:
        ParameterError: ``folder`` holds none of them (the message lists what it looked for).
    """
    from qpsteer.htmlreport.folder import sections_of

    sections = sections_of(Path(folder), spec, array)
    return write_report(out if out is not None else folder, sections)
