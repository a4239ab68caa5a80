"""Summary rows and their CSV and Markdown files: ``summary.*`` and ``optimize_summary.*``.

Two tables, one set of writers:

- the **run summary** (``qpsteer reproduce`` and ``qpsteer run``): one row per maneuver and law,
  :data:`SUMMARY_FIELDS`, built by :func:`summary_row`, written by :func:`write_summary`;
- the **offline comparison** (``qpsteer optimize``, :func:`qpsteer.offline.optimize_maneuver`): one
  row per method on one maneuver, :data:`OPTIMIZE_FIELDS`, built by :func:`optimize_row`, written
  by :func:`write_optimize_summary`.

The CSV files hold full precision (:func:`write_csv`); the Markdown files round with
:func:`format_number`. Units: time s, rates rad/s, momentum N m s, torque N m.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import qpsteer
from qpsteer._validate import as_path
from qpsteer.errors import ParameterError
from qpsteer.sim.simulator import Trajectory

if TYPE_CHECKING:
    from qpsteer.maneuvers import Maneuver


class SolveSummary(Protocol):
    """What the optimize summary reads of an offline solve (:class:`qpsteer.offline.OfflineResult`)."""

    @property
    def min_m(self) -> float:
        """Smallest singularity measure along the solution."""

    @property
    def max_rate(self) -> float:
        """Largest gimbal rate, rad/s."""

    @property
    def constraint_violation(self) -> float:
        """Largest momentum residual, N m s."""

    @property
    def status(self) -> str:
        """The solver's return status."""

    @property
    def iterations(self) -> int:
        """Solver iterations."""

    @property
    def solve_time(self) -> float:
        """Solver wall time, s."""


__all__ = [
    "OPTIMIZE_FIELDS",
    "SUMMARY_FIELDS",
    "format_number",
    "output_dir",
    "markdown_sections",
    "optimize_markdown",
    "optimize_row",
    "summary_markdown",
    "summary_table",
    "summary_row",
    "write_csv",
    "write_optimize_summary",
    "write_summary",
]

#: ``summary.csv`` columns, in order. ``rate_limit`` (rad/s) is the threshold of ``time_above_limit``.
SUMMARY_FIELDS = (
    "maneuver", "law", "method", "status", "t_final", "min_m", "t_min_m", "max_rate",
    "time_above_limit", "rate_limit", "h_final_x", "h_final_y", "h_final_z", "torque_error_integral",
    "max_torque_error", "fallbacks", "wall_time", "figure", "message",
)  # fmt: skip

#: ``optimize_summary.csv`` columns (and the keys of :func:`optimize_row`), in order.
OPTIMIZE_FIELDS = (
    "method", "status", "t_final", "min_m", "t_min_m", "max_rate", "time_above_limit",
    "max_torque_error", "torque_error_integral", "h_final_x", "h_final_y", "h_final_z",
    "compute_time", "note",
)  # fmt: skip

#: The offline rows of the comparison table (the others are local laws).
_OFFLINE_METHODS = ("ikp", "pointwise-ikp")

#: Torque error integrals below this, N m s, are shown as 0 (an exact law's round-off).
_EXACT_INTEGRAL = 1e-9


def format_number(value: Any, digits: int = 3) -> str:
    """A table cell: a float to ``digits`` significant digits, anything else as ``str``.

    Magnitudes below 1e-3 (other than zero) are written in exponent form with two digits, so a
    solver residual does not print as a long run of zeros; NaN and infinity print as ``nan`` and
    ``inf``.

    >>> format_number(0.70912), format_number(3.0e-7), format_number(12), format_number(1.15474, 4)
    ('0.709', '3.0e-07', '12', '1.155')
    """
    if not isinstance(value, float):
        return str(value)
    if not math.isfinite(value):
        return str(value)
    if value != 0 and abs(value) < 1e-3:
        return f"{value:.1e}"
    return f"{value:.{digits}g}"


