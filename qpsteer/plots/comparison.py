r"""Several runs in one figure: several laws on one maneuver, or the offline IKP beside them.

:func:`plot_comparison` and :func:`plot_offline_comparison`, re-exported by :mod:`qpsteer.plots`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from qpsteer.errors import ParameterError
from qpsteer.model.array import cmg_numbers, locked_note
from qpsteer.plots._layout import (
    Margins,
    grid_kw,
    lift_titles_over_offsets,
    no_label_search,
    overlay_style,
    panel_title,
    room_for_title,
    thin_log_ticks,
    title_at_top,
)
from qpsteer.plots.runs import (
    _MINUS,
    _check,
    _law_label,
    _limit_line,
    _rate_scale,
    _style_line,
)
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT
from qpsteer.sim.simulator import Trajectory

__all__ = ["plot_comparison", "plot_offline_comparison"]

#: The panels' margins of a comparison, inches (:mod:`qpsteer.plots._layout`), before its legend's rows.
_COMPARISON_MARGINS = Margins()
#: Columns of :func:`plot_comparison`'s legend (more laws take more rows), and a row's height, inches.
_LEGEND_COLUMNS, _LEGEND_ROW = 4, 0.22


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
        # earlier runs wider, each of four consecutive laws its own dash: a law that retraces
        # another (qp-sr and sr) shows as a thin broken line over a wide one
        overlay = overlay_style(i, n_runs)
        style = {"lw": overlay["lw"], **_style_line(t.size)}
        dashed = {**style, "ls": overlay["ls"]}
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
    for ax in (ax_m, ax_rate):  # the time axis is labelled on the bottom row only
        no_label_search(ax.xaxis)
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
#: Its panels' margins, inches: every panel has its own time axis label and title.
_OFFLINE_MARGINS = Margins(left=0.8, right=0.25, top=0.8, bottom=0.6, wgap=0.95, hgap=0.95)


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
    IKP (law ``"ikp"``) is drawn thick and black over the others; every other run in its own colour,
    each narrower than the one before and with the next of four dashes, so a law that retraces
    another (``qp-sr`` and ``sr``, or the extended Jacobian and ``mp``) stays visible. The legend
    gives each run's status.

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
    failure = locked_note(runs[0].meta) if runs else ""
    heading = f"Maneuver {title}: global IKP (black) vs local laws" + (f"\n{failure}" if failure else "")
    fig = Figure(figsize=(13, 4 * rows))
    margins = room_for_title(_OFFLINE_MARGINS, heading)
    axes = fig.subplots(rows, 3, squeeze=False, gridspec_kw=grid_kw(fig, rows, 3, margins))
    ax_m, ax_r = axes[0, 0], axes[0, 1]
    ang_axes = list(axes.flat)[2:]
    numbers = cmg_numbers(runs[0].meta, n) if runs else []
    clip = _OFFLINE_RATE_CLIP * rate_limit
    n_local = sum(tr.law != "ikp" for tr in runs)
    local = 0
    for tr in runs:
        if tr.law == "ikp":  # the optimum: thick, black, over the laws
            style: dict[str, Any] = {"lw": 2.2, "color": "k", "zorder": 3}
        else:  # narrower and the next dash each, so a law that retraces another stays visible
            style = {**overlay_style(local, n_local, widest=2.4, narrowest=0.9), "color": f"C{local % 10}"}
            local += 1
        ax_m.plot(tr.t, tr.m, label=f"{_law_label(tr)} ({tr.status})", **style)
        ax_r.plot(tr.t, np.clip(tr.max_rate, 0, clip), **style)
        for j in range(min(n, len(ang_axes))):
            ang_axes[j].plot(tr.t, tr.theta[:, j], **style)
    _limit_line(ax_r, rate_limit)
    ax_m.set(xlabel="time t (s)", ylabel="singularity measure m (-)")
    panel_title(ax_m, "Singularity measure m")
    ax_r.set(xlabel="time t (s)", ylabel="max |θ̇| (rad/s)")
    panel_title(ax_r, f"Largest gimbal rate (clipped at {clip:g} rad/s)")
    for j, ax in enumerate(ang_axes[:n]):
        k = numbers[j]
        ax.set(xlabel="time t (s)", ylabel=f"θ_{k} (rad)")
        panel_title(ax, f"CMG {k} gimbal angle")
    for ax in ang_axes[n:]:
        ax.set_visible(False)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    ax_m.legend(fontsize=7)
    ax_r.legend(fontsize=7)
    title_at_top(fig, heading)
    lift_titles_over_offsets(fig)
    return fig
