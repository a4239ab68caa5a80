"""The column-at-a-time row reductions of :mod:`qpsteer._rows` against numpy's ``axis=1`` reductions."""

import numpy as np
import pytest

from qpsteer._rows import row_abs_max, row_finite, row_norm


@pytest.mark.parametrize("width", [1, 3, 4, 6])
def test_equal_to_numpy_row_reductions(width):
    rng = np.random.default_rng(width)
    a = rng.normal(size=(257, width)) * 10.0 ** rng.integers(-300, 300, size=(257, 1))
    a[5, 0] = np.nan
    a[7, -1] = np.inf
    a[9, width // 2] = -np.inf
    a[11] = 0.0
    a[13] = -0.0
    np.testing.assert_array_equal(row_abs_max(a), np.max(np.abs(a), axis=1))
    np.testing.assert_array_equal(row_finite(a), np.isfinite(a).all(axis=1))
    with np.errstate(over="ignore"):
        np.testing.assert_array_equal(row_norm(a), np.linalg.norm(a, axis=1))


def test_inputs_are_not_changed_and_outputs_are_fresh():
    a = np.array([[3.0, -4.0], [-1.0, 0.5]])
    before = a.copy()
    peak, norm = row_abs_max(a), row_norm(a)
    np.testing.assert_array_equal(a, before)
    np.testing.assert_array_equal(peak, [4.0, 1.0])
    np.testing.assert_allclose(norm, [5.0, np.sqrt(1.25)], rtol=1e-15)
    peak[0] = 9.0
    assert a[0, 1] == -4.0 and row_abs_max(a)[0] == 4.0
