"""Per-row reductions of (K, w) arrays with few columns, written a column at a time.

numpy reduces ``axis=1`` of an (K, 4) array one short row at a time, about 20 times slower than
the same reduction as ``w - 1`` elementwise passes over the columns (measured: 350 us against 15 us
for ``max |a|`` of a (10,000, 4) array). The values are the same: a maximum is exact, and a sum of
squares adds the columns in order, as numpy's row sum does; NaN propagates as in ``np.max``.
"""

from __future__ import annotations

import numpy as np

from qpsteer._validate import FloatArray

__all__ = ["row_abs_max", "row_finite", "row_norm"]


def row_abs_max(a: FloatArray) -> FloatArray:
    """``max_j |a_ij|`` per row of ``a`` (K, w), w >= 1: ``np.max(np.abs(a), axis=1)`` (NaN propagates)."""
    out = np.abs(a[:, 0])
    for j in range(1, a.shape[1]):
        np.maximum(out, np.abs(a[:, j]), out=out)
    return out


def row_norm(a: FloatArray) -> FloatArray:
    """The Euclidean norm of each row of ``a`` (K, w), w >= 1: ``sqrt(sum_j a_ij^2)``, unscaled."""
    out = a[:, 0] * a[:, 0]
    for j in range(1, a.shape[1]):
        out += a[:, j] * a[:, j]
    return np.sqrt(out, out=out)


def row_finite(a: FloatArray) -> np.ndarray:
    """Whether every entry of each row of ``a`` (K, w), w >= 1, is finite: bool (K,)."""
    out = np.isfinite(a[:, 0])
    for j in range(1, a.shape[1]):
        out &= np.isfinite(a[:, j])
    return out
