"""Paper-style figures of closed-loop attitude runs: :func:`plot_attitude`, :func:`plot_attitude_comparison`.

Each builds a :class:`matplotlib.figure.Figure` directly (no ``pyplot`` state), so they work
headless and in notebooks alike::

    from qpsteer.attitude.problem import load_attitude_problem, run_problem
    from qpsteer.attitude.plots import plot_attitude

    problem = load_attitude_problem("slew_60deg")
    traj = run_problem(problem, "sr+null")
    plot_attitude(traj, rate_limit=problem.rate_limit, h_ref=problem.array.h_ref).savefig("slew.png")

Units: time s, attitude error deg, body rates deg/s, moments N m, gimbal rates rad/s, momentum
N m s; the singularity measure is drawn normalised, ``m / h_ref^3`` (that of the unit array).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from qpsteer.attitude.summary import SETTLE_DEG, check_runs, settling_time
from qpsteer.attitude.trajectory import AttitudeTrajectory
from qpsteer.errors import ParameterError
from qpsteer.model.array import cmg_numbers, locked_note
from qpsteer.plots._layout import (
    Margins,
    fixed_grid,
    foot_at_bottom,
    lift_titles_over_offsets,
    no_label_search,
    overlay_style,
    panel_title,
    plot_components,
    room_for_title,
    thin_log_ticks,
    title_at_top,
)
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT

__all__ = ["attitude_title", "plot_attitude", "plot_attitude_comparison"]

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
_LIMIT_COLOR = "tab:red"
_END_COLOR = "0.35"

#: The panels' margins, inches (:mod:`qpsteer.plots._layout`: computed once, not per drawing), of
#: :func:`plot_attitude` (its footnote below the time axis) and :func:`plot_attitude_comparison`
#: (before its legend's rows); a two-line title gets more room (``room_for_title``).
_RUN_MARGINS = Margins(bottom=0.75)
_COMPARISON_MARGINS = Margins(bottom=0.55)
#: Columns of the comparison's legend (more laws take more rows), and a row's height, inches.
_LEGEND_COLUMNS, _LEGEND_ROW = 4, 0.22


def attitude_title(traj: AttitudeTrajectory, problem: str = "") -> str:
    """The default title: law, problem and how the run ended."""
    name = problem or str(traj.meta.get("problem", "")) or "attitude run"
    t_last = float(traj.t[-1])
    how = (
        f"success (t = 0 to {t_last:.3g} s)"
        if traj.status == "success"
        else f"{traj.status} at t = {t_last:.4g} s"
    )
    failure = locked_note(traj.meta)
    if traj.meta.get("engine") == "basilisk":
        name += f" in Basilisk ({traj.meta.get('rotors', 'matched')} rotors)"
    return f"{traj.law or 'law'} — {name}: {how}" + (f"\n{failure}" if failure else "")


def _limit_lines(ax: Axes, rate_limit: float, both: bool) -> None:
    sign = "±" if both else ""
    ax.axhline(rate_limit, color=_LIMIT_COLOR, ls="--", lw=1.2, label=f"{sign}{rate_limit:g} rad/s limit")
    if both:
        ax.axhline(-rate_limit, color=_LIMIT_COLOR, ls="--", lw=1.2)


def _mark_end(axes: Sequence[Axes], traj: AttitudeTrajectory, color: str = _END_COLOR) -> None:
    if traj.status == "success":
        return
    for ax in axes:
        ax.axvline(float(traj.t[-1]), color=color, ls=":", lw=1.5)


def _finish(axes: Sequence[Axes], t_stop: float, bottom: Sequence[Axes]) -> None:
    axes[0].set_xlim(0.0, t_stop if t_stop > 0 else 1.0)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        ax.yaxis.label.set_fontsize(9)
        if ax not in bottom:
            ax.tick_params(labelbottom=False)
            no_label_search(ax.xaxis)  # the time axis is labelled on the bottom row only
    for ax in bottom:
        ax.set_xlabel("time t (s)")


def plot_attitude(
    traj: AttitudeTrajectory,
    rate_limit: float = DEFAULT_RATE_LIMIT,
    *,
    h_ref: float = 1.0,
    t_end: float | None = None,
    title: str | None = None,
    problem: str = "",
) -> Figure:
    """The figure of one closed-loop run: six panels, time on every horizontal axis.

    1. attitude error angle, deg (tracking error against the controller's reference), with the
       0.1 deg settling band and the settling time;
    2. body rates omega_x, omega_y, omega_z, deg/s;
    3. internal moment on the body per axis, N m: delivered solid, commanded dashed;
    4. gimbal rates per CMG, rad/s: actual solid, commanded dotted, the rate limit dashed red;
    5. singularity measure ``m / h_ref^3``, with its minimum marked;
    6. array momentum components, body frame, N m s.

    A run that ended early gets a dotted vertical line at its last sample on every panel; the time
    axis spans 0 to ``t_end`` so the early end is visible.

    Args:
        traj: A closed-loop run.
        rate_limit: Gimbal rate limit, rad/s (the problem's ``rate_limit``).
        h_ref: The array's largest rotor momentum, N m s (``array.h_ref``), to normalise m.
        t_end: The planned final time, s (default: the last sample).
        title: Figure title (default :func:`attitude_title`).
        problem: The problem's name for the title (default ``traj.meta["problem"]``).

    Raises:
        InputTypeError: ``traj`` is not an AttitudeTrajectory.
        ParameterError: ``rate_limit`` or ``h_ref`` is not a finite number > 0.
    """
    check_runs([traj], rate_limit, h_ref)
    heading = title if title is not None else attitude_title(traj, problem)
    fig = Figure(figsize=(11.0, 10.0))
    grid = fixed_grid(fig, 3, 2, room_for_title(_RUN_MARGINS, heading))
    ax_e = fig.add_subplot(grid[0, 0])
    ax_w, ax_tau, ax_g, ax_m, ax_h = (
        fig.add_subplot(grid[i, j], sharex=ax_e) for i, j in ((0, 1), (1, 0), (1, 1), (2, 0), (2, 1))
    )
    axes = [ax_e, ax_w, ax_tau, ax_g, ax_m, ax_h]
    t = traj.t
    style: dict[str, Any] = {"marker": "o", "ms": 4} if t.size < 3 else {}

    ax_e.plot(t, traj.error_angle_deg, color="k", lw=1.5, **style)
    ax_e.axhline(SETTLE_DEG, color="0.5", ls=":", lw=1.0, label=f"{SETTLE_DEG:g} deg")
    settle = settling_time(traj)
    settle_txt = "no reference" if not traj.meta.get("has_reference", True) else (
        "not settled" if settle is None else f"within {SETTLE_DEG:g} deg of the target from {settle:.3g} s"
    )  # fmt: skip
    what = "error" if traj.meta.get("has_reference", True) else "change from q0"
    ax_e.set_ylabel(f"attitude {what} (deg)")
    panel_title(
        ax_e, f"Attitude {what} (peak {np.max(traj.error_angle_deg):.3g} deg; {settle_txt})", fontsize=10
    )
    ax_e.set_ylim(bottom=0.0)
    ax_e.legend(loc="best", fontsize=8)

    plot_components(ax_w, t, traj.omega_deg, "ω_{axis}", lw=1.5, **style)
    ax_w.set_ylabel("body rate (deg/s)")
    panel_title(ax_w, "Body rates (body frame)", fontsize=10)
    ax_w.legend(loc="best", fontsize=8)

    plot_components(ax_tau, t, traj.torque, "τ_{axis} delivered", lw=1.5, **style)
    plot_components(ax_tau, t, traj.torque_cmd, "τ_{axis} commanded", lw=1.0, ls="--")
    gap = np.linalg.norm(traj.torque_cmd - traj.torque, axis=1)
    ax_tau.set_ylabel("internal moment τ (N m)")
    panel_title(ax_tau, f"Commanded vs delivered moment (max ‖Δτ‖ = {np.max(gap):.3g} N m)", fontsize=10)
    ax_tau.legend(loc="best", fontsize=7, ncol=2)

    for i, k in enumerate(cmg_numbers(traj.meta, traj.theta_dot.shape[1])):
        color = _COLORS[i % len(_COLORS)]
        ax_g.plot(t, traj.theta_dot[:, i], color=color, lw=1.5, label=f"θ̇_{k} (CMG {k})", **style)
        ax_g.plot(t, traj.theta_dot_cmd[:, i], color=color, lw=0.9, ls=":")
    _limit_lines(ax_g, rate_limit, both=True)
    peak_cmd = float(np.max(np.abs(traj.theta_dot_cmd)))
    lim = max(1.25 * rate_limit, 1.1 * min(peak_cmd, 10.0 * rate_limit))
    ax_g.set_ylim(-lim, lim)
    ax_g.set_ylabel("gimbal rate (rad/s)")
    panel_title(ax_g, f"Gimbal rates, dotted: command (peak {peak_cmd:.3g} rad/s)", fontsize=10)
    ax_g.legend(loc="upper right", fontsize=7, ncol=3)

    m = traj.m / float(h_ref) ** 3
    ax_m.plot(t, m, color="k", lw=1.5, **style)
    i_min = int(np.argmin(m))
    ax_m.plot(t[i_min], m[i_min], "v", color=_LIMIT_COLOR, ms=7)
    t_stop = max(float(t_end) if t_end is not None else 0.0, float(t[-1]))
    left = t[i_min] > 0.6 * t_stop
    ax_m.annotate(
        f"min {m[i_min]:.3g} at t = {t[i_min]:.3g} s",
        xy=(t[i_min], m[i_min]),
        xytext=(-8 if left else 8, 10),
        textcoords="offset points", ha="right" if left else "left", fontsize=8,
    )  # fmt: skip
    ax_m.set_ylim(bottom=0.0, top=max(1.18 * float(np.max(m)), 1e-6))
    ax_m.set_ylabel("m / h_ref³ (-)")
    panel_title(ax_m, "Singularity measure m = √det(J Jᵀ), normalised", fontsize=10)

    plot_components(ax_h, t, traj.h, "h_{axis}", lw=1.5, **style)
    ax_h.set_ylabel("array momentum h (N m s)")
    panel_title(ax_h, "Array momentum (body frame)", fontsize=10)
    ax_h.legend(loc="best", fontsize=8)

    _finish(axes, t_stop, bottom=[ax_m, ax_h])
    _mark_end(axes, traj)
    title_at_top(fig, heading)
    controller = traj.controller.split("(", 1)[0]
    foot = f"controller: {controller}; servo: {traj.meta.get('servo', '')}  —  {traj.message}"
    foot_at_bottom(fig, foot if len(foot) <= 170 else foot[:167] + "...", fontsize=7)
    lift_titles_over_offsets(fig)
    return fig


def plot_attitude_comparison(
    trajs: Sequence[AttitudeTrajectory],
    rate_limit: float = DEFAULT_RATE_LIMIT,
    *,
    h_ref: float = 1.0,
    t_end: float | None = None,
    title: str = "",
) -> Figure:
    """Several laws on one problem: one colour per law, four panels.

    Attitude error angle (deg), the largest commanded gimbal rate (rad/s, with the rate limit),
    the moment error ``|torque_cmd - torque|`` (N m) and ``m / h_ref^3``. A run that ended early ends
    in a cross. The legend gives every law's status.

    Args:
        trajs: The runs, at least one.
        rate_limit: Gimbal rate limit, rad/s.
        h_ref: The array's largest rotor momentum, N m s.
        t_end: The planned final time, s (default: the latest last sample).
        title: The problem's name, for the title.

    Raises:
        InputTypeError: An element is not an AttitudeTrajectory.
        ParameterError: No runs, or ``rate_limit`` / ``h_ref`` not a finite number > 0.
    """
    if not trajs:
        raise ParameterError("plot_attitude_comparison needs at least one trajectory")
    check_runs(trajs, rate_limit, h_ref)
    heading = f"{title or 'attitude problem'}: {len(trajs)} steering laws in closed loop"
    fig = Figure(figsize=(12.0, 8.0))
    ncol = min(len(trajs), _LEGEND_COLUMNS)
    legend_rows = -(-len(trajs) // ncol)
    bottom = _COMPARISON_MARGINS.bottom + _LEGEND_ROW * legend_rows + 0.1
    grid = fixed_grid(fig, 2, 2, room_for_title(replace(_COMPARISON_MARGINS, bottom=bottom), heading))
    ax_e = fig.add_subplot(grid[0, 0])
    ax_r, ax_tau, ax_m = (fig.add_subplot(grid[i, j], sharex=ax_e) for i, j in ((0, 1), (1, 0), (1, 1)))
    axes = [ax_e, ax_r, ax_tau, ax_m]
    peak = 0.0
    for n, traj in enumerate(trajs):
        color = f"C{n % 10}"
        # earlier laws wider, each of four its own dash: a law that retraces another stays visible
        style = overlay_style(n, len(trajs))
        rate = np.max(np.abs(traj.theta_dot_cmd), axis=1)
        peak = max(peak, float(np.max(rate)))
        series = (
            (ax_e, traj.error_angle_deg),
            (ax_r, rate),
            (ax_tau, np.linalg.norm(traj.torque_cmd - traj.torque, axis=1)),
            (ax_m, traj.m / float(h_ref) ** 3),
        )
        label = f"{traj.law}: {traj.status}" + ("" if traj.success else f" at {traj.t[-1]:.3g} s")
        for ax, values in series:
            ax.plot(traj.t, values, color=color, **style, label=label if ax is ax_e else None)
            if not traj.success:
                ax.plot(traj.t[-1], values[-1], "x", color=color, ms=8, mew=2)
    _limit_lines(ax_r, rate_limit, both=False)
    if peak > 10.0 * rate_limit:
        ax_r.set_yscale("log")
        thin_log_ticks(ax_r)
    what = "error" if any(tr.meta.get("has_reference", True) for tr in trajs) else "change from q0"
    ax_e.set_ylabel(f"attitude {what} (deg)")
    panel_title(ax_e, f"Attitude {what} angle", fontsize=10)
    ax_r.set_ylabel("max |θ̇_cmd| (rad/s)")
    panel_title(ax_r, "Largest commanded gimbal rate", fontsize=10)
    ax_tau.set_ylabel("‖τ_cmd - τ‖ (N m)")
    panel_title(ax_tau, "Moment error: commanded vs delivered", fontsize=10)
    ax_m.set_ylabel("m / h_ref³ (-)")
    panel_title(ax_m, "Singularity measure, normalised", fontsize=10)
    t_stop = max([float(t_end) if t_end is not None else 0.0, *(float(tr.t[-1]) for tr in trajs)])
    _finish(axes, t_stop, bottom=[ax_tau, ax_m])
    ax_r.legend(loc="best", fontsize=8)
    fig.legend(
        *ax_e.get_legend_handles_labels(),
        loc="lower center",
        bbox_to_anchor=(0.5, 0.05 / fig.get_size_inches()[1]),
        ncol=ncol,
        fontsize=8,
    )
    title_at_top(fig, heading)
    lift_titles_over_offsets(fig)
    return fig
