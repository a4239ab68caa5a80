r"""Figures and files of the singular-surface atlas (:mod:`qpsteer.model.atlas`).

:func:`plot_atlas` draws the singular states in 3D from a few viewpoints, coloured by kind;
:func:`plot_atlas_cuts` draws the cuts through the coordinate planes (the states in a thin slab
around each plane: the classic XY-plane picture of elliptic and hyperbolic curves inside the
envelope); :func:`write_atlas` writes both figures, the data (``atlas.npz``) and the interactive
``report.html`` (:mod:`qpsteer.htmlreport`); :func:`run_atlas` computes and
writes the atlas of an array in one call (for ``qpsteer atlas``)::

    import qpsteer
    from qpsteer.model.atlas import singular_surfaces
    from qpsteer.plots.atlas import plot_atlas_cuts

    surfaces = singular_surfaces(qpsteer.pyramid(), n_directions=20_000, label="54.73 deg pyramid")
    plot_atlas_cuts(surfaces).savefig("cuts.png", dpi=100)

Each figure is a :class:`matplotlib.figure.Figure` built directly (no ``pyplot`` state), so it works
headless. Momentum in N m s. By default every singular state is drawn once
(:meth:`~qpsteer.model.atlas.SingularSurfaces.canonical`), and the legend counts those states.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from qpsteer._validate import as_path
from qpsteer.errors import ParameterError
from qpsteer.model.array import CMGArray, describe_array, failure_note
from qpsteer.model.atlas import KINDS, SingularSurfaces, singular_surfaces
from qpsteer.plots._layout import (
    Margins,
    fixed_grid,
    lift_titles_over_offsets,
    panel_title,
    save_figure,
    title_at_top,
)

__all__ = ["DEFAULT_VIEWS", "KIND_COLORS", "plot_atlas", "plot_atlas_cuts", "run_atlas", "write_atlas"]

#: Colour of each kind of singular state.
KIND_COLORS = {"external": "0.6", "elliptic": "tab:red", "hyperbolic": "tab:blue", "degenerate": "black"}
#: The 3D views of :func:`plot_atlas`: (elevation deg, azimuth deg, panel title).
DEFAULT_VIEWS: tuple[tuple[float, float, str], ...] = (
    (25.0, -60.0, "oblique view"),
    (90.0, -90.0, "from +z (XY plane)"),
    (0.0, -90.0, "from -y (XZ plane)"),
    (0.0, 0.0, "from +x (YZ plane)"),
)
_AXES = ("h_x (N m s)", "h_y (N m s)", "h_z (N m s)")
_FORMATS = ("png", "pdf", "svg")


#: How opaque each kind is drawn: light enough that the structure behind shows through.
_ALPHA = {"external": 0.2, "elliptic": 0.35, "hyperbolic": 0.5, "degenerate": 0.9}


#: The margins of the 3-D views and of the cuts, inches (fixed: no layout search at each drawing).
_VIEW_MARGINS = Margins(left=0.25, right=0.35, top=0.75, bottom=0.25, wgap=0.45, hgap=0.55)
_CUT_MARGINS = Margins(left=0.75, right=0.2, top=0.75, bottom=0.6, wgap=0.8, hgap=0.0)


def _legend(counts: dict[str, int], locked: bool) -> list[Any]:
    """Legend entries of :func:`plot_atlas`: the kinds drawn, the start state, the locked rotors."""
    from matplotlib.lines import Line2D

    mark: dict[str, Any] = {"ls": "none", "mec": "black"}
    handles = [
        Line2D([], [], ls="none", marker="o", ms=6, color=KIND_COLORS[k], label=f"{k} ({counts[k]:,})")
        for k in KINDS
        if counts[k]
    ]
    handles.append(Line2D([], [], marker="D", ms=7, mfc="gold", label="start state", **mark))
    if locked:
        handles.append(Line2D([], [], marker="P", ms=8, mfc="magenta", label="locked rotors", **mark))
    return handles


def _view_axis(elev: float, azim: float) -> int | None:
    """The coordinate axis a view looks along (0 x, 1 y, 2 z), or None for an oblique view."""
    if abs(abs(elev) - 90.0) < 1.0:
        return 2
    if abs(elev) < 1.0:
        a = azim % 180.0
        if a < 1.0 or a > 179.0:
            return 0
        if abs(a - 90.0) < 1.0:
            return 1
    return None


def _check(surfaces: Any) -> SingularSurfaces:
    if not isinstance(surfaces, SingularSurfaces):
        raise ParameterError(
            "expected the SingularSurfaces of qpsteer.model.atlas.singular_surfaces, got "
            f"{type(surfaces).__name__}"
        )
    return surfaces


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _drawn(surfaces: SingularSurfaces, canonical: bool) -> SingularSurfaces:
    return surfaces.canonical() if canonical else surfaces


def _sample(idx: np.ndarray, max_points: int) -> np.ndarray:
    """At most ``max_points`` of the indices ``idx``, a fixed pseudo-random choice (reproducible figures)."""
    if idx.size <= max_points:
        return idx
    return np.sort(np.random.default_rng(0).choice(idx, size=max_points, replace=False))


def _title(surfaces: SingularSurfaces, what: str) -> str:
    """``"<what>: <the array in words>"``, with its rotor momentum and any failed CMG."""
    array = surfaces.array
    failure = failure_note(array)
    text = surfaces.label or describe_array(array)
    if failure and failure not in text:
        text += f"; {failure}"
    if "h0 =" not in text:
        text += f", h0 = {float(np.max(array.h0)):g} N m s"
    return f"{what}: {text}"


def plot_atlas(
    surfaces: SingularSurfaces,
    *,
    views: Sequence[tuple[float, float, str]] = DEFAULT_VIEWS,
    max_points: int = 15_000,
    canonical: bool = True,
    title: str | None = None,
    theta0: Any = None,
) -> Figure:
    """The singular states in 3D from a few viewpoints, coloured by kind.

    The start state (the momentum at ``theta0``, default zero angles) is a gold diamond; on an array
    with locked gimbals, their rotors' constant momentum (the offset of every surface) a magenta
    cross. The kinds are drawn light enough that the ones behind show through; in a view along an
    axis that axis's labels are left out (they would print over each other).

    Args:
        surfaces: From :func:`qpsteer.model.atlas.singular_surfaces`.
        views: ``(elevation, azimuth, panel title)`` per panel, degrees (one to six panels).
        max_points: Most states drawn per kind (a fixed random subset beyond it; the legend still
            counts them all).
        theta0: The start state's gimbal angles, rad (default zero).
        canonical: Draw each state once (sign sets with ``eps_1 = +1``); False draws every row.
        title: Figure title (default names the array).

    Returns:
        The Figure (save it with ``fig.savefig(path, dpi=100)``).

    Raises:
        ParameterError: ``surfaces`` is not a SingularSurfaces, ``max_points`` not an integer >= 1,
            or ``views`` empty or longer than six.
    """
    s = _drawn(_check(surfaces), canonical)
    cap = _positive_int(max_points, "max_points")
    views = list(views)
    if not 1 <= len(views) <= 6:
        raise ParameterError(
            f"views must hold one to six (elevation, azimuth, title) tuples, got {len(views)}"
        )
    ncol = 2 if len(views) > 1 else 1
    nrow = (len(views) + ncol - 1) // ncol
    fig = Figure(figsize=(6.0 * ncol, 5.4 * nrow + 0.6))
    panels = fixed_grid(fig, nrow, ncol, _VIEW_MARGINS)
    reach = float(np.max(np.abs(s.points))) if len(s) else 1.0
    counts = s.counts()
    array = s.array
    start = array.momentum(np.zeros(array.n) if theta0 is None else np.asarray(theta0, dtype=float))
    locked = np.asarray(array.locked_momentum, dtype=float) if array.locked else None
    for j, (elev, azim, name) in enumerate(views):
        ax: Any = fig.add_subplot(panels[j // ncol, j % ncol], projection="3d")
        for kind in KINDS:
            if counts[kind] == 0:
                continue
            idx = _sample(np.flatnonzero(s.kind == kind), cap)
            p = s.points[idx]
            ax.scatter(
                p[:, 0],
                p[:, 1],
                p[:, 2],
                s=0.4 if kind == "external" else 0.6,
                c=KIND_COLORS[kind],
                depthshade=False,
                label=f"{kind} ({counts[kind]:,})",
                alpha=_ALPHA.get(kind, 0.6),
            )
        ax.scatter(*start, s=70, marker="D", c="gold", edgecolors="black", label="start state", zorder=5)
        if locked is not None:
            ax.scatter(
                *locked, s=90, marker="P", c="magenta", edgecolors="black", zorder=5,
                label=f"locked rotors' momentum ({failure_note(array).split(';')[0]})",
            )  # fmt: skip
        ax.view_init(elev=elev, azim=azim)
        for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
            setter(-reach, reach)
        along = _view_axis(elev, azim)
        for k, (label, ticks) in enumerate(
            zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), (ax.set_xticks, ax.set_yticks, ax.set_zticks))
        ):
            if k == along:
                label("")
                ticks([])
            else:
                label(_AXES[k])
        ax.set_box_aspect((1.0, 1.0, 1.0))
        panel_title(ax, name, fontsize=10)
        if j == 0:
            ax.legend(
                handles=_legend(counts, locked is not None),
                loc="upper left",
                fontsize=8,
                title="kind (states)",
            )
    title_at_top(fig, title or _title(s, "Singular surfaces"), fontsize=12)
    lift_titles_over_offsets(fig)
    return fig


def plot_atlas_cuts(
    surfaces: SingularSurfaces,
    *,
    tol: float | None = None,
    canonical: bool = True,
    title: str | None = None,
) -> Figure:
    """The cuts through the coordinate planes: the states within ``tol`` of h_z = 0, h_y = 0, h_x = 0.

    Args:
        surfaces: From :func:`qpsteer.model.atlas.singular_surfaces`.
        tol: Half-thickness of each slab, N m s (default 0.5 % of the sum of the rotor momenta).
        canonical: Draw each state once (sign sets with ``eps_1 = +1``).
        title: Figure title (default names the array).

    Returns:
        The Figure: three panels (XY, XZ, YZ), coloured by kind, legends with the counts in each slab.

    Raises:
        ParameterError: ``surfaces`` is not a SingularSurfaces or ``tol`` is not a finite number > 0.
    """
    s = _drawn(_check(surfaces), canonical)
    total = float(np.sum(s.array.h0))
    if tol is None:
        tol = 0.005 * total
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not np.isfinite(tol) or tol <= 0:
        raise ParameterError(f"tol must be a finite number > 0 N m s, got {tol!r}")
    fig = Figure(figsize=(16.0, 5.8))
    panels = fixed_grid(fig, 1, 3, _CUT_MARGINS)
    reach = 1.05 * (float(np.max(np.abs(s.points))) if len(s) else 1.0)
    planes = ((0, 1, 2, "XY plane"), (0, 2, 1, "XZ plane"), (1, 2, 0, "YZ plane"))
    for j, (a, b, c, name) in enumerate(planes):
        ax = fig.add_subplot(panels[0, j])
        slab = np.abs(s.points[:, c]) < tol
        for kind in KINDS:
            sel = slab & (s.kind == kind)
            if not np.any(sel):
                continue
            ax.scatter(
                s.points[sel, a],
                s.points[sel, b],
                s=1.5,
                c=KIND_COLORS[kind],
                linewidths=0,
                label=f"{kind} ({int(np.count_nonzero(sel)):,})",
            )
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        ax.set_xlabel(_AXES[a])
        ax.set_ylabel(_AXES[b])
        panel_title(ax, f"{name}: |{_AXES[c].split(' ')[0]}| < {tol:.3g} N m s", fontsize=10)
        ax.grid(True, lw=0.4, alpha=0.5)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8, markerscale=5, title="kind (states in slab)")
    title_at_top(fig, title or _title(s, "Cuts through the singular surfaces"), fontsize=12)
    lift_titles_over_offsets(fig)
    return fig


def write_atlas(
    surfaces: SingularSurfaces,
    out_dir: str | Path,
    fmt: str = "png",
    dpi: int = 100,
    *,
    report: bool = True,
    theta0: Any = None,
) -> list[Path]:
    """Write ``atlas_3d.<fmt>``, ``atlas_cuts.<fmt>``, ``atlas.npz`` and ``report.html``.

    ``report.html`` (:mod:`qpsteer.htmlreport`, with ``plotly.min.js`` beside it) turns the surfaces
    in 3-D, toggles the kinds, marks the start state (the momentum at ``theta0``, default zero
    angles) and any locked rotors' momentum, and cuts the surfaces by a plane you move.

    ``atlas.npz`` holds every row (:meth:`~qpsteer.model.atlas.SingularSurfaces.as_dict`: points,
    directions, signs, theta, kind, m, q_eigenvalues, the array geometry); load it with
    ``numpy.load(path)`` (no pickle needed).

    Args:
        surfaces: From :func:`qpsteer.model.atlas.singular_surfaces`.
        out_dir: Directory, created if missing.
        fmt: Image format: ``"png"``, ``"pdf"`` or ``"svg"``.
        dpi: Resolution of PNG images, an integer >= 1.
        report: Write ``report.html``.
        theta0: The start state the report marks, rad (default zero angles).

    Returns:
        The paths written.

    Raises:
        ParameterError: ``surfaces`` is not a SingularSurfaces, an unknown ``fmt`` or a bad ``dpi``.
    """
    s = _check(surfaces)
    if fmt not in _FORMATS:
        raise ParameterError(f"fmt must be one of {', '.join(_FORMATS)}, got {fmt!r}")
    res = _positive_int(dpi, "dpi")
    out = as_path(out_dir, "out_dir")
    out.mkdir(parents=True, exist_ok=True)
    from qpsteer.plots.parallel import map_figures

    figures = [out / f"atlas_3d.{fmt}", out / f"atlas_cuts.{fmt}"]
    npz = out / "atlas.npz"
    files: list[Path] = []

    def meanwhile() -> None:  # here, while the figures are drawn
        _save_npz(npz, s.as_dict())
        files.append(npz)
        if report:
            from qpsteer.htmlreport import write_report
            from qpsteer.htmlreport.atlas import atlas_section

            files.append(write_report(out, [atlas_section(s, theta0)]))

    jobs = [(kind, path, res, theta0) for kind, path in zip(("3d", "cuts"), figures, strict=True)]
    # each figure takes much longer to draw than a process to start: one worker per figure; the
    # surfaces given to the workers once (shared), not pickled into each job
    for error in map_figures(_draw_one, jobs, meanwhile=meanwhile, per_worker=1, shared=s):
        if error is not None:
            raise error
    return [*figures, *files]


def _draw_one(job: tuple[str, Path, int, Any]) -> BaseException | None:
    """Draw one figure of :func:`write_atlas` (``"3d"`` or ``"cuts"``) of the shared atlas, or its error."""
    from qpsteer.plots.parallel import shared

    kind, path, dpi, theta0 = job
    s = shared()
    try:
        fig = plot_atlas(s, theta0=theta0) if kind == "3d" else plot_atlas_cuts(s)
        save_figure(fig, path, dpi)
    except Exception as exc:  # raised by the caller, not lost in a worker
        return exc
    return None


def _save_npz(path: str | Path, arrays: dict[str, Any]) -> Path:
    """``arrays`` in ``numpy.savez_compressed``'s format (a zip of ``.npy`` files) at zlib level 1.

    Read with ``numpy.load(path)`` (no pickle needed). numpy compresses at zlib's default level, 6;
    an atlas's arrays are mostly float64 that compress little, and level 1 writes them faster for a
    slightly larger file (``benchmarks/bench_atlas.py`` times ``write_atlas``).
    """
    import zipfile

    p = Path(path)
    with zipfile.ZipFile(p, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1, allowZip64=True) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    return p


def run_atlas(
    array: CMGArray,
    out: str | Path,
    n_directions: int = 20_000,
    fmt: str = "png",
    dpi: int = 100,
    label: str | None = None,
    progress: Any = None,
    report: bool = True,
    theta0: Any = None,
) -> list[Path]:
    """Compute the atlas of ``array`` and write its files: the entry point of ``qpsteer atlas``.

    :func:`~qpsteer.model.atlas.singular_surfaces` with ``n_directions``, ``label`` and
    ``progress`` (called with directions done and in all), then :func:`write_atlas` into ``out``
    with ``fmt`` and ``dpi``. Raises what those two functions raise.
    """
    surfaces = singular_surfaces(array, n_directions, label=label, progress=progress)
    return write_atlas(surfaces, out, fmt=fmt, dpi=dpi, report=report, theta0=theta0)
