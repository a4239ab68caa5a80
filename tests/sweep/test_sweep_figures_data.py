"""The maps' data: the vectorised per-direction median and the cached nearest-direction cells."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from qpsteer.sweep import figures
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
    figures._NEAREST.clear()
    first = figures._nearest_cells(dirs)
    assert figures._nearest_cells(dirs.copy()) is first  # the same directions: the cached map
    lon_e, lat_e, grid = figures._nearest_grid(dirs, np.arange(200.0))
    lon = 0.5 * (lon_e[1:] + lon_e[:-1])
    lat = 0.5 * (lat_e[1:] + lat_e[:-1])
    for i, j in [(0, 0), (45, 90), (89, 179), (30, 17)]:
        cell = np.array([np.cos(lat[i]) * np.cos(lon[j]), np.cos(lat[i]) * np.sin(lon[j]), np.sin(lat[i])])
        assert grid[i, j] == float(np.argmax(dirs @ cell))