def output_dir(path: str | Path) -> Path:
    """``path`` as a directory, created with its parents if needed.

    Raises:
        ParameterError: It cannot be created; the message says why.
    """
    out = as_path(path, "the output directory")
    if out.exists() and not out.is_dir():
        raise ParameterError(f"output directory {out} is a file; name a directory (it is created if missing)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"cannot create output directory {out}: {exc.strerror or exc}") from exc
    return out


def write_csv(path: str | Path, columns: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> Path:
    """Write ``rows`` (dicts keyed by ``columns``) as CSV with a header line; returns the path.

    Missing keys are written empty; keys not in ``columns`` are an error (``ValueError``).
    """
    p = as_path(path, "path")
    with p.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(columns), restval="")
        writer.writeheader()
        writer.writerows(rows)
    return p


# ----------------------------------------------------------------------------------------------
# Run summary: summary.csv, summary.md


def summary_row(
    maneuver: str,
    law: str,
    method: str,
    traj: Trajectory | None,
    rate_limit: float,
    *,
    figure: str = "",
    error: str = "",
) -> dict[str, Any]:
    """One row of ``summary.csv``: a run's :meth:`~qpsteer.Trajectory.summary`, or an error row.

    Args:
        maneuver: The maneuver name.
        law: The law name.
        method: The integration method asked for.
        traj: The run, or None when it raised (then ``status`` is ``"error"`` and ``message`` is
            ``error``).
        rate_limit: Gimbal rate limit, rad/s: the threshold of ``time_above_limit``.
        figure: The run's figure file name, relative to the summary.
        error: What stopped the run (error rows), or what went wrong after it (a failed figure).

    Returns:
        A dict with the keys of :data:`SUMMARY_FIELDS`.
    """
    row: dict[str, Any] = dict.fromkeys(SUMMARY_FIELDS, "")
    if traj is None:
        row.update(maneuver=maneuver, law=law, method=method, status="error", message=error)
        row["rate_limit"] = rate_limit
        return row
    summary = traj.summary(rate_limit=rate_limit)
    row.update({key: summary[key] for key in SUMMARY_FIELDS if key in summary})
    row.update(maneuver=maneuver, law=law, rate_limit=rate_limit, figure=figure)
    if error:
        row["message"] = f"{row['message']}; {error}" if row["message"] else error
    return row


def _limit_text(rows: Sequence[Mapping[str, Any]]) -> tuple[str, str]:
    """The rate limit for the header line and the table's column title."""
    limits = {float(r["rate_limit"]) for r in rows if r["rate_limit"] != ""}
    if len(limits) == 1:
        (limit,) = limits
        return f"rate limit {limit:g} rad/s", f"time > {limit:g} rad/s (s)"
    per_maneuver: dict[str, float] = {}
    for r in rows:
        if r["rate_limit"] != "":
            per_maneuver.setdefault(str(r["maneuver"]), float(r["rate_limit"]))
    listed = ", ".join(f"{name} {limit:g} rad/s" for name, limit in per_maneuver.items())
    return f"rate limits {listed or 'none'}", "time > limit (s)"


def summary_table(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The table of ``summary.md``: one Markdown line per row of :func:`summary_row`, under a header.

    The documentation quotes these lines as they are (``docs/_numbers.py`` regenerates them).
    """
    _, limit_column = _limit_text(rows)
    lines = [
        "| maneuver | law | status | min m | t(min m) (s) | max \\|rate\\| (rad/s) | "
        f"{limit_column} | final h (N m s) | ∫‖ΔT‖dt (N m s) | fallbacks |",
        "|---|---|---|---:|---:|---:|---:|---|---:|---:|",
    ]
    for row in rows:
        if row["status"] == "error":
            lines.append(f"| {row['maneuver']} | {row['law']} | error (see below) | | | | | | | |")
            continue
        status = row["status"]
        if status != "success":
            status += f" at t = {row['t_final']:.4g} s"
        h = "[" + ", ".join(f"{round(row[f'h_final_{c}'], 3) + 0.0:.3f}" for c in "xyz") + "]"
        err = row["torque_error_integral"]
        lines.append(
            f"| {row['maneuver']} | {row['law']} | {status} | {format_number(row['min_m'])} "
            f"| {row['t_min_m']:.3f} | {format_number(row['max_rate'])} | {row['time_above_limit']:.2f} "
            f"| {h} | {format_number(err) if err > _EXACT_INTEGRAL else '0'} | {row['fallbacks']} |"
        )
    return lines


def summary_markdown(
    rows: Sequence[Mapping[str, Any]],
    method: str,
    notes: Sequence[str] = (),
    overviews: Sequence[str] = (),
) -> str:
    """``summary.md``: the rows of :func:`summary_row` as a table, early ends, notes and figure links.

    Args:
        rows: Summary rows, in run order.
        method: The integration method (named in the header).
        notes: Lines for a "Notes" section (skipped laws, ...).
        overviews: Overview figure file names, linked at the end.
    """
    limit_line, _ = _limit_text(rows)
    lines = [
        "# qpsteer summary",
        "",
        f"qpsteer {qpsteer.__version__}, integration method `{method}`, {limit_line}. "
        "Units: time s, rates rad/s, momentum N m s, torque error integral N m s.",
        "",
        *summary_table(rows),
    ]
    lines += markdown_sections(rows, "maneuver", notes, ("Overview figures", list(overviews)))
    return "\n".join(lines) + "\n"


def markdown_sections(
    rows: Sequence[Mapping[str, Any]], case: str, notes: Sequence[str], *more: tuple[str, Sequence[str]]
) -> list[str]:
    """The sections under a summary table: runs that ended early, notes, links to the figures.

    Args:
        rows: The summary rows; each has ``law``, ``status``, ``message``, ``figure`` (a file name or
            empty) and the ``case`` key.
        case: The key that names a row's case (``"maneuver"``, ``"problem"``).
        notes: One bullet each under "Notes".
        more: Further ``(heading, file names)`` link sections after "Figures".

    Returns:
        The Markdown lines (no section for what is empty).
    """
    lines: list[str] = []
    ended = [r for r in rows if r["status"] != "success"]
    if ended:
        lines += ["", "## Runs that did not reach the final time", ""]
        lines += [f"- **{r[case]} / {r['law']}** ({r['status']}): {r['message']}" for r in ended]
    if notes:
        lines += ["", "## Notes", ""]
        lines += [f"- {n}" for n in notes]
    figures = [str(r["figure"]) for r in rows if r["figure"]]
    for heading, names in (("Figures", figures), *more):
        if names:
            lines += ["", f"## {heading}", ""]
            lines += [f"- [{f}]({f})" for f in names]
    return lines


def write_summary(
    out: str | Path,
    rows: Sequence[Mapping[str, Any]],
    method: str,
    notes: Sequence[str] = (),
    overviews: Sequence[str] = (),
) -> tuple[Path, Path]:
    """Write ``summary.csv`` and ``summary.md`` (see :func:`summary_markdown`) into ``out``.

    Returns:
        The paths of ``summary.csv`` and ``summary.md``.
    """
    folder = as_path(out, "out")
    csv_path = write_csv(folder / "summary.csv", SUMMARY_FIELDS, rows)
    md_path = folder / "summary.md"
    md_path.write_text(summary_markdown(rows, method, notes, overviews), encoding="utf-8")
    return csv_path, md_path


# ----------------------------------------------------------------------------------------------
# Offline comparison: optimize_summary.csv, optimize_summary.md


def optimize_row(traj: Trajectory, rate_limit: float, note: str = "") -> dict[str, Any]:
    """One row of ``optimize_summary.csv`` for a run (IKP, pointwise IKP or local law).

    Args:
        traj: The run; its ``law`` is the row's ``method`` and its ``wall_time`` the compute time.
        rate_limit: Gimbal rate limit, rad/s: the threshold of ``time_above_limit``.
        note: The row's note; default the run's message.

    Returns:
        A dict with the keys of :data:`OPTIMIZE_FIELDS`.
    """
    summary = traj.summary(rate_limit)
    row: dict[str, Any] = {key: summary.get(key, "") for key in OPTIMIZE_FIELDS}
    row.update(method=traj.law, compute_time=traj.wall_time, note=note or summary["message"])
    return row


def optimize_table(
    rows: Sequence[Mapping[str, Any]], compute_time: bool = True, round_off: float | None = None
) -> list[str]:
    """The comparison table of ``optimize_summary.md``: a header and one line per row.

    Args:
        rows: Rows of :func:`optimize_row`, IKP first.
        compute_time: With the compute-time column (a machine figure; the docs leave it out).
        round_off: None, or a torque error below it prints as ``< round_off`` (its digits are the
            machine's round-off or the solver's tolerance).
    """
    head = "| method | status | t final (s) | min m | max rate (rad/s) | time > limit (s) "
    head += "| max torque error (N m) |"
    lines = [
        head + (" compute time (s) |" if compute_time else ""),
        "|---|---|---|---|---|---|---|" + "---|" * compute_time,
    ]
    for r in rows:
        cells = [r["method"], r["status"]]
        cells += [format_number(r[k], 4) for k in ("t_final", "min_m", "max_rate", "time_above_limit")]
        error = float(r["max_torque_error"])
        cells.append(
            f"< {round_off:g}"
            if round_off is not None and error < round_off
            else format_number(r["max_torque_error"], 4)
        )
        if compute_time:
            cells.append(format_number(r["compute_time"], 3))
        lines.append("| " + " | ".join(map(str, cells)) + " |")
    return lines


def optimize_markdown(
    rows: Sequence[Mapping[str, Any]],
    maneuver: Maneuver,
    rate_limit: float | None = None,
    notes: Sequence[str] = (),
    ikp: SolveSummary | None = None,
) -> str:
    """``optimize_summary.md``: the comparison table, the IKP's verdict against the local laws, notes.

    Args:
        rows: Rows of :func:`optimize_row`, IKP first.
        maneuver: The maneuver (its name and description head the document).
        rate_limit: Gimbal rate limit, rad/s; default ``maneuver.rate_limit``.
        notes: Further notes (failed solves).
        ikp: The global IKP's result, for the line comparing its min m with the best local law's.
    """
    limit = maneuver.rate_limit if rate_limit is None else rate_limit
    lines = [
        f"# Offline IKP vs local laws: {maneuver.name}",
        "",
        maneuver.description,
        "",
        f"Rate limit {limit:g} rad/s. Torque error: `hdot - J theta_dot` for the local laws; "
        "requested minus delivered mean torque per sample interval for the IKP rows (momentum exact "
        "at the samples). Compute time: wall time of the run (IKP: build, warm start and IPOPT).",
        "",
        *optimize_table(rows),
    ]
    local = [r for r in rows if r["method"] not in _OFFLINE_METHODS]
    if ikp is not None and local:
        best = max(local, key=lambda r: float(r["min_m"]))
        verdict = "higher" if ikp.min_m > float(best["min_m"]) else "NOT higher"
        lines += [
            "",
            f"Global IKP: min m = {ikp.min_m:.4f}, max rate = {ikp.max_rate:.4f} rad/s, constraint "
            f"violation = {ikp.constraint_violation:.1e} N m s, IPOPT {ikp.status} in "
            f"{ikp.iterations} iterations ({ikp.solve_time:.2f} s). That min m is {verdict} than the best "
            f"local law's ({best['method']}: {float(best['min_m']):.4f}).",
        ]
    lines += ["", "Notes:", ""] + [f"- {r['method']}: {r['note']}" for r in rows]
    lines += [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def write_optimize_summary(
    out: str | Path,
    rows: Sequence[Mapping[str, Any]],
    maneuver: Maneuver,
    rate_limit: float | None = None,
    notes: Sequence[str] = (),
    ikp: SolveSummary | None = None,
) -> tuple[Path, Path]:
    """Write ``optimize_summary.csv`` and ``optimize_summary.md`` (:func:`optimize_markdown`) into ``out``.

    Returns:
        The paths of ``optimize_summary.csv`` and ``optimize_summary.md``.
    """
    folder = as_path(out, "out")
    csv_path = write_csv(folder / "optimize_summary.csv", OPTIMIZE_FIELDS, rows)
    md_path = folder / "optimize_summary.md"
    md_path.write_text(optimize_markdown(rows, maneuver, rate_limit, notes, ikp), encoding="utf-8")
    return csv_path, md_path
