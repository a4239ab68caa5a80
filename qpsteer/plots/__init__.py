r"""Paper-style figures of simulated runs (Bedrossian et al., Figs. 2-7).

:func:`plot_trajectory` draws one run; :func:`plot_comparison` overlays several laws on one
maneuver; :func:`plot_offline_comparison` overlays the offline IKP and the local laws
(``qpsteer optimize``). Each builds a :class:`matplotlib.figure.Figure` directly (no ``pyplot``
state), so they work headless and in notebooks alike (a Jupyter cell displays a returned Figure)::

    import qpsteer
    from qpsteer.plots import plot_trajectory

    man = qpsteer.load_maneuver("x_axis")
    traj = qpsteer.simulate(man.array, qpsteer.laws.get("null", **man.params_for("null")), man)
    fig = plot_trajectory(traj, rate_limit=man.rate_limit)
    fig.savefig("x_axis_null.png", dpi=100)

Units: time s, gimbal rates rad/s, momentum N m s, torque N m. The singularity measure
:math:`m = \sqrt{\det(J J^T)}` and its gradient are in the library's units (``J`` in N m s/rad, so m
is dimensionless for unit rotor momentum ``h0 = 1 N m s``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from qpsteer._validate import FloatArray
from qpsteer.errors import ParameterError
from qpsteer.model.array import cmg_numbers, locked_note
from qpsteer.plots._layout import (
    Margins,
    fixed_grid,
    foot_at_bottom,
    grid_kw,
    lift_titles_over_offsets,
    panel_title,
    thin_log_ticks,
    title_at_top,
)
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT
from qpsteer.sim.simulator import Trajectory

__all__ = [
    "plot_attitude",
    "plot_comparison",
    "plot_offline_comparison",
    "plot_trajectory",
    "trajectory_title",
    "write_figure",
]

_COMPONENT_COLORS = ("tab:blue", "tab:orange", "tab:green")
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


#: The panels' margins, inches (:mod:`qpsteer.plots._layout`): a run's figure (its footnote below)
#: and a comparison's, before its legend's rows.
_RUN_MARGINS, _COMPARISON_MARGINS = Margins(bottom=0.75), Margins()
#: Columns of :func:`plot_comparison`'s legend (more laws take more rows), and a row's height, inches.
_LEGEND_COLUMNS, _LEGEND_ROW = 4, 0.22

#: Line dashes of consecutive laws in an overlay (solid, dashed, dotted, dash-dot).
_DASHES: tuple[Any, ...] = ("-", (0, (6, 2)), (0, (1.5, 1.5)), (0, (8, 2, 2, 2)))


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
        fig: Draw into this Figure (it is cleared); default a new 11 x 11.5 in Figure.

    Returns:
        The Figure (save it with ``fig.savefig(path, dpi=100)``).

    Raises:
        ParameterError: ``traj`` is not a Trajectory, or ``rate_limit`` is not a positive number.
    """
    _check(traj, rate_limit)
    if fig is None:
        fig = Figure(figsize=(11.0, 11.5))
    else:
        fig.clear()
    grid = fixed_grid(fig, 4, 2, _RUN_MARGINS, height_ratios=[1.0, 1.0, 1.0, 0.55])
    ax_m = fig.add_subplot(grid[0, 0])
    ax_rate = fig.add_subplot(grid[0, 1], sharex=ax_m)
    ax_h = fig.add_subplot(grid[1, 0], sharex=ax_m)
    ax_err = fig.add_subplot(grid[1, 1], sharex=ax_m)
    ax_nmag = fig.add_subplot(grid[2, 0], sharex=ax_m)
    ax_tmag = fig.add_subplot(grid[2, 1], sharex=ax_m)
    ax_ndir = fig.add_subplot(grid[3, 0], sharex=ax_m)
    ax_tdir = fig.add_subplot(grid[3, 1], sharex=ax_m)
    axes = [ax_m, ax_rate, ax_h, ax_err, ax_nmag, ax_tmag, ax_ndir, ax_tdir]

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
    for j, axis in enumerate("xyz"):
        ax_h.plot(t, traj.h[:, j], color=_COMPONENT_COLORS[j], lw=1.5, label=f"h_{axis}", **style)
    ax_h.set_ylabel("momentum h (N m s)")
    panel_title(ax_h, "Array momentum components", fontsize=10)
    ax_h.legend(loc="best", fontsize=8)

    # 4. Torque error.
    for j, axis in enumerate("xyz"):
        ax_err.plot(
            t, traj.torque_error[:, j], color=_COMPONENT_COLORS[j], lw=1.5, label=f"ΔT_{axis}", **style
        )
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
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        ax.yaxis.label.set_fontsize(9)
        thin_log_ticks(ax)
    for ax in (ax_ndir, ax_tdir):
        ax.set_xlabel("time t (s)")
    for ax in axes[:6]:
        ax.tick_params(labelbottom=False)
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
    return fig


