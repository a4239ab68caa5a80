"""A sweep map's cells and pixels: each cell's nearest swept direction, each pixel's cell.

The maps of :mod:`qpsteer.sweep.figures` and the report's maps (:mod:`qpsteer.htmlreport.sweeps`)
show, per cell of a 2-degree longitude-latitude grid, the value of the swept direction nearest to
the cell's centre (the median over the initial states, :func:`median_per_direction`); a map image's
every pixel shows its cell (:func:`map_image`, through the inverse Mollweide projection of
:mod:`qpsteer.sweep.mollweide`). Numpy only: no figure is drawn here. The cell and pixel maps are
found once per process and set of directions (:func:`clear_map_caches` forgets them).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.errors import ShapeError
from qpsteer.sweep.mollweide import X_MAX, Y_MAX, inverse_mollweide

__all__ = [
    "GRID", "IMAGE", "clear_map_caches", "map_image", "median_per_direction", "nearest_cells", "nearest_grid",
    "nearest_on_grid", "pixel_cells",
]  # fmt: skip

GRID = (181, 91)  # longitude x latitude cell edges of a map: 2 deg cells


def median_per_direction(d_idx: np.ndarray, values: np.ndarray, k: int) -> FloatArray:
    """The median of ``values`` per direction index in ``0..k-1`` (NaN where none), shape (k,).

    The same numbers as ``np.median`` of each direction's values, without a loop over directions:
    the values sorted by (direction, value), each median taken from its middle one or two.
    """
    d_idx = np.asarray(d_idx).astype(np.int64)
    values = np.asarray(values).astype(float)
    out = np.full(k, np.nan)
    if len(values) == 0:
        return out
    order = np.lexsort((values, d_idx))
    d_sorted, v_sorted = d_idx[order], values[order]
    keys, starts, counts = np.unique(d_sorted, return_index=True, return_counts=True)
    low = v_sorted[starts + (counts - 1) // 2]
    high = v_sorted[starts + counts // 2]
    out[keys] = 0.5 * (low + high)
    return out


_NEAREST: dict[bytes, np.ndarray] = {}


def clear_map_caches() -> None:
    """Forget the cell and pixel maps this process's maps share.

    :func:`~qpsteer.sweep.figures.write_figures` finds them before its workers start. The next
    sweep's figures find them again, as in a new process: ``benchmarks/bench_sweep.py`` calls this
    before each sweep, so that every sweep it times pays what a ``qpsteer sweep`` pays.
    """
    _NEAREST.clear()
    pixel_cells.cache_clear()


def nearest_cells(dirs: FloatArray) -> np.ndarray:
    """For each map cell, the index of the nearest of ``dirs``: one search per set of directions.

    Every map of a sweep (each law group, each metric) uses the same directions: the cell map is
    computed once and kept (the last few sets). The search is :func:`nearest_on_grid`'s, a band of
    latitudes per row of cells, not a product of every cell with every direction.
    """
    key = np.ascontiguousarray(dirs).tobytes()
    found = _NEAREST.get(key)
    if found is not None:
        return found
    lon_e = np.linspace(-np.pi, np.pi, GRID[0])
    lat_e = np.linspace(-np.pi / 2, np.pi / 2, GRID[1])
    nearest = nearest_on_grid(0.5 * (lon_e[1:] + lon_e[:-1]), 0.5 * (lat_e[1:] + lat_e[:-1]), dirs)
    if len(_NEAREST) >= 4:
        _NEAREST.pop(next(iter(_NEAREST)))
    _NEAREST[key] = nearest
    return nearest


def nearest_on_grid(lon: FloatArray, lat: FloatArray, dirs: FloatArray) -> np.ndarray:
    """Per point of the grid ``lat x lon`` (radians), the index of the nearest unit vector of ``dirs``.

    Shape ``(len(lat), len(lon))``: per point ``p = (cos lat cos lon, cos lat sin lon, sin lat)``,
    ``argmax(dirs @ p)`` (the largest dot product, the lowest index among equal ones). Row by row
    of equal latitude: a direction more than ``w`` away in latitude is more than ``w`` away on the
    sphere, so the row's answers are among the directions of the latitude band ``|lat_d - lat| <= w``
    once every point of the row has one within ``w``; the band starts at about two spacings of
    ``dirs`` and doubles until that holds: for evenly spread directions, a small fraction of the
    products of the dense search.
    """
    lon = np.asarray(lon, dtype=float)
    dirs = np.asarray(dirs, dtype=float)
    k = len(dirs)
    if dirs.ndim != 2 or dirs.shape[1] != 3 or k == 0:
        raise ShapeError(f"dirs must be unit vectors of shape (K, 3) with K >= 1, got shape {dirs.shape}")
    lat_d = np.arcsin(np.clip(dirs[:, 2], -1.0, 1.0))
    cos_lon, sin_lon = np.cos(lon), np.sin(lon)
    start = 2.0 * math.sqrt(4.0 * math.pi / k)  # about two spacings of k even directions
    out = np.empty((len(lat), len(lon)), dtype=np.intp)
    cols = np.arange(len(lon))
    lat = np.asarray(lat, dtype=float)
    for i, (la, c, s) in enumerate(zip(lat.tolist(), np.cos(lat), np.sin(lat), strict=True)):
        row = np.stack([c * cos_lon, c * sin_lon, np.full(len(lon), s)], axis=-1)
        w = start
        while True:
            band = np.flatnonzero(np.abs(lat_d - la) <= w) if w < math.pi else np.arange(k)
            if band.size:
                dots = row @ dirs[band].T
                j = np.argmax(dots, axis=1)
                worst = math.acos(min(max(float(dots[cols, j].min()), -1.0), 1.0))
                if band.size == k or worst + 1e-6 < w:  # nothing outside the band is nearer
                    out[i] = band[j]
                    break
            w *= 2.0
    return out


def nearest_grid(dirs: FloatArray, values: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Cell edges (lon, lat, rad) and each cell's value: that of the nearest direction."""
    lon_e = np.linspace(-np.pi, np.pi, GRID[0])
    lat_e = np.linspace(-np.pi / 2, np.pi / 2, GRID[1])
    return lon_e, lat_e, values[nearest_cells(dirs)]


IMAGE = (720, 360)  # pixels of a map's image, longitude x latitude (the ellipse's 2:1)


@functools.cache
def pixel_cells() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel of a map image: its (latitude, longitude) cell of the grid, and whether it is on the map.

    The same for every map: computed once per process (the figure workers inherit it).
    """
    w, h = IMAGE
    x = (np.arange(w) + 0.5) / w * 2 * X_MAX - X_MAX
    y = (np.arange(h) + 0.5) / h * 2 * Y_MAX - Y_MAX
    lon, lat, inside = inverse_mollweide(*np.meshgrid(x, y))
    lon, lat = np.where(inside, lon, 0.0), np.where(inside, lat, 0.0)
    j = np.clip(((lon + np.pi) / (2 * np.pi) * (GRID[0] - 1)).astype(int), 0, GRID[0] - 2)
    i = np.clip(((lat + np.pi / 2) / np.pi * (GRID[1] - 1)).astype(int), 0, GRID[1] - 2)
    return i, j, inside


def map_image(dirs: FloatArray, values: FloatArray) -> np.ndarray:
    """A map image (origin bottom left): per pixel its cell's nearest direction's value (NaN off the map)."""
    _, _, grid = nearest_grid(dirs, values)
    i, j, inside = pixel_cells()
    return np.where(inside, grid[i, j], np.nan)
