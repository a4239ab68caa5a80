"""The report's **Atlas** section: the singular surfaces in 3-D, and plane cuts through them.

The 3-D view (WebGL) draws each kind of singular state (:data:`qpsteer.model.atlas.KINDS`) as its
own trace, so elliptic, hyperbolic and the external surface (the momentum envelope) toggle apart in
the legend; the start state (the momentum at the start angles) and, on an array with failed
gimbals, the locked rotors' constant momentum (the offset of every surface) are marked. Below it a
cut: the states within a slab around a plane normal to X, Y or Z, at an offset the slider sets.

Each kind is decimated to :data:`MAX_POINTS` states (evenly, in the atlas's own order), so the page
stays a few MB for any atlas size; the counts in the legend are the atlas's, not the drawn ones.
"""

from __future__ import annotations

import html
from typing import Any

import numpy as np

from qpsteer.htmlreport.page import Section, rounded, table_html
from qpsteer.model.array import describe_array, failure_note
from qpsteer.model.atlas import KINDS, SingularSurfaces

__all__ = ["KIND_COLORS", "MAX_POINTS", "atlas_section", "atlas_section_from_npz"]

#: States drawn per kind, at most.
MAX_POINTS = 15_000
#: Colour of each kind (the PNG figures' colours).
KIND_COLORS = {"external": "#9e9e9e", "elliptic": "#d62728", "hyperbolic": "#1f77b4", "degenerate": "#000000"}


def _pick(count: int) -> np.ndarray:
    if count <= MAX_POINTS:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, MAX_POINTS).round().astype(int))


def _section(
    points: np.ndarray,
    kind: np.ndarray,
    title: str,
    start: np.ndarray | None,
    locked: np.ndarray | None,
    locked_text: str,
) -> Section:
    traces: list[dict[str, Any]] = []
    counts = []
    for k in KINDS:
        idx = np.flatnonzero(kind == k)
        counts.append([k, f"{idx.size:,}", f"{min(idx.size, MAX_POINTS):,}"])
        if idx.size == 0:
            continue
        p = points[idx[_pick(idx.size)]]
        traces.append({"kind": k, "count": int(idx.size), "color": KIND_COLORS[k], "xyz": rounded(p.T, 4)})
    reach = float(np.max(np.linalg.norm(points, axis=1))) if len(points) else 1.0
    data = {
        "title": title,
        "traces": traces,
        "reach": rounded(reach * 1.05, 4),
        "start": rounded(start, 5) if start is not None else None,
        "locked": rounded(locked, 5) if locked is not None else None,
        "locked_text": locked_text,
    }
    body = (
        f'<p class="array">{html.escape(title)}</p>\n'
        '<p class="hint">Drag to turn, scroll to zoom; click a kind in the legend to hide it. The cut '
        "below shows the states within the slab around the plane you choose.</p>\n"
        + table_html(["kind", "states in the atlas", "drawn"], counts, cls="counts")
        + '\n<div class="plot atlas3d" id="atlas-3d"></div>\n'
        '<div class="controls">cut normal to <select id="cut-axis"><option value="2">Z</option>'
        '<option value="1">Y</option><option value="0">X</option></select> at '
        '<input type="range" id="cut-offset" min="-1" max="1" step="0.01" value="0"> '
        '<output id="cut-offset-value">0</output> N m s, slab half-width '
        '<input type="number" id="cut-width" min="0.005" max="1" step="0.005" value="0.03"> N m s</div>\n'
        '<div class="plot atlascut" id="atlas-cut"></div>'
    )
    return Section("atlas", "Atlas", body, data)


def atlas_section(surfaces: SingularSurfaces, theta0: Any = None) -> Section:
    """The Atlas section of ``surfaces``; the start state is ``theta0`` (default zero angles)."""
    array = surfaces.array
    note = failure_note(array)
    title = surfaces.label or describe_array(array)
    if note and note not in title:
        title += f"; {note}"
    start_theta = np.zeros(array.n) if theta0 is None else np.asarray(theta0, dtype=float)
    locked = np.asarray(array.locked_momentum, dtype=float) if array.locked else None
    locked_text = f"locked rotors' momentum ({note})" if array.locked else ""
    states = surfaces.canonical()
    return _section(states.points, states.kind, title, array.momentum(start_theta), locked, locked_text)


def atlas_section_from_npz(data: Any) -> Section:
    """The Atlas section of an ``atlas.npz`` (``qpsteer atlas``'s data file), as loaded by numpy."""
    points = np.asarray(data["points"], dtype=float)
    kind = np.asarray(data["kind"]).astype(str)
    signs = np.asarray(data["signs"])
    keep = signs[:, 0] > 0 if signs.ndim == 2 and signs.shape[0] == len(points) else slice(None)
    label = str(data["label"]) if "label" in data else ""
    locked = np.asarray(data["locked_momentum"], dtype=float) if "locked_momentum" in data else None
    has_lock = locked is not None and bool(np.any(locked != 0.0))
    return _section(
        points[keep], kind[keep], label or "singular surfaces", None,
        locked if has_lock else None, "locked rotors' momentum" if has_lock else "",
    )  # fmt: skip
