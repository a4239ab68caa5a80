"""A figure's text is legible: inside the figure, clear of other text and of other panels.

:func:`overlaps` draws a Figure and lists what a reader would see as a defect: a text (title, axis
label, tick label, legend, annotation) cut by the figure's edge, two texts on top of each other
(two tick labels, a tick label under a legend or a title, ...; only the lines of one legend, one
title or one label may touch), a text under a legend's frame, or a text over another panel's
plotting area. The tick labels of
3D panels are not checked (matplotlib places them as it projects the axes). The figures' tests
call it on runs of every kind (exact, failed early, rates on a log axis), so a layout that fits
one run and not another fails here rather than in a review.
"""

from __future__ import annotations

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.text import Text
from matplotlib.transforms import Bbox

from qpsteer.plots._layout import PNG_TEXT_HINTING

#: Pixels two boxes may share before they count as overlapping (anti-aliasing, rounding).
SLACK = 1.0


def texts(fig: Figure) -> list[tuple[str, tuple[object, str], Bbox]]:
    """Every visible, non-empty text of ``fig`` after a draw: (text, (owner, role), extent in pixels).

    The owner is the panel (Axes), legend or figure; the role what the text is there (``"x ticks"``,
    ``"title"``, ...). Drawn and measured with the text hinting of the PNG files qpsteer writes.
    """
    with matplotlib.rc_context({"text.hinting": PNG_TEXT_HINTING}):
        return _texts(fig)


def _texts(fig: Figure) -> list[tuple[str, tuple[object, str], Bbox]]:
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    found: list[tuple[str, tuple[object, str], Bbox]] = []
    seen: set[int] = set()

    def add(text: Text, owner: object, role: str) -> None:
        if id(text) in seen:  # the figure's title is also one of its texts
            return
        seen.add(id(text))
        if text.get_visible() and text.get_text().strip() and text.get_alpha() != 0:
            found.append((text.get_text(), (owner, role), text.get_window_extent(renderer)))

    for ax in fig.axes:
        if not ax.get_visible():
            continue
        for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
            if ax.name == "3d":  # a 3D panel places its tick labels as it projects them: not checked
                add(axis.label, ax, f"{name} label")
                continue
            for tick in axis._update_ticks():  # the ticks drawn: those in the view
                for label in (tick.label1, tick.label2):
                    if tick.get_visible():
                        add(label, ax, f"{name} ticks")
            add(axis.label, ax, f"{name} label")
            add(axis.get_offset_text(), ax, f"{name} offset")
        for title in (ax.title, ax._left_title, ax._right_title):
            add(title, ax, "title")
        for i, text in enumerate(ax.texts):
            add(text, ax, f"text {i}")
        legend = ax.get_legend()
        if legend is not None:
            for text in [*legend.get_texts(), legend.get_title()]:
                add(text, legend, "legend")
    for legend in fig.legends:
        for text in [*legend.get_texts(), legend.get_title()]:
            add(text, legend, "legend")
    for name in ("_suptitle", "_supxlabel", "_supylabel"):
        text = getattr(fig, name, None)
        if text is not None:
            add(text, fig, name)
    for i, text in enumerate(fig.texts):
        add(text, fig, f"text {i}")
    return found


def _shared(a: Bbox, b: Bbox) -> bool:
    return min(a.x1, b.x1) - max(a.x0, b.x0) > SLACK and min(a.y1, b.y1) - max(a.y0, b.y0) > SLACK


def overlaps(fig: Figure) -> list[str]:
    """What is not legible in ``fig`` (empty: every text fits); see the module docstring."""
    found = texts(fig)
    width, height = fig.bbox.width, fig.bbox.height
    problems = []
    for text, _, box in found:
        if box.x0 < -SLACK or box.y0 < -SLACK or box.x1 > width + SLACK or box.y1 > height + SLACK:
            problems.append(f"{text!r} is cut by the figure's edge ({box.bounds} in {width} x {height} px)")
    for i, (text_a, (owner_a, role_a), box_a) in enumerate(found):
        for text_b, (owner_b, role_b), box_b in found[i + 1 :]:
            apart = owner_a is not owner_b or role_a != role_b or role_a.endswith("ticks")
            if apart and _shared(box_a, box_b):
                problems.append(f"{text_a!r} overlaps {text_b!r}")
    frames = [lg for lg in [*(ax.get_legend() for ax in fig.axes if ax.get_visible()), *fig.legends] if lg]
    for text, (owner, _), box in found:
        for legend in frames:
            if owner is not legend and _shared(box, legend.get_window_extent()):
                problems.append(f"{text!r} is under a legend")
    panels = [ax for ax in fig.axes if ax.get_visible()]
    for text, (owner, _), box in found:
        for ax in panels:
            if ax is not owner and not (isinstance(owner, Legend) and owner.axes is ax):
                if _shared(box, ax.get_window_extent()):
                    problems.append(f"{text!r} lies over the panel {ax.get_title() or ax.get_ylabel()!r}")
    return problems
