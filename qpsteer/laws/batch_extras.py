"""``StepBatch.extras``: a law's per-state diagnostics (``Step.extras``) as columns with a leading N axis.

A :class:`~qpsteer.laws.Step` carries law-specific diagnostics in ``extras`` (o-DSR's dither
``epsilon``, SDA's normalised singular values ``sigma``, DSEA's ``perturbation``, ``alpha`` and
``sigma_m``, the extended Jacobian's ``c``, ``det_extended`` and ``sigma_min``, a QP law's
``refine_iterations``). A StepBatch holds each key as one array: numeric, shape (N,) or (N, ...),
when every row has the key and the values stack; otherwise an object array (N,) holding each row's
value, or None where a row has no such key.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["concat_extras", "row_extras", "set_rows", "stack_extras"]

Extras = dict[str, np.ndarray]


def _column(values: Sequence[Any]) -> np.ndarray:
    """One key's values over the rows: a numeric array if they stack, else an object array (N,)."""
    if all(v is not None for v in values):
        try:
            arr = np.asarray(values)
        except (ValueError, TypeError):  # ragged: an object column
            arr = None
        if arr is not None and arr.dtype != object and arr.ndim >= 1 and arr.shape[0] == len(values):
            return arr
    return _object_column(values)


def stack_extras(rows: Sequence[Mapping[str, Any]]) -> Extras:
    """The columns of N per-row ``extras`` dicts (keys in first-seen order)."""
    keys = list(dict.fromkeys(k for d in rows for k in d))
    return {k: _column([d.get(k) for d in rows]) for k in keys}


def _as_objects(col: np.ndarray | None, size: int) -> list[Any]:
    """A column's row values as a list (None for a missing column)."""
    if col is None:
        return [None] * size
    if col.dtype == object:
        return list(col)
    return [col[i] for i in range(size)]


def concat_extras(parts: Sequence[tuple[int, Mapping[str, np.ndarray]]]) -> Extras:
    """The columns of consecutive blocks ``(rows, extras)``, in order.

    A key that every block has with the same numeric dtype and trailing shape is concatenated;
    any other key becomes an object column (None in the rows of the blocks without it).
    """
    keys = list(dict.fromkeys(k for _, e in parts for k in e))
    out: Extras = {}
    for key in keys:
        cols = [e.get(key) for _, e in parts]
        present = [c for c in cols if c is not None]
        first = present[0]
        if len(present) == len(cols) and all(
            c.dtype != object and c.dtype == first.dtype and c.shape[1:] == first.shape[1:] for c in present
        ):
            out[key] = np.concatenate(present)
        else:
            values = [v for (size, _), c in zip(parts, cols) for v in _as_objects(c, size)]
            out[key] = _column(values)
    return out


def _object_column(values: Sequence[Any]) -> np.ndarray:
    """An object array (N,) of the values, each kept as it is (no stacking of sequences)."""
    col = np.empty(len(values), dtype=object)
    for i, v in enumerate(values):
        col[i] = v
    return col


def set_rows(extras: Extras, size: int, rows: np.ndarray, dicts: Sequence[Mapping[str, Any]]) -> None:
    """Write per-row ``extras`` dicts into the rows ``rows`` of the columns ``extras`` (N = size), in place.

    A column that cannot hold the new values (another dtype or shape, or a new key) becomes an object
    column.
    """
    new = stack_extras(dicts)
    for key, col in new.items():
        base = extras.get(key)
        if (
            base is not None
            and base.dtype != object
            and col.dtype != object
            and base.shape[1:] == col.shape[1:]
            and np.can_cast(col.dtype, base.dtype, casting="same_kind")
        ):
            base[rows] = col
            continue
        values = _as_objects(base, size)
        for r, v in zip(rows.tolist(), _as_objects(col, len(rows))):
            values[r] = v
        extras[key] = _object_column(values)


def row_extras(extras: Mapping[str, np.ndarray], i: int) -> dict[str, Any]:
    """Row ``i``'s extras: numpy scalars as Python numbers, rows of (N, ...) columns as arrays."""
    out: dict[str, Any] = {}
    for key, col in extras.items():
        v = col[i]
        if col.dtype == object and v is None:
            continue
        out[key] = v.item() if isinstance(v, np.generic) else v
    return out
