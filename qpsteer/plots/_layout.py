"""Panel grids with margins in inches: the layout of a figure computed once, not per drawing.

matplotlib's constrained layout measures every tick label of every panel twice before it draws
them (it was about a third of the time of a run figure). The figures of :mod:`qpsteer.plots` have a
fixed structure (panels, titles, labels with fixed text; tick labels of at most a few characters),
so their margins are fixed too, in inches so that they hold at any figure size. The figures'
tests draw runs of every kind and check that no text leaves the figure, covers another text or lies
over another panel (``tests/legibility.py``).

Panel titles are placed once too (:func:`panel_title`, :func:`lift_titles_over_offsets`). Log axes
spanning many decades keep their labelled decades, as plain text (:func:`decade_label`), but no
minor ticks (:func:`thin_log_ticks`): dozens of unlabelled marks per panel add nothing a reader
uses and each tick is an object matplotlib lays out and draws. :func:`plot_components` draws a
vector's x, y and z in the colours every figure uses. :func:`save_figure` writes a figure as every
qpsteer command does.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.axes import Axes
from matplotlib.axis import Axis
from matplotlib.figure import Figure
from matplotlib.gridspec import GridSpec
from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator, ScalarFormatter

__all__ = [
    "COMPONENT_COLORS",
    "PNG_COMPRESS_LEVEL",
    "PNG_TEXT_HINTING",
    "TITLE_LINE",
    "OVERLAY_DASHES",
    "Margins",
    "decade_label",
    "fixed_grid",
    "foot_at_bottom",
    "grid_kw",
    "lift_titles_over_offsets",
    "no_label_search",
    "overlay_style",
    "panel_title",
    "plot_components",
    "room_for_title",
    "save_figure",
    "thin_log_ticks",
    "title_at_top",
]


#: The zlib level of the PNG files qpsteer writes: 1, where Pillow's default is 6. PNG is lossless,
#: so the pixels are the same; the files are about 6 % larger, and Pillow encodes a run figure
#: (1100 x 1150 px) in about 30 ms instead of 40 ms, some 5 % of drawing it.
PNG_COMPRESS_LEVEL = 1


#: The FreeType hinting of the text in the PNG files qpsteer writes (matplotlib's ``text.hinting``):
#: none. Hinting snaps each glyph's outline to the pixel grid; matplotlib 3.11 hints every glyph
#: of every text it shapes, which costs about a sixth of drawing a run figure
#: (``benchmarks/bench_reproduce.py --hinting``). Unhinted DejaVu Sans at 100 dpi is as legible
#: (the letters keep their shapes, their stems are not snapped to whole pixels); the figures'
#: legibility checks hold (``tests/legibility.py``).
PNG_TEXT_HINTING = "no_hinting"


def save_figure(fig: Figure, path: str | Path, dpi: float) -> Path:
    """Write ``fig`` to ``path`` (its format from the suffix) at ``dpi``; returns the path.

    A ``.png`` is written at :data:`PNG_COMPRESS_LEVEL` with its text hinted as
    :data:`PNG_TEXT_HINTING` says; other formats as matplotlib writes them.
    """
    p = Path(path)
    if p.suffix.lower() == ".png":
        with matplotlib.rc_context({"text.hinting": PNG_TEXT_HINTING}):
            fig.savefig(p, dpi=dpi, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    else:
        fig.savefig(p, dpi=dpi)
    return p


@dataclass(frozen=True)
class Margins:
    """Space around and between the panels of a grid, inches.

    Attributes:
        left: Left of the first column (its tick labels and y label).
        right: Right of the last column.
        top: Above the first row (the figure's title and the row's panel titles).
        bottom: Below the last row (its tick labels, x label and any footnote or legend).
        wgap: Between columns (the next column's tick labels and y label).
        hgap: Between rows (the next row's panel titles and this row's x tick labels, if shown).
    """

    left: float = 0.85
    right: float = 0.25
    top: float = 0.75
    bottom: float = 0.7
    wgap: float = 0.95
    hgap: float = 0.45


#: Inches a figure title's every line after the first adds above the panels (a failed CMG's note).
TITLE_LINE = 0.25


def room_for_title(margins: Margins, title: str) -> Margins:
    """``margins`` with :data:`TITLE_LINE` more at the top for each line of ``title`` after the first."""
    return dataclasses.replace(margins, top=margins.top + TITLE_LINE * title.count("\n"))


def grid_kw(fig: Figure, nrows: int, ncols: int, margins: Margins) -> dict[str, float]:
    """The GridSpec positions of ``margins`` (inches) on ``fig``; takes ``fig`` off any layout engine.

    For ``fig.subplots(..., gridspec_kw=grid_kw(...))``; :func:`fixed_grid` for ``add_gridspec``.
    """
    fig.set_layout_engine("none")
    width, height = fig.get_size_inches()
    panel_w = (width - margins.left - margins.right - (ncols - 1) * margins.wgap) / ncols
    panel_h = (height - margins.top - margins.bottom - (nrows - 1) * margins.hgap) / nrows
    return {
        "left": margins.left / width,
        "right": 1.0 - margins.right / width,
        "bottom": margins.bottom / height,
        "top": 1.0 - margins.top / height,
        "wspace": margins.wgap / panel_w,
        "hspace": margins.hgap / panel_h,
    }


def fixed_grid(fig: Figure, nrows: int, ncols: int, margins: Margins, **kwargs: object) -> GridSpec:
    """A ``nrows`` x ``ncols`` GridSpec of ``fig`` with ``margins`` (inches) and no layout engine.

    ``kwargs`` go to :meth:`matplotlib.figure.Figure.add_gridspec` (``height_ratios``, ...).
    """
    return fig.add_gridspec(nrows, ncols, **grid_kw(fig, nrows, ncols, margins), **kwargs)  # type: ignore[arg-type]


def panel_title(ax: Axes, text: str, **kwargs: object) -> None:
    """``ax``'s title, just above the panel, where matplotlib would put it, without its search.

    matplotlib places a title automatically unless told where: before every drawing it measures
    the panel's x-axis decorations and y-axis offset text to lift the title clear of any on top,
    which lays out every tick label an extra time (about a tenth of a run figure's time). No
    qpsteer panel has decorations on top, so the title goes at the panel's top (``y=1``), the
    place the search finds; the figures' tests check that no text covers another
    (``tests/legibility.py``). ``kwargs`` go to :meth:`matplotlib.axes.Axes.set_title`.

    A panel whose y axis gets an offset text (a power of ten written over its top left corner)
    needs its title lifted over it: call :func:`lift_titles_over_offsets` once the figure's data
    and limits are in.
    """
    ax.set_title(text, y=1.0, **kwargs)  # type: ignore[arg-type]


def no_label_search(axis: Axis) -> None:
    """Give ``axis``, whose label stays empty, a fixed label place: its drawings skip the search.

    matplotlib places an axis label at every drawing by measuring the axis's tick labels once more
    (locating and formatting its ticks a second time), even when the label is empty. For an axis
    that never shows a label (an upper panel of a column that shares its time axis, a map with no
    y axis) that is wasted: a fixed place (:meth:`~matplotlib.axis.Axis.set_label_coords`) turns
    it off. The pixels are the same (a test compares them).
    """
    axis.set_label_coords(0.5, 0.5)


def lift_titles_over_offsets(fig: Figure) -> None:
    """Lift the title of every panel of ``fig`` whose y axis will show an offset text above it.

    What matplotlib's own placement does at every drawing, done once: the y axis's tick formatter
    is asked for its offset at the final limits, and a panel that has one gets its title raised by
    one and a half lines of that text.
    """
    for ax in fig.axes:
        formatter = ax.yaxis.get_major_formatter()
        if not ax.get_title() or not isinstance(formatter, ScalarFormatter):
            continue
        formatter.set_locs(list(ax.yaxis.get_majorticklocs()))
        if formatter.get_offset():
            height_pt = ax.get_position().height * fig.get_size_inches()[1] * 72.0
            size = float(ax.yaxis.get_offset_text().get_fontsize())
            ax.title.set_y(1.0 + 1.5 * size / height_pt)


def title_at_top(fig: Figure, text: str, *, fontsize: float = 13, pad: float = 0.15) -> None:
    """The figure's bold title, its top ``pad`` inches below the figure's top edge."""
    height = fig.get_size_inches()[1]
    fig.suptitle(text, fontsize=fontsize, fontweight="bold", y=1.0 - pad / height, va="top")


def foot_at_bottom(fig: Figure, text: str, *, fontsize: float = 8, pad: float = 0.08) -> None:
    """A grey footnote centred at the bottom, ``pad`` inches above the figure's bottom edge."""
    height = fig.get_size_inches()[1]
    fig.supxlabel(text, fontsize=fontsize, color="0.3", y=pad / height, va="bottom")


#: Line dashes of consecutive runs overlaid in one panel (solid, dashed, dotted, dash-dot).
OVERLAY_DASHES: tuple[Any, ...] = ("-", (0, (6, 2)), (0, (1.5, 1.5)), (0, (8, 2, 2, 2)))


def overlay_style(i: int, n_runs: int, widest: float = 3.0, narrowest: float = 1.2) -> dict[str, Any]:
    """The line width and dash of run ``i`` of ``n_runs`` drawn over each other in one panel.

    Earlier runs are wider (``widest`` points down to ``narrowest``) and each of four consecutive
    runs has the next of :data:`OVERLAY_DASHES`, so a run that retraces another (``qp-sr`` and
    ``sr`` far from the rate limit) shows as a thin broken line over a wide one instead of hiding it.

    >>> overlay_style(0, 3), overlay_style(2, 3)["lw"]
    ({'lw': 3.0, 'ls': '-'}, 1.2)
    """
    width = narrowest + (widest - narrowest) * (n_runs - 1 - i) / max(n_runs - 1, 1)
    return {"lw": width, "ls": OVERLAY_DASHES[i % len(OVERLAY_DASHES)]}


#: The colours of a vector's x, y and z components, in every figure.
COMPONENT_COLORS = ("tab:blue", "tab:orange", "tab:green")


def plot_components(ax: Axes, t: Any, values: Any, label: str, **style: Any) -> None:
    """The x, y and z columns of ``values`` against ``t`` in :data:`COMPONENT_COLORS`.

    ``label`` is a format with ``{axis}`` (``"h_{axis}"``); ``style`` goes to ``ax.plot``.
    """
    for j, axis in enumerate("xyz"):
        ax.plot(t, values[:, j], color=COMPONENT_COLORS[j], label=label.format(axis=axis), **style)


#: Superscript digits and minus: a decade's label as plain text.
_SUPERSCRIPT = str.maketrans(
    "-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079"
)


def decade_label(value: float, _pos: object = None) -> str:
    r"""A log axis's tick label as plain text: ``10⁻³`` for 1e-3 (``""`` between decades).

    matplotlib's own labels are mathtext (``$\mathdefault{10^{-3}}$``), which it parses with
    pyparsing for each new label: about a fifth of drawing a run figure with two log panels. The
    superscript characters of the figures' font give the same reading, laid out as ordinary text.

    >>> decade_label(1e-3), decade_label(1.0), decade_label(100.0), decade_label(3e-3)
    ('10⁻³', '10⁰', '10²', '')
    """
    if not (value > 0.0 and math.isfinite(value)):
        return ""
    exponent = round(math.log10(value))
    if not math.isclose(value, 10.0**exponent, rel_tol=1e-9):
        return ""
    return "10" + str(exponent).translate(_SUPERSCRIPT)


def thin_log_ticks(ax: Axes) -> None:
    """No minor ticks on ``ax``'s log y axis, at most about ten labelled decades, as plain text."""
    if ax.get_yscale() == "log":
        ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=10))
        ax.yaxis.set_minor_locator(NullLocator())
        ax.yaxis.set_major_formatter(FuncFormatter(decade_label))
