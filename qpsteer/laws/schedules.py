r"""The gain schedules of the laws, each written once: the SR weight k(m) and the null gain lambda(m).

Each schedule is one formula on the normalised measure :math:`m_n = m / h_{ref}^3`:

- the SR weight of the paper, :math:`k = \min(k_0 / m, k_{max})` for :math:`m \le m_{cr}`, else 0;
- the null gain of eq. (5), :math:`\lambda = m^6` for :math:`m \ge 1`, :math:`m^{-6}` below,
  capped at :math:`\lambda_{max}` (:math:`\lambda_{max}` below :math:`m_{low} = \lambda_{max}^{-1/6}`).

The ``*_batch`` form is the source: it runs on numpy arrays of any shape and, given CasADi's
``fmin`` and ``if_else``, on symbolic expressions (the generated C of :mod:`qpsteer.codegen` is
built from it). The float form beside it is the per-state law's fast path, with the same operations
so that both give the same bits (``tests/laws/test_schedules.py`` holds them, and the CasADi form,
equal). The native kernel (``qpsteer/csrc/steer_core.h``) writes the same operations in C.

The powers are products (:func:`sixth_power`), never ``pow``: a product is correctly rounded on every
CPU, numpy's SIMD ``np.power`` is not.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["null_gain", "null_gain_batch", "null_m_low", "sixth_power", "sr_gain", "sr_gain_batch"]


def sixth_power(m: Any) -> Any:
    """``m**6`` as three products, ``(m m)(m m)(m m)``, for a float, an array or an expression.

    A product is correctly rounded on every CPU, while ``pow`` is not: numpy's SIMD ``np.power``
    differs from libm's ``pow`` in the last bit for about 5 % of arguments on AVX-512. So the
    per-state law, the batched numpy path and the native kernel agree bit for bit on any CPU.
    """
    m2 = m * m
    return m2 * m2 * m2


def sr_gain(m: float, k0: float = 0.1, k_max: float = 0.2, m_cr: float = 1.0) -> float:
    """The paper's SR weighting schedule at one measure: 0 above ``m_cr``, else ``min(k0 / m, k_max)``.

    k_max at m = 0 (where ``k0 / m`` is infinite). The same bits as :func:`sr_gain_batch`.
    """
    if m > m_cr:
        return 0.0
    if m <= 0.0:
        return k_max
    k = k0 / m
    return k if k < k_max else k_max


def sr_gain_batch(
    m: Any,
    k0: float,
    k_max: float,
    m_cr: float,
    where: Callable[[Any, Any, Any], Any] = np.where,
    fmin: Callable[[Any, Any], Any] = np.fmin,
) -> Any:
    """:func:`sr_gain` for measures of any shape or, with CasADi's ``if_else`` and ``fmin``, an expression.

    ``where(m > 0, fmin(k0 / m, k_max), k_max) * (m <= m_cr)``: k_max at m = 0 whatever k0 (CasADi
    folds ``0 / m`` to 0, numpy makes it NaN; the ``where`` gives both the float form's value).
    """
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        return where(m > 0.0, fmin(k0 / m, k_max), k_max) * (m <= m_cr)


def null_m_low(lam_max: float) -> float:
    """The measure below which eq. (5)'s m^-6 exceeds ``lam_max``: ``lam_max ** (-1/6)``."""
    return float(lam_max ** (-1.0 / 6.0))


def null_gain(m: float, lam_max: float, m_low: float) -> float:
    """lambda(m) of eq. (5) at one measure: m^6 for m >= 1, m^-6 below, capped at ``lam_max``.

    ``m_low`` is :func:`null_m_low` of ``lam_max`` (below it the cap holds and m^-6 is not formed,
    so it never overflows). The same bits as :func:`null_gain_batch`.
    """
    if m >= 1.0:
        p = sixth_power(m)
    elif m <= m_low:
        p = lam_max
    else:
        p = 1.0 / sixth_power(m)
    return lam_max if lam_max < p else p


def null_gain_batch(
    m: Any,
    lam_max: float,
    m_low: float,
    where: Callable[[Any, Any, Any], Any] = np.where,
    fmin: Callable[[Any, Any], Any] = np.fmin,
) -> Any:
    """:func:`null_gain` for measures of any shape or, with CasADi's ``if_else``, ``fmin``, an expression."""
    m6 = sixth_power(m)
    with np.errstate(divide="ignore", over="ignore"):
        low = where(m <= m_low, lam_max, 1.0 / m6)
    return fmin(where(m >= 1.0, m6, low), lam_max)
