"""The figures of a sweep: per law group a map over the torque directions, and a comparison of laws.

:func:`plot_reach_map` draws, on Mollweide (equal-area) maps of the sphere of torque directions,
the momentum a law group carried the array along the request before its first singular state and
before its first rate-limit violation, as fractions of the envelope in that direction; each map
cell shows its nearest swept direction (the median over the initial states), and the paper's X and
XY directions are marked. With a hemisphere of directions each run is drawn at both directions
the array's symmetry maps onto each other. :func:`plot_law_comparison` shows the distribution of
each metric per group. Both build :class:`matplotlib.figure.Figure` objects directly (no
``pyplot`` state).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from matplotlib.figure import Figure

from qpsteer._names import safe_name
from qpsteer._validate import FloatArray
from qpsteer.errors import UnknownNameError, did_you_mean
from qpsteer.model.array import describe_array, failure_note
from qpsteer.plots._layout import (
    Margins,
    fixed_grid,
    lift_titles_over_offsets,
    no_label_search,
    panel_title,
    save_figure,
    thin_log_ticks,
    title_at_top,
)
from qpsteer.report import format_number
from qpsteer.sweep.cases import PAPER_DIRECTIONS
from qpsteer.sweep.mapcells import map_image, median_per_direction, nearest_cells, pixel_cells
from qpsteer.sweep.mollweide import X_MAX, Y_MAX, mollweide, mollweide_lonlat
from qpsteer.sweep.spec import SweepSpec
from qpsteer.sweep.table import SATURATION

__all__ = ["MAP_METRICS", "plot_law_comparison", "plot_reach_map", "write_figures"]

#: The mapped metrics: column and panel title.
MAP_METRICS = (
    ("reach_singular", "reach before the first singular state"),
    ("reach_rate", "reach before the first rate-limit violation"),
)

#: The compared metrics: column, axis label.
_COMPARED = (
    ("reach_singular", "reach before singular (fraction of envelope)"),
    ("reach_rate", "reach before rate limit (fraction of envelope)"),
    ("min_m", "min m"),
    ("max_rate", "max |gimbal rate|, rad/s"),
    ("time_over_limit", "time over the rate limit, s"),
    ("torque_error_integral", "integrated torque error, N m s"),
)

#: The margins of a map figure, inches: two lines of title above, the legend of internal stops below.
_MAP_MARGINS = Margins(left=0.75, right=0.85, top=1.45, bottom=0.95, wgap=0.75, hgap=0.0)


def _per_direction(spec: SweepSpec, rows: pa.Table, column: str) -> FloatArray:
    """The median of ``column`` over the initial states, per direction (NaN if none), shape (K,)."""
    d_idx = rows.column("direction_index").to_numpy()
    values = rows.column(column).to_numpy()
    return median_per_direction(d_idx, values, len(spec.directions))


def _mapped(spec: SweepSpec, values: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The swept directions with their values, and their mirror images under the spec's symmetry."""
    ok = np.isfinite(values)
    dirs, vals = spec.directions[ok], values[ok]
    if spec.symmetry is not None:
        dirs = np.concatenate([dirs, dirs @ spec.symmetry.rotation.T])
        vals = np.concatenate([vals, vals])
    return dirs, vals


#: The graticule: meridians (every 60 deg, to 75 deg of latitude) and parallels (every 15 deg).
_MERIDIANS = np.radians(np.arange(-120, 121, 60))
_PARALLELS = np.radians(np.arange(-75, 76, 15))
_MERIDIAN_END = np.radians(75.0)


def _degrees(angle: float) -> str:
    return f"{np.degrees(angle):.0f}\N{DEGREE SIGN}".replace("-", "\N{MINUS SIGN}")


