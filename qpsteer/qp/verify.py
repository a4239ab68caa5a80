r"""The checks every backend's answer passes before a law calls it solved; nearly linear QPs.

:func:`as_solution` turns a solver's answer into f floats, or None when it is not a real vector of
f numbers (an (f, 1) array is reshaped; complex, object or other shapes are refused).

:func:`kkt_ok` checks the first-order (KKT) conditions of a normalised box QP
(:mod:`qpsteer.qp.scaling`: :math:`\max |P| \le 1`, :math:`\max |q| \le 2`, box :math:`[-1, 1]`) at
a point :math:`y`: with the gradient :math:`g = P y + q`,

- a free coordinate (strictly inside the box) has :math:`|g_i| \le` ``tol``;
- a coordinate at its lower bound has :math:`g_i \ge -` ``tol``, at its upper bound :math:`g_i \le` ``tol``.

For a strictly convex QP these conditions hold at the minimiser only. The tolerance is absolute
because the problem is normalised: 1e-10 is about a million times the rounding error of an exact
active-set solve and well below what a solver that has the wrong active set leaves (order one).
"""

from __future__ import annotations

from operator import mul
from typing import Any

import numpy as np

from qpsteer.qp.active_set import refine_unit_box
from qpsteer.qp.scaling import ScaledQP
from qpsteer.qp.tolerances import KKT_EDGE, KKT_TOL

__all__ = ["as_solution", "kkt_ok", "solve_linear_limit"]

_FLOAT64 = np.dtype(np.float64)


def kkt_ok(P: list[list[float]], q: list[float], y: list[float], tol: float = KKT_TOL) -> bool:
    """Whether ``y`` (n floats in [-1, 1]) meets the KKT conditions of ``min 1/2 y'Py + q'y`` on [-1, 1]^n.

    Args:
        P: The normalised Hessian, n lists of n floats.
        q: The normalised linear term, n floats.
        y: The point, n floats (clipped onto the box by the caller).
        tol: The tolerance on the gradient.
    """
    edge = 1.0 - KKT_EDGE
    if len(y) == 4:  # the usual size, written out: the same sums in the same order, without map()
        y0, y1, y2, y3 = y
        grad = [p0 * y0 + p1 * y1 + p2 * y2 + p3 * y3 + qi for (p0, p1, p2, p3), qi in zip(P, q)]
    else:
        grad = [sum(map(mul, Pi, y)) + qi for Pi, qi in zip(P, q)]
    for g, yi in zip(grad, y):
        if yi >= edge:
            if g > tol:
                return False
        elif yi <= -edge:
            if g < -tol:
                return False
        elif not abs(g) <= tol:
            return False
    return True


def as_solution(x: Any, f: int) -> list[float] | None:
    """A solver's answer as f floats, or None when it is not a real vector of f numbers.

    An (f, 1) or (1, f) real array is reshaped; complex, object, string or other shapes are None.
    """
    if type(x) is np.ndarray and x.dtype is _FLOAT64 and x.shape == (f,):
        return x.tolist()  # the usual answer
    if x is None:
        return None
    try:
        a = np.asarray(x)
    except Exception:  # an object numpy cannot take at all
        return None
    if a.dtype.kind not in "fiu" or a.size != f or a.ndim > 2 or (a.ndim == 2 and 1 not in a.shape):
        return None
    return a.reshape(f).astype(float).tolist()


def solve_linear_limit(sq: ScaledQP) -> tuple[list[float], int, bool]:
    """A normalised QP that is nearly a linear program (:attr:`ScaledQP.linear`), by the exact active set.

    Started from the vertex its linear term points to, with those bounds as the working set.
    Returns ``(y, iterations, converged)``.
    """
    ql = sq.ql
    sign = [-1.0 if v > 0.0 else (1.0 if v < 0.0 else 0.0) for v in ql]
    y, iterations, converged = refine_unit_box(sq.Pl, ql, sign, sign)
    return y, iterations, bool(converged)
