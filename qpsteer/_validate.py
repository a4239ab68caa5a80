"""Input checks shared by the public functions (cheap enough for a control loop)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpsteer.errors import NonFiniteError, ShapeError, UnknownKeywordError

FloatArray = NDArray[np.float64]


def as_vector(value: Any, size: int, name: str, unit: str = "") -> FloatArray:
    """Return ``value`` as a finite float vector of shape ``(size,)`` or raise a named error."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric array of shape ({size},), got {value!r}") from exc
    if arr.shape != (size,):
        raise ShapeError(f"{name} must have shape ({size},){unit}, got shape {arr.shape}")
    if not math.isfinite(sum(arr.tolist())):
        raise NonFiniteError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def check_finite(arr: FloatArray, name: str) -> None:
    """Raise :class:`NonFiniteError` when ``arr`` has a NaN or an infinity."""
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} must be finite (no NaN or inf)")


def reject_unknown(kwargs: dict[str, Any], valid: list[str], where: str) -> None:
    """Raise :class:`UnknownKeywordError` naming the misspelled keywords and the valid ones."""
    if kwargs:
        bad = ", ".join(sorted(kwargs))
        raise UnknownKeywordError(f"{where} got unknown keyword(s) {bad}; valid: {', '.join(valid)}")