def _map_panel(ax: Any) -> None:
    """An empty map: the ellipse, the graticule and its labels, and the axis titles (no axis machinery).

    The panel is a plain Axes in map coordinates (:mod:`qpsteer.sweep.mollweide`) with its aspect
    fixed: matplotlib's Mollweide projection transforms every grid line and tick label at every
    drawing (half a map figure's time); here the lines are one collection computed once.
    """
    from matplotlib import patheffects
    from matplotlib.collections import LineCollection

    ax.set_xlim(-X_MAX, X_MAX)
    ax.set_ylim(-Y_MAX, Y_MAX)
    ax.set_aspect("equal", adjustable="box", anchor="C")
    ax.set_autoscale_on(False)
    ax.set_xticks([])
    ax.set_yticks([])
    no_label_search(ax.yaxis)  # the elevation label is an annotation beside the ellipse
    for spine in ax.spines.values():
        spine.set_visible(False)
    ax.patch.set_visible(False)
    lat = np.linspace(-_MERIDIAN_END, _MERIDIAN_END, 61)
    lon = np.linspace(-np.pi, np.pi, 121)
    lines = [np.column_stack(mollweide_lonlat(np.full_like(lat, m), lat)) for m in _MERIDIANS]
    lines += [np.column_stack(mollweide_lonlat(lon, np.full_like(lon, p))) for p in _PARALLELS]
    ax.add_collection(LineCollection(lines, colors="#b0b0b0", linewidths=0.8, alpha=0.4, zorder=2.5))
    t = np.linspace(0.0, 2 * np.pi, 361)
    ax.plot(X_MAX * np.cos(t), Y_MAX * np.sin(t), color="black", lw=0.8, zorder=2.6)
    stroke = [patheffects.withStroke(linewidth=2.5, foreground="black")]
    for m in _MERIDIANS:  # on the colour field: white with a black outline reads on any colour
        x, _ = mollweide_lonlat(np.asarray(m), np.asarray(0.0))
        ax.annotate(
            _degrees(m), (float(x), 0.0), xytext=(0, 3), textcoords="offset points", ha="center",
            va="bottom", fontsize=9, color="white", path_effects=stroke, zorder=3,
        )  # fmt: skip
    for p in _PARALLELS:  # left of the ellipse
        x, y = mollweide_lonlat(np.asarray(-np.pi), np.asarray(p))
        ax.annotate(
            _degrees(p), (float(x), float(y)), xytext=(-6, 0), textcoords="offset points", ha="right",
            va="center", fontsize=9, annotation_clip=False,
        )  # fmt: skip
    ax.set_xlabel("azimuth of the torque direction (deg)", labelpad=4)
    ax.annotate(
        "elevation (deg)", (0.0, 0.5), xycoords="axes fraction", xytext=(-36, 0),
        textcoords="offset points", rotation=90, ha="right", va="center", fontsize=10,
    )  # fmt: skip


def _mark_failed_axes(ax: Any, spec: SweepSpec) -> None:
    """Each failed CMG's gimbal axis (both ends) as a labelled star (the CMG's torque is normal to it)."""
    array = spec.array
    if not array.locked or array.parent is None:
        return
    for i in array.locked:
        g = np.asarray(array.parent.gimbal_axes[i], dtype=float)
        x, y = mollweide(np.stack([g, -g]))
        ax.plot(x, y, marker="*", ms=14, mfc="white", mec="black", mew=1.2, ls="none", zorder=4)
        ax.annotate(
            f"CMG {i + 1} axis (failed)", (x[0], y[0]), xytext=(6, 6), textcoords="offset points",
            color="black", fontsize=8, fontweight="bold", zorder=4,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
        )  # fmt: skip