def plot_comparison(
    trajs: Sequence[Trajectory],
    rate_limit: float = DEFAULT_RATE_LIMIT,
    title: str | None = None,
) -> Figure:
    r"""Several laws on one maneuver, overlaid: a per-maneuver overview.

    Runs are drawn in order, each a little thinner than the one before and with the next of four
    dashes (solid, dashed, dotted, dash-dot), so a law that retraces another (``qp-sr`` and ``sr``
    far from the rate limit) shows as a thin broken line over a wide one.

    Panels: singularity measure m vs t; largest absolute gimbal rate vs t with the rate limit
    (dashed); torque-error norm :math:`\|\Delta T\|`, N m; momentum components, N m s (one colour
    per law, :math:`h_x` solid, :math:`h_y` dashed, :math:`h_z` dotted). A run that ended early ends
    with a cross marker. The legend gives each law's status.

    Args:
        trajs: The runs (normally one maneuver under several laws).
        rate_limit: Hardware gimbal rate limit, rad/s (the maneuver's ``rate_limit``; default 2 rad/s).
        title: Figure title; default ``"<maneuver> — law comparison"``.

    Returns:
        The Figure.

    Raises:
        ParameterError: ``trajs`` is empty or holds something other than Trajectories.
    """
    runs = list(trajs)
    if not runs:
        raise ParameterError("plot_comparison() needs at least one Trajectory")
    for tr in runs:
        _check(tr, rate_limit)
    fig = Figure(figsize=(12.0, 8.5))
    ncol = min(len(runs), _LEGEND_COLUMNS)
    legend_rows = -(-len(runs) // ncol)
    bottom = _COMPARISON_MARGINS.bottom + _LEGEND_ROW * (legend_rows + 1)  # + 1: the legend's title
    margins = dataclasses.replace(_COMPARISON_MARGINS, bottom=bottom)
    axs = fig.subplots(2, 2, sharex=True, gridspec_kw=grid_kw(fig, 2, 2, margins))
    ax_m, ax_rate, ax_err, ax_h = axs[0, 0], axs[0, 1], axs[1, 0], axs[1, 1]
    colors = [f"C{i % 10}" for i in range(len(runs))]
    peak = 0.0
    n_runs = len(runs)
    for i, (tr, color) in enumerate(zip(runs, colors, strict=True)):
        t = np.asarray(tr.t, dtype=float)
        # Earlier runs drawn wider, so a law that retraces another (qp-sr and sr) stays visible.
        lw = 1.2 + 1.8 * (n_runs - 1 - i) / max(n_runs - 1, 1)
        style = {"lw": lw, **_style_line(t.size)}
        # and each of four consecutive laws has its own dash: a thin dashed line over a wide solid one
        dashed = {**style, "ls": _DASHES[i % len(_DASHES)]}
        ended = tr.status != "success"
        label = f"{_law_label(tr)} ({tr.status}" + (f" at {t[-1]:.3g} s)" if ended else ")")
        ax_m.plot(t, tr.m, color=color, label=label, **dashed)
        ax_rate.plot(t, tr.max_rate, color=color, **dashed)
        err = np.linalg.norm(tr.torque_error, axis=1)
        ax_err.plot(t, err, color=color, **dashed)
        for j, ls in enumerate(("-", "--", ":")):
            ax_h.plot(t, tr.h[:, j], color=color, ls=ls, **style)
        if ended:
            for ax, y in ((ax_m, tr.m[-1]), (ax_rate, tr.max_rate[-1]), (ax_err, err[-1])):
                ax.plot(t[-1], y, "x", color=color, ms=9, mew=2)
        peak = max(peak, float(np.max(tr.max_rate)))
    _limit_line(ax_rate, rate_limit)
    _rate_scale(ax_rate, peak, rate_limit)
    ax_rate.legend(loc="upper left", fontsize=8)
    ax_m.set_ylim(bottom=0.0)
    ax_m.set_ylabel("singularity measure m (-)")
    panel_title(ax_m, "Singularity measure m = √det(J Jᵀ)", fontsize=10)
    ax_rate.set_ylabel("max |θ̇| (rad/s)")
    panel_title(ax_rate, "Maximum absolute gimbal rate ‖θ̇‖∞", fontsize=10)
    ax_err.set_ylabel("torque error ‖ΔT‖ (N m)")
    panel_title(ax_err, f"Torque error norm ‖ḣ_des {_MINUS} J θ̇‖", fontsize=10)
    ax_h.set_ylabel("momentum h (N m s)")
    panel_title(ax_h, "Momentum: h_x solid, h_y dashed, h_z dotted", fontsize=10)
    t_stop = max(max(float(tr.t_end), float(tr.t[-1])) for tr in runs)
    ax_m.set_xlim(0.0, t_stop if t_stop > 0 else 1.0)
    for ax in axs.flat:
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        thin_log_ticks(ax)
    for ax in (ax_err, ax_h):
        ax.set_xlabel("time t (s)")
    fig.legend(
        *ax_m.get_legend_handles_labels(),
        loc="lower center",
        bbox_to_anchor=(0.5, 0.05 / fig.get_size_inches()[1]),
        ncol=ncol,
        fontsize=9,
        title="law (status)",
    )
    maneuvers = sorted({tr.maneuver for tr in runs if tr.maneuver})
    default = f"{', '.join(maneuvers) or 'custom request'} — law comparison"
    title_at_top(fig, title if title is not None else default)
    lift_titles_over_offsets(fig)
    return fig


#: Rates above this multiple of the limit are clipped in :func:`plot_offline_comparison`.
_OFFLINE_RATE_CLIP = 5.0


def plot_offline_comparison(
    trajs: Sequence[Trajectory],
    title: str,
    rate_limit: float = DEFAULT_RATE_LIMIT,
) -> Figure:
    r"""The offline IKP against the local laws on one maneuver (``optimize_<name>.png``).

    Panels: singularity measure m vs t; largest absolute gimbal rate vs t, rad/s, clipped at five
    times the limit (the pointwise IKP's branch jumps reach hundreds of rad/s), with the rate limit
    dashed; one panel per gimbal angle, rad, every gimbal the laws steer, titled by its physical CMG
    number (a failed CMG's gimbals are not steered: CMGs 1-5 of 6 with CMG 6 failed). The global
    IKP (law ``"ikp"``) is drawn thick and black, every other run thin in its own colour; the
    legend gives each run's status.

    Args:
        trajs: The runs, IKP first (an empty sequence gives empty panels).
        title: The maneuver name, for the title ``"Maneuver <title>: global IKP (black) vs local laws"``.
        rate_limit: Gimbal rate limit, rad/s.

    Returns:
        The Figure.

    Raises:
        ParameterError: An element of ``trajs`` is not a Trajectory, or ``rate_limit`` is not a
            positive number.
    """
    runs = list(trajs)
    for tr in runs:
        _check(tr, rate_limit)
    n = runs[0].theta.shape[1] if runs else 0
    rows = max(2, -(-(2 + n) // 3))
    fig = Figure(figsize=(13, 4 * rows), layout="constrained")
    axes = fig.subplots(rows, 3, squeeze=False)
    ax_m, ax_r = axes[0, 0], axes[0, 1]
    ang_axes = list(axes.flat)[2:]
    numbers = cmg_numbers(runs[0].meta, n) if runs else []
    clip = _OFFLINE_RATE_CLIP * rate_limit
    for tr in runs:
        style = {"lw": 2.2, "color": "k"} if tr.law == "ikp" else {"lw": 1.1}
        (line,) = ax_m.plot(tr.t, tr.m, label=f"{_law_label(tr)} ({tr.status})", **style)
        ax_r.plot(tr.t, np.clip(tr.max_rate, 0, clip), color=line.get_color(), lw=style["lw"])
        for j in range(min(n, len(ang_axes))):
            ang_axes[j].plot(tr.t, tr.theta[:, j], color=line.get_color(), lw=style["lw"])
    _limit_line(ax_r, rate_limit)
    ax_m.set(xlabel="time t (s)", ylabel="singularity measure m (-)", title="Singularity measure m")
    ax_r.set(
        xlabel="time t (s)",
        ylabel="max |θ̇| (rad/s)",
        title=f"Largest gimbal rate (clipped at {clip:g} rad/s)",
    )
    for j, ax in enumerate(ang_axes[:n]):
        k = numbers[j]
        ax.set(xlabel="time t (s)", ylabel=f"θ_{k} (rad)", title=f"CMG {k} gimbal angle")
    for ax in ang_axes[n:]:
        ax.set_visible(False)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    ax_m.legend(fontsize=7)
    ax_r.legend(fontsize=7)
    failure = locked_note(runs[0].meta) if runs else ""
    fig.suptitle(
        f"Maneuver {title}: global IKP (black) vs local laws" + (f"\n{failure}" if failure else ""),
        fontsize=13,
        fontweight="bold",
    )
    return fig


def write_figure(
    trajs: Sequence[Trajectory],
    path: str | Path,
    title: str,
    rate_limit: float = DEFAULT_RATE_LIMIT,
    dpi: int = 110,
) -> Path:
    """Save :func:`plot_offline_comparison` of ``trajs`` to ``path`` (format from its suffix).

    Args:
        trajs: The runs, IKP first.
        path: The image file.
        title: The maneuver name.
        rate_limit: Gimbal rate limit, rad/s.
        dpi: Resolution of raster formats.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    p = Path(path)
    plot_offline_comparison(trajs, title, rate_limit).savefig(p, dpi=dpi)
    return p


def plot_attitude(traj: Any, rate_limit: float = DEFAULT_RATE_LIMIT, **kwargs: Any) -> Figure:
    """The closed-loop attitude figure, :func:`qpsteer.attitude.plots.plot_attitude` (imported on use)."""
    from qpsteer.attitude.plots import plot_attitude as draw

    return draw(traj, rate_limit, **kwargs)
