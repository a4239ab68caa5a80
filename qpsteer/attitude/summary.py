"""Per-run figures of a closed-loop attitude run, and their CSV and Markdown tables.

:func:`attitude_summary` reduces an :class:`~qpsteer.attitude.AttitudeTrajectory` to one row of
:data:`ATTITUDE_FIELDS`; :func:`write_attitude_summary` writes ``slew_summary.csv`` (full precision,
:func:`qpsteer.report.write_csv`) and ``slew_summary.md`` (rounded with
:func:`qpsteer.report.format_number`). Units: time s, angles deg, gimbal rates rad/s, torque N m,
torque integrals N m s; ``min_m`` is the physical measure sqrt(det(J J^T)) (N^3 m^3 s^3, so
``h_ref^3`` times the unit array's), ``min_m_normalized`` is ``min_m / h_ref^3``.

Integrals are trapezoidal over the control samples. A quantity a run does not define (the settling
time of a run that never settles, or of a controller without a reference attitude) is ``None``: an
empty CSV cell, "-" in the Markdown, never NaN.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_path
from qpsteer.attitude.quaternion import error_angle
from qpsteer.attitude.trajectory import AttitudeTrajectory
from qpsteer.errors import InputTypeError, ParameterError
from qpsteer.report import format_number, markdown_sections, write_csv

__all__ = [
    "ATTITUDE_FIELDS",
    "SETTLE_DEG",
    "attitude_markdown",
    "attitude_table",
    "attitude_summary",
    "check_runs",
    "error_row",
    "settling_time",
    "target_error_deg",
    "write_attitude_summary",
]

#: The settling band of the attitude error, deg.
SETTLE_DEG = 0.1

#: ``slew_summary.csv`` columns, in order.
ATTITUDE_FIELDS = (
    "problem", "law", "status", "t_final", "settling_time", "final_error_deg", "peak_error_deg",
    "peak_rate_cmd", "peak_rate", "time_above_limit", "rate_limit", "min_m", "min_m_normalized",
    "t_min_m", "torque_error_integral", "law_torque_error_integral", "momentum_residual", "wall_time",
    "figure", "message",
)  # fmt: skip


def check_runs(trajs: Sequence[Any], rate_limit: Any, h_ref: Any) -> None:
    """Check the inputs of a run's summary or figure: attitude trajectories and two positive scales.

    Args:
        trajs: The runs; each must be an :class:`AttitudeTrajectory`.
        rate_limit: The gimbal rate limit, rad/s.
        h_ref: The reference momentum, N m s.

    Raises:
        InputTypeError: An element of ``trajs`` is not an AttitudeTrajectory.
        ParameterError: ``rate_limit`` or ``h_ref`` is not a finite number > 0.
    """
    for traj in trajs:
        if not isinstance(traj, AttitudeTrajectory):
            raise InputTypeError(f"expected an AttitudeTrajectory, got {type(traj).__name__}")
    for name, value in (("rate_limit", rate_limit), ("h_ref", h_ref)):
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not np.isfinite(value)
            or value <= 0
        ):
            raise ParameterError(f"{name} must be a finite number > 0, got {value!r}")


def _integral(t: np.ndarray, values: np.ndarray) -> float:
    """Trapezoidal integral of ``values`` (N,) over ``t`` (N,); 0 for fewer than two samples."""
    if len(t) < 2:
        return 0.0
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(t)))


def target_error_deg(traj: AttitudeTrajectory) -> FloatArray:
    """The angle (deg, (N,)) from each sample's attitude to the run's final reference attitude, the target."""
    target = np.broadcast_to(traj.q_ref[-1], traj.q.shape)
    return np.degrees(np.asarray(error_angle(traj.q, target), dtype=float).reshape(-1))


def settling_time(traj: AttitudeTrajectory, band_deg: float = SETTLE_DEG) -> float | None:
    """The first time (s) from which the attitude stays within ``band_deg`` of the target to the end.

    The target is the final reference attitude (:func:`target_error_deg`): for a slew the attitude
    it ends in, for a PD its fixed reference. None when the last sample is outside the band, when
    the run ended early (a status other than ``"success"``: its last reference is not the target),
    or when the run has no reference attitude (``traj.meta["has_reference"]`` False: a moment
    reference).
    """
    if not traj.meta.get("has_reference", True) or traj.status != "success":
        return None
    err = target_error_deg(traj)
    outside = np.flatnonzero(err > band_deg)
    if len(outside) == 0:
        return float(traj.t[0])
    last = int(outside[-1])
    if last == len(err) - 1:
        return None
    return float(traj.t[last + 1])


def attitude_summary(
    traj: AttitudeTrajectory, rate_limit: float, *, problem: str = "", h_ref: float = 1.0, figure: str = ""
) -> dict[str, Any]:
    """One row of :data:`ATTITUDE_FIELDS` for a run.

    Args:
        traj: The run.
        rate_limit: Gimbal rate limit, rad/s, > 0: ``time_above_limit`` is the time the largest
            *commanded* rate exceeds it (the servo clips the actual rates to it).
        problem: The problem's name (default: ``traj.meta["problem"]``).
        h_ref: The array's largest rotor momentum, N m s (``array.h_ref``), for ``min_m_normalized``.
        figure: The run's figure file name, relative to the summary.

    Returns:
        ``settling_time`` (s, or None: :func:`settling_time`), ``final_error_deg`` (deg, to the
        target) and ``peak_error_deg`` (deg, the largest tracking error ``error_angle``),
        ``peak_rate_cmd`` and ``peak_rate`` (rad/s: the largest commanded and actual gimbal rate),
        ``time_above_limit`` (s), ``min_m`` and ``t_min_m`` (s), ``torque_error_integral`` (the
        integral of ``|torque_cmd - torque|``, commanded against delivered, servo lag included, N m s),
        ``law_torque_error_integral`` (the law's own ``|hdot - J theta_dot_cmd|``, N m s),
        ``momentum_residual`` (relative, :meth:`~qpsteer.attitude.AttitudeTrajectory.momentum_residual`).

    Raises:
        InputTypeError: ``traj`` is not an AttitudeTrajectory.
        ParameterError: ``rate_limit`` or ``h_ref`` is not a finite number > 0.
    """
    check_runs([traj], rate_limit, h_ref)
    t = traj.t
    rate_cmd = np.max(np.abs(traj.theta_dot_cmd), axis=1)
    above = (rate_cmd > rate_limit).astype(float)
    # A sample's command is held until the next sample: time above = sum of the held intervals.
    time_above = float(np.sum(above[:-1] * np.diff(t))) if len(t) > 1 else 0.0
    i_min = int(np.argmin(traj.m))
    settle = settling_time(traj)
    return {
        "problem": problem or str(traj.meta.get("problem", "")),
        "law": traj.law,
        "status": traj.status,
        "t_final": float(t[-1]),
        "settling_time": settle,
        "final_error_deg": float(target_error_deg(traj)[-1]),
        "peak_error_deg": float(np.max(traj.error_angle_deg)),
        "peak_rate_cmd": float(np.max(rate_cmd)),
        "peak_rate": float(np.max(np.abs(traj.theta_dot))),
        "time_above_limit": time_above,
        "rate_limit": float(rate_limit),
        "min_m": float(traj.m[i_min]),
        "min_m_normalized": float(traj.m[i_min]) / float(h_ref) ** 3,
        "t_min_m": float(t[i_min]),
        "torque_error_integral": _integral(t, np.linalg.norm(traj.torque_cmd - traj.torque, axis=1)),
        "law_torque_error_integral": _integral(t, np.linalg.norm(traj.torque_error, axis=1)),
        "momentum_residual": traj.momentum_residual(),
        "wall_time": float(traj.wall_time),
        "figure": figure,
        "message": traj.message,
    }


def error_row(problem: str, law: str, rate_limit: float, message: str) -> dict[str, Any]:
    """A row for a run that raised before it produced a trajectory: ``status`` ``"error"``."""
    row: dict[str, Any] = dict.fromkeys(ATTITUDE_FIELDS, None)
    row.update(problem=problem, law=law, status="error", rate_limit=rate_limit, message=message, figure="")
    return row


def _cell(value: Any, digits: int = 3) -> str:
    return "-" if value is None else format_number(value, digits)


def attitude_table(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The table of ``slew_summary.md``: a header and one line per row of :func:`attitude_summary`.

    The documentation quotes these lines as they are (``docs/_numbers.py`` regenerates them).
    """
    lines = [
        "| problem | law | status | settling (s) | peak error (deg) | final error (deg) "
        "| peak cmd rate (rad/s) | peak rate (rad/s) | time > limit (s) | min m / h0^3 "
        "| ∫‖Δτ‖dt (N m s) | law ∫ (N m s) | momentum residual |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if r["status"] == "error":
            lines.append(f"| {r['problem']} | {r['law']} | error (see below) |" + " |" * 10)
            continue
        status = r["status"] if r["status"] == "success" else f"{r['status']} at t = {r['t_final']:.4g} s"
        cells = [
            _cell(r["settling_time"]), _cell(r["peak_error_deg"]), _cell(r["final_error_deg"]),
            _cell(r["peak_rate_cmd"]), _cell(r["peak_rate"]), f"{r['time_above_limit']:.2f}",
            _cell(r["min_m_normalized"]), _cell(r["torque_error_integral"]),
            _cell(r["law_torque_error_integral"]), _cell(r["momentum_residual"], 2),
        ]  # fmt: skip
        lines.append(f"| {r['problem']} | {r['law']} | {status} | " + " | ".join(cells) + " |")
    return lines


def attitude_markdown(rows: Sequence[Mapping[str, Any]], notes: Sequence[str] = ()) -> str:
    """``slew_summary.md``: the rows as a table, the message of every run that ended early, notes, figures."""
    lines = [
        "# qpsteer slew summary",
        "",
        f"Settling: from then on the attitude stays within {SETTLE_DEG:g} deg of the target (the final "
        "reference); peak error: the largest tracking error against the moving reference. Commanded "
        "gimbal rates are the law's, before the servo clips them to the rate limit. ∫‖Δτ‖dt: commanded "
        "against delivered internal moment (servo lag included); law ∫: the law's own torque error. "
        "Momentum residual: drift of the inertial angular momentum over its scale.",
        "",
        *attitude_table(rows),
    ]
    lines += markdown_sections(rows, "problem", notes)
    return "\n".join(lines) + "\n"


def write_attitude_summary(
    out: str | Path, rows: Sequence[Mapping[str, Any]], notes: Sequence[str] = ()
) -> tuple[Path, Path]:
    """Write ``slew_summary.csv`` and ``slew_summary.md`` into ``out``; returns their paths.

    ``None`` cells are written empty in the CSV.
    """
    folder = as_path(out, "out")
    clean = [{k: ("" if v is None else v) for k, v in r.items()} for r in rows]
    csv_path = write_csv(folder / "slew_summary.csv", ATTITUDE_FIELDS, clean)
    md_path = folder / "slew_summary.md"
    md_path.write_text(attitude_markdown(rows, notes), encoding="utf-8")
    return csv_path, md_path