def _mark_internal_stops(ax: Any, spec: SweepSpec, rows: pa.Table) -> None:
    """The directions whose first singular state was internal (below :data:`SATURATION` of the envelope)."""
    from qpsteer.sim.batch_metrics import DEFAULT_M_THRESHOLD

    threshold = spec.m_threshold if spec.m_threshold is not None else DEFAULT_M_THRESHOLD
    min_m = rows.column("min_m").to_numpy().astype(float)
    reach = rows.column("reach_singular").to_numpy().astype(float)
    internal = (min_m < threshold * spec.array.h_ref**3) & (reach < SATURATION)
    if not np.any(internal):
        return
    d_idx = np.unique(rows.column("direction_index").to_numpy()[internal])
    x, y = mollweide(spec.directions[d_idx])
    # white crosses outlined in black (a black cross under each): read on any colour
    under = ax.plot(x, y, marker="x", ms=6, color="black", mew=3.0, ls="none", zorder=3.5)
    over = ax.plot(x, y, marker="x", ms=6, color="white", mew=1.4, ls="none", zorder=3.6)
    # below the map: its corners hold the elevation labels
    ax.legend(
        [(under[0], over[0])], [f"internal singular stop (below {100 * SATURATION:.0f} % of the envelope)"],
        loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=8, framealpha=0.9,
    )  # fmt: skip


def plot_reach_map(spec: SweepSpec, table: pa.Table, group: str) -> Figure:
    """Mollweide maps of ``group``'s reach metrics over the torque directions (see the module).

    Args:
        spec: The sweep.
        table: Its table (:func:`qpsteer.sweep.run`).
        group: A law group label (the ``group`` column).

    Raises:
        UnknownNameError: ``table`` has no rows of ``group`` (the message lists its groups).
    """
    mask = pc.equal(table.column("group"), group)
    rows = table.filter(mask)
    if rows.num_rows == 0:
        known = list(dict.fromkeys(table.column("group").to_pylist()))
        raise UnknownNameError(
            f"the table has no rows of law group {group!r}{did_you_mean(group, known)}; "
            f"its groups: {', '.join(known) or 'none'}"
        )
    fig = Figure(figsize=(13.0, 5.0))
    panels = fixed_grid(fig, 1, 3, _MAP_MARGINS, width_ratios=[1.0, 1.0, 0.035])
    axes = [fig.add_subplot(panels[0, i]) for i in range(2)]
    image = None
    for ax, (column, title) in zip(axes, MAP_METRICS):
        _map_panel(ax)
        dirs, vals = _mapped(spec, _per_direction(spec, rows, column))
        if len(vals):
            image = ax.imshow(
                map_image(dirs, vals), cmap="viridis", vmin=0.0, vmax=1.0, origin="lower",
                extent=(-X_MAX, X_MAX, -Y_MAX, Y_MAX), interpolation="nearest", zorder=1,
            )  # fmt: skip
        else:  # no direction has a value (every case failed before the metric was defined)
            ax.text(0.0, 0.0, "no finite values", ha="center", va="center", color="0.3")
        for name, d in PAPER_DIRECTIONS.items():
            x, y = mollweide(np.asarray([d]))
            ax.plot(x, y, marker="o", ms=7, mfc="none", mec="red", mew=1.8, ls="none", zorder=4)
            ax.annotate(
                name, (x[0], y[0]), xytext=(5, -13), textcoords="offset points", color="red",
                fontweight="bold", zorder=4,
            )  # fmt: skip
        _mark_failed_axes(ax, spec)
        if column == "reach_singular":
            _mark_internal_stops(ax, spec, rows)
        med, worst = (format_number(float(f(vals))) if len(vals) else "-" for f in (np.median, np.min))
        panel_title(ax, f"{title}\nmedian {med}, worst {worst}", pad=14)  # clear of the 75 deg label
    if image is not None:
        fig.colorbar(image, cax=fig.add_subplot(panels[0, 2]), label="momentum along the request / envelope")
    if len(spec.theta0) > 1:
        states = f"median over {len(spec.theta0)} initial states"
    elif not np.any(spec.theta0):
        states = "from zero gimbal angles"
    else:
        states = f"from theta0 = {np.round(spec.theta0[0], 3).tolist()} rad"
    mirrored = " and their mirror images" if spec.symmetry is not None else ""
    failure = failure_note(spec.array)
    title_at_top(
        fig,
        f"{group}: momentum reached along {len(spec.directions)} torque directions{mirrored} ({spec.name}, "
        f"{format_number(spec.torque)} N m for {format_number(spec.t_end)} s, {states})\n"
        f"{describe_array(spec.array)}"
        + (f"; {failure}" if failure else "")
        + f"; rate limit {format_number(spec.rate_limit)} rad/s",
        fontsize=12,
    )
    lift_titles_over_offsets(fig)
    return fig


