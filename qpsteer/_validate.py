"""Input checks shared by the public functions (cheap enough for a control loop).

The rules, one place for all of qpsteer:

- **Real numbers only.** An array argument (angles, torques, axes, momentum paths) must hold real
  numbers: Python or numpy ints and floats. Strings (even numeric ones), bools, complex numbers,
  dates, ``None`` and other objects raise :class:`~qpsteer.errors.InputTypeError` (a
  ``ShapeError``, so a ``ValueError``, and a ``TypeError``); a ragged nesting raises
  :class:`~qpsteer.errors.ShapeError`. A scalar parameter accepts ``int``, ``float`` and the numpy
  integer and floating scalars alike, and refuses ``bool`` and strings.
- **Finite.** NaN and infinity raise :class:`~qpsteer.errors.NonFiniteError`.
- **A physical range.** Rotor momenta lie in ``[H0_MIN, H0_MAX]`` N m s and a closed-form law's
  torque request satisfies ``max_i |hdot_i| <= HDOT_MAX_RATIO * max(h0)`` (N m); beyond them
  :class:`~qpsteer.errors.MagnitudeError`. Inside these ranges every intermediate of the
  closed-form laws (``J J^T`` ~ h0^2, ``m^2`` ~ h0^6, the truncated-SVD rates ~ 1e12 |hdot| / h0)
  stays a normal finite float, so the rates and ``Step.torque_error`` are finite and meaningful.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpsteer.errors import (
    InputTypeError,
    MagnitudeError,
    NonFiniteError,
    ParameterError,
    QpsteerError,
    ShapeError,
    UnknownKeywordError,
)

FloatArray = NDArray[np.float64]

#: Smallest and largest rotor momentum accepted, N m s (flight CMGs span about 1e-2 to 1e4).
H0_MIN = 1e-12
H0_MAX = 1e12
#: A closed-form law's torque request may reach ``HDOT_MAX_RATIO * max(h0)`` N m (per component): the
#: whole momentum envelope a trillion times per second.
HDOT_MAX_RATIO = 1e12
#: The largest gain of a law whose products grow with it (o-DSR's ``lam0``, the extended Jacobian's
#: ``correction``, 1/s): beyond it they could overflow to inf and NaN rates (a ``ParameterError``).
GAIN_MAX = 1e12

_REAL_KINDS = "fiu"
_FLOAT64 = np.dtype(np.float64)
_KIND_NAMES = {
    "b": "bools",
    "c": "complex numbers",
    "U": "strings",
    "S": "byte strings",
    "M": "dates",
    "m": "time deltas",
    "O": "objects",
    "V": "records",
}
_MAX_SCAN_DEPTH = 8


def _has_bool(value: list[Any] | tuple[Any, ...], depth: int = 0) -> bool:
    """Whether a (nested) list holds a bool; numpy would silently turn ``[True, 0.5]`` into floats."""
    for x in value:
        if isinstance(x, (bool, np.bool_)):
            return True
        if isinstance(x, (list, tuple)) and depth < _MAX_SCAN_DEPTH and _has_bool(x, depth + 1):
            return True
    return False


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def real_array(value: Any, name: str, expected: str) -> FloatArray:
    """``value`` as a float array, refusing anything that is not real numbers (no shape or finiteness check).

    Args:
        value: The argument.
        name: Its name, for the message.
        expected: What was expected (``"shape (4,) rad"``), for the message.

    Raises:
        InputTypeError: Strings, bools, complex numbers, dates, None or other objects; a numpy
            masked array with masked entries (an unmasked one is taken as its data).
        ShapeError: A ragged nesting (rows of different lengths).
        NonFiniteError: An integer too large for a float.
    """
    if isinstance(value, np.ma.MaskedArray):
        if np.ma.getmaskarray(value).any():
            raise InputTypeError(
                f"{name} must be real numbers ({expected}), got a masked array with "
                f"{int(np.ma.count_masked(value))} masked entries: fill them first (value.filled(x))"
            )
        value = np.asarray(value.data)
    if isinstance(value, np.ndarray):
        arr = value if type(value) is np.ndarray else np.asarray(value)
    else:
        if isinstance(value, (bool, np.bool_)) or (isinstance(value, (list, tuple)) and _has_bool(value)):
            raise InputTypeError(
                f"{name} must be real numbers ({expected}), not bools: got {_describe(value)}"
            )
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError) as exc:
            raise ShapeError(
                f"{name} must be a rectangular array of numbers ({expected}), got {_describe(value)}"
            ) from exc
    kind = arr.dtype.kind
    if kind in _REAL_KINDS:
        return arr if arr.dtype == np.float64 else arr.astype(np.float64)
    if kind == "O" and all(
        isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_)) for x in arr.flat
    ):
        try:
            return arr.astype(np.float64)
        except OverflowError as exc:
            raise NonFiniteError(f"{name} must be finite, got a number too large for a float") from exc
    what = _KIND_NAMES.get(kind, f"dtype {arr.dtype}")
    raise InputTypeError(f"{name} must be real numbers ({expected}), not {what}: got {_describe(value)}")


def as_path(value: Any, name: str) -> Path:
    """``value`` (a ``str`` or an ``os.PathLike``, not empty) as a :class:`~pathlib.Path`.

    Raises:
        InputTypeError: Anything else (a number, None, a list: ``Path`` would raise a bare
            ``TypeError``).
        ParameterError: An empty or blank string (``Path("")`` is the current directory).
    """
    if not isinstance(value, (str, os.PathLike)):
        raise InputTypeError(
            f"{name} must be a path (a str or a pathlib.Path), got {type(value).__name__} {value!r}"
        )
    if isinstance(value, str) and not value.strip():
        raise ParameterError(f"{name} must be a non-empty path, got {value!r}")
    return Path(value)


def as_vector(value: Any, size: int, name: str, unit: str = "") -> FloatArray:
    """Return ``value`` as a finite float vector of shape ``(size,)`` or raise a named error.

    Raises:
        InputTypeError: Not real numbers (strings, bools, complex, dates, objects).
        ShapeError: Not of shape ``(size,)``.
        NonFiniteError: NaN or infinity.
    """
    if type(value) is np.ndarray and value.dtype is _FLOAT64:
        arr = value  # the common cases, checked in a fraction of real_array's time
    elif type(value) is list and all([type(x) is float for x in value]):
        arr = np.array(value)
    else:
        arr = real_array(value, name, f"shape ({size},){unit}")
    if arr.shape != (size,):
        raise ShapeError(f"{name} must have shape ({size},){unit}, got shape {arr.shape}")
    # The sum is the fast test; it overflows to inf for finite entries near the float maximum.
    if not math.isfinite(sum(arr.tolist())) and not np.isfinite(arr).all():
        raise NonFiniteError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def real_number(value: Any, name: str, error: type[QpsteerError] = ParameterError, unit: str = "") -> float:
    """``value`` as a finite float: a Python or numpy int or float, not a bool or a string.

    ``unit`` (``"s"``, ``"rad/s"``) is shown in the message.

    Raises:
        error: Not a real number, or not finite (``error`` is the caller's kind of error:
            :class:`~qpsteer.errors.ParameterError` by default).
    """
    if type(value) is float and value - value == 0.0:  # the usual case, a finite Python float
        return value
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in _REAL_KINDS:
        value = value.item()
    unit = f" ({unit.strip()})" if unit.strip() else ""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise error(f"{name} must be a real number{unit}, got {_describe(value)}")
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise error(f"{name} must be a finite number{unit}, got {_describe(value)}")
    return v


def positive_number(value: Any, name: str, unit: str = "", allow_zero: bool = False) -> float:
    """``value`` as a finite float > 0 (``>= 0`` with ``allow_zero``): :func:`real_number`, then the sign.

    Raises:
        ParameterError: Not a real number, not finite, or not positive; ``unit`` is shown.
    """
    v = real_number(value, name, unit=unit)
    if v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        shown = f" ({unit.strip()})" if unit.strip() else ""
        raise ParameterError(f"{name} must be finite and {bound}{shown}, got {value!r}")
    return v


#: The smallest relative tolerance of the adaptive integrators: scipy's own floor (100 machine
#: epsilons), below which ``solve_ivp`` would raise it with a warning.
RTOL_MIN = 100.0 * float(np.finfo(float).eps)
#: The smallest absolute tolerance of the adaptive integrators. The error norm divides by it and
#: squares the quotients: below about 1e-150 that overflowed in numpy and the run failed.
ATOL_MIN = 1e-100


def integrator_tolerances(rtol: Any, atol: Any, unit: str = "") -> tuple[float, float]:
    """``rtol`` and ``atol`` of an adaptive integrator: finite, ``>= RTOL_MIN`` and ``>= ATOL_MIN``.

    Raises:
        ParameterError: Not a finite positive number, or below its floor (the message gives it).
    """
    r = positive_number(rtol, "rtol", "relative")
    a = positive_number(atol, "atol", unit)
    if r < RTOL_MIN:
        raise ParameterError(
            f"rtol must be at least {RTOL_MIN:.3g} (100 machine epsilons, scipy's floor), got {rtol!r}"
        )
    if a < ATOL_MIN:
        shown = f" {unit.strip()}" if unit.strip() else ""
        raise ParameterError(
            f"atol must be at least {ATOL_MIN:g}{shown} (the error norm overflows below), got {atol!r}"
        )
    return r, a


def float_list(value: Any) -> list[Any]:
    """An array's elements as Python floats (``tolist``), a sequence's as ``float``: for scalar arithmetic.

    Python floats are IEEE doubles, as numpy's float64 scalars are, and their arithmetic gives the
    same bits; it is several times cheaper than numpy's on a few elements (one control step).
    """
    return value.tolist() if isinstance(value, np.ndarray) else [float(v) for v in value]


def check_finite(arr: FloatArray, name: str) -> None:
    """Raise :class:`NonFiniteError` when ``arr`` has a NaN or an infinity."""
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} must be finite (no NaN or inf)")


def check_request(hdot: list[float], h_ref: float) -> None:
    """Raise :class:`MagnitudeError` when ``max_i |hdot_i| > HDOT_MAX_RATIO * h_ref`` (N m).

    Args:
        hdot: The torque request, N m (three floats).
        h_ref: The array's largest rotor momentum, N m s.
    """
    lim = HDOT_MAX_RATIO * h_ref
    h0, h1, h2 = hdot
    if -lim <= h0 <= lim and -lim <= h1 <= lim and -lim <= h2 <= lim:
        return
    peak = max(abs(h0), abs(h1), abs(h2))
    raise MagnitudeError(
        f"hdot must satisfy max |hdot_i| <= {HDOT_MAX_RATIO:g} * max(h0) = "
        f"{HDOT_MAX_RATIO * h_ref:.6g} N m, got {peak:.6g} N m"
    )


def check_h0(h0: FloatArray, error: type[QpsteerError] = MagnitudeError) -> None:
    """Raise ``error`` when a rotor momentum lies outside ``[H0_MIN, H0_MAX]`` N m s."""
    bad = [float(h) for h in h0.tolist() if not H0_MIN <= h <= H0_MAX]
    if bad:
        raise error(f"h0 must lie in [{H0_MIN:g}, {H0_MAX:g}] N m s for every CMG, got {bad[0]!r}")


def unit_vector(value: FloatArray) -> tuple[FloatArray, float]:
    """``value / |value|`` and ``|value|`` without overflow or underflow (scaled by the largest component).

    ``|value|`` may be inf for components near the float maximum; the unit vector is always exact.
    Returns ``(zeros, 0.0)`` for the zero vector.
    """
    peak = float(np.max(np.abs(value))) if value.size else 0.0
    if peak == 0.0:
        return np.zeros_like(value), 0.0
    scaled = value / peak
    norm = float(np.sqrt(scaled @ scaled))
    return scaled / norm, peak * norm


def check_indices(value: Any, name: str, n: int | None = None) -> tuple[int, ...]:
    """Integer gimbal indices ``>= 0`` (and ``< n`` when given), sorted, duplicates dropped.

    Refuses floats (``1.5``, even ``1.0``), bools and strings: ``int(1.5)`` would silently lock
    gimbal 1.

    Raises:
        ParameterError: Not an iterable of integers, or an index out of range.
    """
    where = "[0, ...)" if n is None else f"[0, {n})"
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise ParameterError(f"{name} must be gimbal indices in {where}, got {_describe(value)}")
    out: set[int] = set()
    for x in value:
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Integral):
            raise ParameterError(f"{name} must be integer gimbal indices in {where}, got {_describe(x)}")
        i = int(x)
        if i < 0 or (n is not None and i >= n):
            raise ParameterError(f"{name} index {i} is outside {where}")
        out.add(i)
    return tuple(sorted(out))


def positive_weights(value: Any, name: str) -> FloatArray | None:
    """Per-gimbal weights as a read-only (n,) array of finite numbers > 0, or None for None.

    Raises:
        InputTypeError: Not real numbers.
        ParameterError: Not a non-empty vector of finite numbers > 0.
    """
    if value is None:
        return None
    w = real_array(value, name, "n finite numbers > 0")
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or not np.all(w > 0.0):
        raise ParameterError(f"{name} must be n finite numbers > 0, got {value!r}")
    w = w.copy()
    w.flags.writeable = False
    return w


def reject_unknown(kwargs: dict[str, Any], valid: list[str], where: str) -> None:
    """Raise :class:`UnknownKeywordError` naming the misspelled keywords and the valid ones."""
    if kwargs:
        bad = ", ".join(sorted(kwargs))
        raise UnknownKeywordError(f"{where} got unknown keyword(s) {bad}; valid: {', '.join(valid)}")
