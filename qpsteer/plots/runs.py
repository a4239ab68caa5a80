r"""One run's paper-style figure (Bedrossian et al., Figs. 2-7): :func:`plot_trajectory`.

Also the helpers the comparison figures share (:mod:`qpsteer.plots.comparison`). Both are
re-exported by :mod:`qpsteer.plots`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import AutoLocator, NullLocator, ScalarFormatter

from qpsteer._validate import FloatArray
from qpsteer.errors import ParameterError
from qpsteer.model.array import locked_note
from qpsteer.plots._layout import (
    Margins,
    fixed_grid,
    foot_at_bottom,
    lift_titles_over_offsets,
    no_label_search,
    panel_title,
    plot_components,
    thin_log_ticks,
    title_at_top,
)
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT
from qpsteer.sim.simulator import Trajectory

__all__ = ["plot_trajectory", "trajectory_title"]

_LIMIT_COLOR = "tab:red"
_MINUS = "\N{MINUS SIGN}"
_END_COLOR = "0.35"
#: Use a log rate axis when the largest rate exceeds this multiple of the rate limit.
_LOG_RATE_FACTOR = 10.0
#: Smallest magnitude drawn on the logarithmic projection panels.
_MAG_FLOOR = 1e-10
#: Torque errors below this, N m, are drawn as zero (round-off, solver tolerance).
_EXACT_TORQUE = 1e-6


def _check(traj: Any, rate_limit: float) -> None:
    if not isinstance(traj, Trajectory):
        raise ParameterError(f"expected a qpsteer Trajectory, got {type(traj).__name__}")
    if not (isinstance(rate_limit, (int, float)) and np.isfinite(rate_limit) and rate_limit > 0):
        raise ParameterError(f"rate_limit must be a finite number > 0 rad/s, got {rate_limit!r}")


def _law_label(traj: Trajectory) -> str:
    return traj.law or "law"


def trajectory_title(traj: Trajectory) -> str:
    """The default title of :func:`plot_trajectory`: law, maneuver and how the run ended."""
    maneuver = traj.maneuver or "custom request"
    t_last = float(traj.t[-1])
    if traj.status == "success":
        how = f"success (t = 0 to {t_last:.3g} s)"
    else:
        how = f"{traj.status} at t = {t_last:.4g} s"
    return f"{_law_label(traj)} — {maneuver}: {how}"


def _limit_line(ax: Axes, rate_limit: float) -> None:
    ax.axhline(rate_limit, color=_LIMIT_COLOR, ls="--", lw=1.2, label=f"{rate_limit:g} rad/s limit")


#: The panels' margins of a run's figure, inches (:mod:`qpsteer.plots._layout`; its footnote below).
_RUN_MARGINS = Margins(bottom=0.75)


def _style_line(n: int) -> dict[str, Any]:
    """Markers for very short trajectories, where a line would not show."""
    return {"marker": "o", "ms": 4} if n < 3 else {}


def _rate_scale(ax: Axes, peak: float, rate_limit: float) -> None:
    if peak > _LOG_RATE_FACTOR * rate_limit:
        ax.set_yscale("log")
    else:
        ax.set_ylim(0.0, max(1.15 * peak, 1.6 * rate_limit))  # headroom for the legend


def _mark_end(axes: Sequence[Axes], traj: Trajectory, annotate: Axes | None) -> None:
    """A vertical line where a run ended early, with a note on ``annotate``."""
    if traj.status == "success":
        return
    t_last = float(traj.t[-1])
    for ax in axes:
        ax.axvline(t_last, color=_END_COLOR, ls=":", lw=1.5)
    if annotate is not None:
        annotate.annotate(
            f"{traj.status}: run ended\nat t = {t_last:.4g} s",
            xy=(t_last, 0.8),
            xycoords=("data", "axes fraction"),
            xytext=(6, 0),
            textcoords="offset points",
            ha="left",
            va="center",
            fontsize=8,
            color=_END_COLOR,
            bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": _END_COLOR, "alpha": 0.9},
        )


def _magnitude(values: FloatArray) -> FloatArray:
    mag = np.abs(np.asarray(values, dtype=float))
    return np.where(mag > _MAG_FLOOR, mag, np.nan)


def _plot_magnitude(ax: Axes, t: FloatArray, values: FloatArray, color: str, label: str) -> None:
    mag = _magnitude(values)
    ax.plot(t, mag, color=color, lw=1.4, label=label, **_style_line(t.size))
    if np.any(np.isfinite(mag)):
        ax.set_yscale("log")
    else:
        ax.set_ylim(0.0, 1.0)
        ax.text(
            0.5, 0.5, f"below {_MAG_FLOOR:g} throughout (zero)", transform=ax.transAxes,
            ha="center", va="center", color="0.4",
        )  # fmt: skip


def _plot_direction(ax: Axes, t: FloatArray, values: FloatArray, color: str) -> None:
    vals = np.asarray(values, dtype=float)
    sign = np.where(np.abs(vals) > _MAG_FLOOR, np.sign(vals), 0.0)
    if t.size > 1:
        ax.step(t, sign, where="post", color=color, lw=1.4)
    else:
        ax.plot(t, sign, "o", color=color)
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_ylim(-1.4, 1.4)
    ax.set_yticks([-1, 0, 1])
    ax.set_yticklabels([f"{_MINUS}1", "0", "+1"])


#: The attribute of a Figure that :func:`plot_trajectory` drew: its eight panels, and the figure's
#: artists as it left them (a figure changed since is cleared, not reused).
_PANELS = "_qpsteer_run_panels"


def _run_panels(fig: Figure | None) -> tuple[Figure, list[Axes]]:
    """The figure and the eight panels of a run's figure: new, or emptied in place for the next run.

    A figure :func:`plot_trajectory` drew before keeps its panels, their axes and their ticks
    (building them is about a third of drawing a figure); everything a run puts on them is removed
    and every setting it makes is set back, so the next figure is the one a new Figure would give,
    pixel for pixel (a test draws runs of every kind both ways). Any other figure, or one that
    has had artists added or removed since, is cleared.
    """
    drawn = getattr(fig, _PANELS, None)
    if fig is not None and drawn is not None and drawn[1] == fig.get_children():
        axes: list[Axes] = drawn[0]
        for ax in axes:
            _empty(ax)
        return fig, axes
    if fig is None:
        fig = Figure(figsize=(11.0, 11.5))
    else:
        fig.clear()
    grid = fixed_grid(fig, 4, 2, _RUN_MARGINS, height_ratios=[1.0, 1.0, 1.0, 0.55])
    first = fig.add_subplot(grid[0, 0])
    axes = [first] + [fig.add_subplot(grid[i // 2, i % 2], sharex=first) for i in range(1, 8)]
    for ax in axes:  # what every run figure has (applied to every tick: once per figure)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        ax.yaxis.label.set_fontsize(9)
    for ax in axes[:6]:
        ax.tick_params(labelbottom=False)
        no_label_search(ax.xaxis)  # the time axis is labelled on the bottom row only
    return fig, axes


def _empty(ax: Axes) -> None:
    """``ax`` without what a run drew and with the settings :func:`plot_trajectory` changes reset."""
    for artist in (*ax.lines, *ax.collections, *ax.patches, *ax.texts, *ax.images):
        artist.remove()
    if ax.legend_ is not None:
        ax.legend_.remove()
    ax.set_yscale("linear")
    ax.yaxis.set_major_locator(AutoLocator())
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(ScalarFormatter())
    ax.set_title("")
    ax.set_xlabel("")
    ax.set_ylabel("")
    ax.relim()
    ax.set_autoscalex_on(True)
    ax.set_autoscaley_on(True)


def plot_trajectory(
    traj: Trajectory,
    rate_limit: float = DEFAULT_RATE_LIMIT,
    title: str | None = None,
    fig: Figure | None = None,
) -> Figure:
    r"""A paper-style multi-panel figure of one run (the layout of Bedrossian et al., Figs. 2-7).

    Panels, left to right and top to bottom:

    1. singularity measure :math:`m = \sqrt{\det(J J^T)}` vs t, with its minimum marked;
    2. largest absolute gimbal rate vs t, rad/s: solid the total :math:`\|\dot\theta\|_\infty`,
       dotted the particular (torque-producing) part :math:`\|\dot\theta_P\|_\infty`, dashed the
       rate limit (the axis turns logarithmic when the peak exceeds ten times the limit);
    3. momentum components :math:`h_x, h_y, h_z`, N m s;
    4. torque error components :math:`\Delta T = \dot h_{des} - J\dot\theta`, N m;
    5. null projection MAG :math:`|\nabla m \cdot n|` (log scale) and torque projection MAG
       :math:`|\nabla m \cdot \dot\theta_P|` (log scale);
    6. their DIR (sign, -1/0/+1).

    A run that ended early (status ``"singular"`` or ``"failed"``) gets a dotted vertical line at
    its last sample on every panel and a note; the time axis always spans 0 to the planned final
    time, so the early end is visible.

    Args:
        traj: A simulated run.
        rate_limit: Hardware gimbal rate limit, rad/s, drawn as a dashed line (pass the run's
            ``Maneuver.rate_limit``; default 2 rad/s).
        title: Figure title; default ``"<law> — <maneuver>: <status>"`` (:func:`trajectory_title`).
        fig: Draw into this Figure; default a new 11 x 11.5 in Figure. A figure this function drew
            before keeps its panels (emptied: the picture is the one a new Figure gives, about a
            third faster to draw); any other is cleared.

    Returns:
        The Figure (save it with ``fig.savefig(path, dpi=100)``).

    Raises:
        ParameterError: ``traj`` is not a Trajectory, or ``rate_limit`` is not a positive number.
    """
    _check(traj, rate_limit)
    fig, axes = _run_panels(fig)
    ax_m, ax_rate, ax_h, ax_err, ax_nmag, ax_tmag, ax_ndir, ax_tdir = axes

    t = np.asarray(traj.t, dtype=float)
    style = _style_line(t.size)

    # 1. Singularity measure.
    ax_m.plot(t, traj.m, color="k", lw=1.5, **style)
    i_min = int(np.argmin(traj.m))
    ax_m.plot(t[i_min], traj.m[i_min], "v", color=_LIMIT_COLOR, ms=7, label="minimum")
    t_stop = max(float(traj.t_end), float(t[-1]))
    on_left = t[i_min] > 0.7 * t_stop
    ax_m.annotate(
        f"min m = {traj.m[i_min]:.3g}\nat t = {t[i_min]:.3g} s",
        xy=(t[i_min], traj.m[i_min]),
        xytext=(-8 if on_left else 8, 10),
        textcoords="offset points",
        ha="right" if on_left else "left",
        fontsize=8,
    )
    ax_m.set_ylim(bottom=0.0, top=max(1.18 * float(np.max(traj.m)), 1e-6))
    ax_m.set_ylabel("singularity measure m (-)")
    panel_title(ax_m, "Singularity measure m = √det(J Jᵀ)", fontsize=10)

    # 2. Maximum absolute gimbal rate.
    total = traj.max_rate
    part = traj.max_rate_particular
    ax_rate.plot(t, total, color="k", lw=1.5, label="total ‖θ̇‖∞", **style)
    ax_rate.plot(t, part, color="tab:blue", lw=1.5, ls=":", label="particular ‖θ̇ₚ‖∞", **style)
    _limit_line(ax_rate, rate_limit)
    _rate_scale(ax_rate, float(max(np.max(total), np.max(part))), rate_limit)
    above = traj.time_above(rate_limit)
    ax_rate.set_ylabel("max |θ̇| (rad/s)")
    panel_title(
        ax_rate,
        f"Max absolute gimbal rate (peak {np.max(total):.3g} rad/s, {above:.2f} s > {rate_limit:g} rad/s)",
        fontsize=10,
    )
    ax_rate.legend(loc="best", fontsize=8)

    # 3. Momentum.
    plot_components(ax_h, t, traj.h, "h_{axis}", lw=1.5, **style)
    ax_h.set_ylabel("momentum h (N m s)")
    panel_title(ax_h, "Array momentum components", fontsize=10)
    ax_h.legend(loc="best", fontsize=8)

    # 4. Torque error.
    plot_components(ax_err, t, traj.torque_error, "ΔT_{axis}", lw=1.5, **style)
    ax_err.axhline(0.0, color="0.6", lw=0.8)
    ax_err.set_ylabel("torque error ΔT (N m)")
    integral = traj.integrated_torque_error()
    integral_txt = f"{integral:.3g}" if integral > 1e-9 else "0"
    panel_title(ax_err, f"Torque error ΔT = ḣ_des {_MINUS} J θ̇ (∫‖ΔT‖dt = {integral_txt} N m s)", fontsize=10)
    ax_err.legend(loc="upper left", fontsize=8)
    err_peak = float(np.max(np.abs(traj.torque_error)))
    if err_peak < _EXACT_TORQUE:  # an exact law: keep round-off from filling the panel
        ax_err.set_ylim(-1.0, 1.0)
        ax_err.text(
            0.5, 0.3, f"|ΔT| < {_EXACT_TORQUE:g} N m throughout (exact to round-off)",
            transform=ax_err.transAxes, ha="center", va="center", color="0.4",
        )  # fmt: skip

    # 5./6. Projections onto grad m.
    _plot_magnitude(ax_nmag, t, traj.null_projection, "tab:purple", "|∇m·n|")
    ax_nmag.set_ylabel("MAG |∇m · n| (1/rad)")
    panel_title(ax_nmag, "Null projection ∇m · n (n: cofactor null vector)", fontsize=10)
    _plot_magnitude(ax_tmag, t, traj.torque_projection, "tab:brown", "|∇m·θ̇ₚ|")
    ax_tmag.set_ylabel("MAG |∇m · θ̇ₚ| (1/s)")
    panel_title(ax_tmag, "Torque projection ∇m · θ̇ₚ", fontsize=10)
    _plot_direction(ax_ndir, t, traj.null_projection, "tab:purple")
    ax_ndir.set_ylabel("DIR sign(∇m · n)")
    _plot_direction(ax_tdir, t, traj.torque_projection, "tab:brown")
    ax_tdir.set_ylabel("DIR sign(∇m · θ̇ₚ)")

    ax_m.set_xlim(0.0, t_stop if t_stop > 0 else 1.0)
    for ax in axes:
        thin_log_ticks(ax)
    for ax in (ax_ndir, ax_tdir):
        ax.set_xlabel("time t (s)")
    _mark_end(axes, traj, annotate=ax_m)

    heading = title if title is not None else trajectory_title(traj)
    foot = f"integration method: {traj.method}"
    if locked_note(traj.meta):
        foot += f"; {locked_note(traj.meta)}"
    if traj.fallbacks:
        foot += f"; fallbacks: {traj.fallbacks} samples"
    if traj.message:
        foot += f"  —  {traj.message}"
    title_at_top(fig, heading)
    foot_at_bottom(fig, foot)
    lift_titles_over_offsets(fig)
    setattr(fig, _PANELS, (axes, fig.get_children()))  # what a later call may reuse, as drawn
    return fig