#: The margins of the comparison, inches; the bottom one and the row gap grow with the group labels.
_COMPARE_MARGINS = Margins(left=0.7, right=0.25, top=0.75, bottom=0.35, wgap=0.75, hgap=0.55)


def _draw_boxes(ax: Any, data: list[FloatArray]) -> None:
    """Box plots of ``data`` at x = 1, 2, ...: matplotlib's statistics, each part one collection.

    The statistics are :func:`matplotlib.cbook.boxplot_stats` (quartiles, whiskers at 1.5 IQR,
    fliers beyond), drawn as :meth:`~matplotlib.axes.Axes.boxplot` draws them by default, but as
    four line collections and one marker line per panel instead of seven lines per box (the
    comparison's boxes were a third of its drawing). NaN values are left out; an empty group has no
    box.
    """
    from matplotlib import cbook
    from matplotlib.collections import LineCollection

    boxes: list[list[tuple[float, float]]] = []
    medians: list[list[tuple[float, float]]] = []
    whiskers: list[list[tuple[float, float]]] = []
    fliers_x: list[FloatArray] = []
    fliers_y: list[FloatArray] = []
    # matplotlib's default widths: the box clip(0.15 (n - 1), 0.15, 0.5), the caps half of it
    half = 0.5 * float(np.clip(0.15 * (len(data) - 1), 0.15, 0.5))
    cap = 0.5 * half
    for x, values in enumerate(data, start=1):
        values = values[np.isfinite(values)]
        if len(values) == 0:
            continue
        s = cbook.boxplot_stats(values)[0]
        q1, q3 = float(s["q1"]), float(s["q3"])
        boxes.append([(x - half, q1), (x + half, q1), (x + half, q3), (x - half, q3), (x - half, q1)])
        medians.append([(x - half, float(s["med"])), (x + half, float(s["med"]))])
        for end, edge in ((float(s["whislo"]), q1), (float(s["whishi"]), q3)):
            whiskers.append([(x, edge), (x, end)])
            whiskers.append([(x - cap, end), (x + cap, end)])
        fliers_y.append(np.asarray(s["fliers"], dtype=float))
        fliers_x.append(np.full(len(fliers_y[-1]), float(x)))
    ax.add_collection(LineCollection(boxes + whiskers, colors="black", linewidths=1.0), autolim=True)
    ax.add_collection(LineCollection(medians, colors="C1", linewidths=1.0), autolim=True)
    if fliers_y:
        ax.plot(
            np.concatenate(fliers_x), np.concatenate(fliers_y), ls="none", marker="o", ms=2,
            mfc="none", mec="black", mew=1.0,
        )  # fmt: skip
    ax.set_xlim(0.5, len(data) + 0.5)
    ax.autoscale_view(scalex=False)


