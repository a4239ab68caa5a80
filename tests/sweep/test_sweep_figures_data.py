"""The maps' data: the vectorised per-direction median and the cached nearest-direction cells."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from qpsteer.sweep import figures, mapcells
from qpsteer.sweep.cases import fibonacci_directions


class _Spec:
    def __init__(self, k: int) -> None:
        self.directions = fibonacci_directions(k)


def test_per_direction_is_numpys_median_of_each_direction() -> None:
    rng = np.random.default_rng(3)
    k = 40
    d_idx = rng.integers(0, k - 3, 500)  # uneven counts, and three directions with no row
    values = rng.standard_normal(500)
    table = pa.table({"direction_index": d_idx.astype(np.int32), "x": values})
    out = figures._per_direction(_Spec(k), table, "x")
    for d in range(k):
        mine = values[d_idx == d]
        expected = np.median(mine) if mine.size else np.nan
        assert (np.isnan(out[d]) and np.isnan(expected)) or out[d] == expected, d


def test_the_cell_map_is_computed_once_and_equals_the_nearest_direction() -> None:
    dirs = fibonacci_directions(200)
    mapcells._NEAREST.clear()
    first = mapcells.nearest_cells(dirs)
    assert mapcells.nearest_cells(dirs.copy()) is first  # the same directions: the cached map
    pixels = mapcells.pixel_cells()
    mapcells.clear_map_caches()  # as in a new process: both found again, to the same values
    again = mapcells.nearest_cells(dirs)
    assert again is not first and np.array_equal(again, first)
    assert mapcells.pixel_cells() is not pixels and np.array_equal(mapcells.pixel_cells()[0], pixels[0])
    lon_e, lat_e, grid = mapcells.nearest_grid(dirs, np.arange(200.0))
    lon = 0.5 * (lon_e[1:] + lon_e[:-1])
    lat = 0.5 * (lat_e[1:] + lat_e[:-1])
    for i, j in [(0, 0), (45, 90), (89, 179), (30, 17)]:
        cell = np.array([np.cos(lat[i]) * np.cos(lon[j]), np.cos(lat[i]) * np.sin(lon[j]), np.sin(lat[i])])
        assert grid[i, j] == float(np.argmax(dirs @ cell))


@pytest.mark.parametrize("kind", ["fibonacci", "random", "clustered", "half", "duplicates", "one"])
def test_the_banded_search_is_the_dense_argmax_on_every_cell(kind: str) -> None:
    """``nearest_on_grid`` against ``argmax(dirs @ p)`` at every point: ties to the lowest index."""
    rng = np.random.default_rng(11)
    if kind == "fibonacci":
        dirs = fibonacci_directions(700)
    elif kind == "random":
        dirs = rng.standard_normal((300, 3))
    elif kind == "clustered":  # all near one pole: the band must widen to reach the far cells
        dirs = np.column_stack([0.05 * rng.standard_normal((40, 2)), np.ones(40)])
    elif kind == "half":  # one half of the sphere and a direction at 60 deg on the other: the band
        # of an empty half's equator holds only far directions until it widens to the lone one
        fib = fibonacci_directions(600)
        dirs = np.vstack([fib[fib[:, 1] > 0.0], [[0.0, -0.5, np.sqrt(0.75)]]])
    elif kind == "duplicates":  # repeated directions (a mirror plane's own): the first index wins
        dirs = np.vstack([np.eye(3), -np.eye(3), np.eye(3), [[0.0, 0.0, 1.0]]])
    else:
        dirs = np.array([[0.0, 1.0, 0.0]])
    dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    lon = np.linspace(-np.pi, np.pi, 73)[:-1] + np.pi / 72
    lat = np.linspace(-np.pi / 2, np.pi / 2, 37)[:-1] + np.pi / 72
    got = mapcells.nearest_on_grid(lon, lat, dirs)
    lo, la = np.meshgrid(lon, lat)
    points = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1)
    dense = np.argmax(points.reshape(-1, 3) @ dirs.T, axis=1).reshape(got.shape)
    assert got.shape == (36, 72)
    assert np.array_equal(got, dense)


def test_the_map_image_shows_each_pixels_nearest_direction() -> None:
    from qpsteer.sweep.mollweide import X_MAX, Y_MAX, inverse_mollweide

    dirs = fibonacci_directions(300)
    values = np.arange(300.0)
    image = mapcells.map_image(dirs, values)
    h, w = image.shape
    assert (w, h) == mapcells.IMAGE
    lon_e = np.linspace(-np.pi, np.pi, mapcells.GRID[0])
    lat_e = np.linspace(-np.pi / 2, np.pi / 2, mapcells.GRID[1])
    rng = np.random.default_rng(5)
    on_map = 0
    for r, c in zip(rng.integers(0, h, 400), rng.integers(0, w, 400)):
        x = (c + 0.5) / w * 2 * X_MAX - X_MAX
        y = (r + 0.5) / h * 2 * Y_MAX - Y_MAX
        lon, lat, inside = inverse_mollweide(np.array(x), np.array(y))
        if not inside:
            assert np.isnan(image[r, c])
            continue
        on_map += 1
        j = np.searchsorted(lon_e, lon, side="right") - 1
        i = np.searchsorted(lat_e, lat, side="right") - 1
        lo, la = 0.5 * (lon_e[j] + lon_e[j + 1]), 0.5 * (lat_e[i] + lat_e[i + 1])  # the cell's centre
        cell = np.array([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)])
        assert image[r, c] == float(np.argmax(dirs @ cell)), (r, c)
    assert 250 < on_map < 370  # the ellipse is pi / 4 of the image


def test_the_comparison_draws_matplotlibs_box_plots() -> None:
    """Each box, median, whisker, cap and flier where ``Axes.boxplot`` draws them, NaN left out."""
    from matplotlib.figure import Figure

    rng = np.random.default_rng(2)
    data = [rng.standard_normal(300) ** 3, rng.uniform(0, 1, 50), np.array([np.nan, 1.0, 2.0, 3.0, 40.0])]
    ours = Figure().add_subplot()
    figures._draw_boxes(ours, data)
    theirs = Figure().add_subplot().boxplot([d[np.isfinite(d)] for d in data])
    lines, medians = (c.get_segments() for c in ours.collections)
    assert len(medians) == 3 and len(lines) == 3 + 3 * 4
    boxes = lines[:3]
    for k in range(3):
        np.testing.assert_array_equal(boxes[k], theirs["boxes"][k].get_xydata())
        np.testing.assert_array_equal(medians[k], theirs["medians"][k].get_xydata())
        for part in ("whiskers", "caps"):
            for line in theirs[part][2 * k : 2 * k + 2]:
                assert any(np.array_equal(s, line.get_xydata()) for s in lines[3:]), (part, k)
    fliers = ours.lines[0].get_xydata()
    expected = np.concatenate([f.get_xydata() for f in theirs["fliers"]])
    np.testing.assert_array_equal(fliers, expected)
    assert len(expected) > 5  # the cubed normals have outliers


@pytest.mark.parametrize("dirs", [np.zeros((0, 3)), np.zeros((4, 2)), np.zeros(3)])
def test_the_banded_search_refuses_no_directions_or_other_shapes(dirs: np.ndarray) -> None:
    from qpsteer.errors import ShapeError

    with pytest.raises(ShapeError, match=r"shape \(K, 3\) with K >= 1"):
        mapcells.nearest_on_grid(np.zeros(3), np.zeros(2), dirs)