def plot_law_comparison(spec: SweepSpec, table: pa.Table) -> Figure:
    """Box plots of each metric per law group (the distribution over directions and states).

    The layout is fixed (no per-drawing layout search): the space below each row is measured once
    from the group labels, which are rotated when there are more than four.
    """
    labels = list(dict.fromkeys(table.column("group").to_pylist()))
    groups = np.asarray(table.column("group").to_pylist(), dtype=object)
    present = [(c, lab) for c, lab in _COMPARED if c in table.column_names]
    # two columns at a review page's width (12 in at 100 dpi: 1200 px), fonts that read at 100 %
    cols = 2
    rows_n = max(1, -(-len(present) // cols))
    fig = Figure(figsize=(12.0, 3.3 * rows_n + 0.6))
    rotate = len(labels) > 4
    below = _label_depth(fig, labels, rotate)
    margins = replace(
        _COMPARE_MARGINS, bottom=_COMPARE_MARGINS.bottom + below, hgap=_COMPARE_MARGINS.hgap + below
    )
    panels = fixed_grid(fig, rows_n, cols, margins)
    for i, (column, label) in enumerate(present):
        ax = fig.add_subplot(panels[i // cols, i % cols])
        values = table.column(column).to_numpy().astype(float)
        if column == "max_rate":
            ax.set_yscale("log")
        _draw_boxes(ax, [values[groups == g] for g in labels])
        ax.set_xticks(
            range(1, len(labels) + 1),
            labels,
            rotation=30 if rotate else 0,
            ha="right" if rotate else "center",
            rotation_mode="anchor" if rotate else "default",
            fontsize=10,
        )
        ax.tick_params(axis="y", labelsize=9)
        if column == "max_rate":
            thin_log_ticks(ax)
            ax.axhline(
                spec.rate_limit,
                color="tab:red",
                lw=1,
                ls="--",
                label=f"limit {format_number(spec.rate_limit)} rad/s",
            )
            ax.legend(fontsize=9)
        panel_title(ax, label, fontsize=11)
        ax.grid(True, axis="y", alpha=0.3)
    title_at_top(
        fig,
        f"Sweep {spec.name}: {spec.n_cases:,} cases, {len(spec.directions):,} directions x "
        f"{len(spec.theta0)} initial state{'s' if len(spec.theta0) != 1 else ''} per law",
        fontsize=12,
    )
    lift_titles_over_offsets(fig)
    return fig


def _label_depth(fig: Figure, labels: list[str], rotate: bool) -> float:
    """The depth below a panel, inches, of its group labels (10 pt; rotated by 30 deg if ``rotate``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    renderer = FigureCanvasAgg(fig).get_renderer()
    depth = 0.0
    for label in labels:
        text = Text(0, 0, label, fontsize=10, rotation=30 if rotate else 0)
        text.set_figure(fig)
        depth = max(depth, float(text.get_window_extent(renderer).height))
    return depth / fig.dpi


def write_figures(
    root: Path,
    spec: SweepSpec,
    table: pa.Table,
    fmt: str = "png",
    dpi: int = 100,
    meanwhile: Callable[[], object] | None = None,
) -> list[Path]:
    """``map_<group>.<fmt>`` per law group and ``compare.<fmt>`` in ``root``; returns the paths.

    The figures are drawn by several processes when there are enough of them
    (:func:`qpsteer.plots.parallel.map_figures`); ``meanwhile`` is called here as they are drawn
    (the sweep's report, say).
    """
    from qpsteer.plots.parallel import map_figures

    groups = list(dict.fromkeys(table.column("group").to_pylist()))
    # the cell and pixel maps every map shares, found once here: the worker processes inherit them
    nearest_cells(_mapped(spec, np.zeros(len(spec.directions)))[0])
    pixel_cells()
    paths = [root / f"compare.{fmt}"] + [root / f"map_{safe_name(g)}.{fmt}" for g in groups]
    # the comparison, the longest to draw, first: it does not end the run on one worker alone
    jobs = [(g, p, dpi) for g, p in zip([None, *groups], paths, strict=True)]
    # the spec and the table given to the workers once (shared), not pickled into each job
    for error in map_figures(_draw_one, jobs, meanwhile=meanwhile, shared=(spec, table)):
        if error is not None:
            raise error
    return paths[1:] + paths[:1]


def _draw_one(job: tuple[str | None, Path, int]) -> BaseException | None:
    """Draw one figure of :func:`write_figures` (a group's map, or the comparison for None)."""
    from qpsteer.plots.parallel import shared

    group, path, dpi = job
    spec, table = shared()
    try:
        fig = plot_law_comparison(spec, table) if group is None else plot_reach_map(spec, table, group)
        save_figure(fig, path, dpi)
    except Exception as exc:  # raised by the caller, not lost in a worker
        return exc
    return None
