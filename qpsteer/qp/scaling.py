r"""The box QP in normalised form, as every backend sees it: rates by the box, the objective by its size.

A law step poses :math:`\min_x \tfrac12 x^T P x + (t\,q_1 + q_0)^T x` s.t. :math:`l \le x \le u`, with
:math:`t\,q_1` the part proportional to the torque request (:math:`t` = its size, a power of two,
so ``hdot / t`` is exact) and :math:`q_0` the rest (the null preference). :func:`scale_qp` writes
it in the variables :math:`y \in [-1, 1]^f` of the :math:`f` gimbals whose box is not a point,

.. math::
    x = c + D y, \qquad c = \tfrac12 (l + u), \quad D = \tfrac12 \operatorname{diag}(u - l),

and divides the objective by its largest coefficient :math:`\sigma`, so that
:math:`\max |P_y| \le 1` and :math:`\max |q_y| \le 2` (both of order one):

.. math::
    P_y = D P D / \sigma, \qquad q_y = D (P c + t\,q_1 + q_0) / \sigma .

The minimiser is the same (a change of variables and a positive factor), and no backend ever sees
a magnitude its tolerances were not made for: rate limits of 1e-12 rad/s and requests of 1e300 N m
become numbers of order one. :math:`\sigma` and the ratios :math:`t/\sigma` are formed from
logarithms, so neither :math:`t\,q_1` nor :math:`D P D` is ever computed where it could overflow or
underflow.

Guards, each documented here as the one rule:

- **Zero-width boxes.** A gimbal whose half-width is at most :data:`ZERO_WIDTH` rad/s, or at most
  :data:`REL_WIDTH` times the widest half-width, is fixed at its box centre (its rate is then
  known to that width); when every gimbal is fixed the box has one answer, and no backend is
  called (:attr:`ScaledQP.free` is empty).
- **Quadratic below double precision.** When the quadratic term is smaller than
  :data:`QUAD_FLOOR` (1e-16) of the linear one over the box (a request more than about 1e16 times
  what the box can deliver), it is raised to that floor: the problem is then a linear program to
  double precision, and the floor only decides rates whose linear coefficient is below the
  rounding error of the others.
- **Nearly linear programs.** When the quadratic term is below :data:`NEAR_LINEAR` (1e-8) of the
  linear one (a request some 1e8 times what the box can deliver, or a tiny rate limit), the
  problem (:attr:`ScaledQP.linear`) is not given to a backend: the exact active-set method solves
  it from the vertex the linear term points to. The dual active-set backends start from the
  unconstrained minimiser, some 1e8 box widths away, and lose the precision to come back:
  quadprog reports "constraints are inconsistent" from about 1e12 on (1e9 on near-singular states).
- **Tiny numbers.** Coefficients below :data:`FLUSH` (1e-200) of the largest are set to zero, so no
  denormal ever reaches a solver.

**The common box.** For ``[-d, d]^n`` (:func:`uniform_width`; every bound equal in size) without
:math:`q_0`, :math:`c = 0` and :math:`D = d I`, so the normalisation is one factor on P and one on q
(:func:`uniform_factors`: ``d / sigma`` and ``t / sigma``) and :func:`unscale` is ``x = d y``;
:func:`qpsteer.qp.problem.sr_scaled` builds the SR QP directly in that form (the same numbers as
:func:`scale_qp` of :func:`~qpsteer.qp.problem.sr_terms`).
"""

from __future__ import annotations

import math
from operator import mul
from typing import NamedTuple

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.qp.tolerances import (
    FLUSH,
    HDOT_ZERO,
    MODERATE_REQUEST,
    NEAR_LINEAR,
    QUAD_FLOOR,
    REL_WIDTH,
    TINY_FACTOR,
    ZERO_WIDTH,
)

__all__ = [
    "ScaledQP",
    "scale_qp",
    "split_request",
    "to_scaled",
    "uniform_factors",
    "uniform_qp",
    "uniform_width",
    "unscale",
]


class ScaledQP(NamedTuple):
    """A box QP in normalised form (see the module docstring).

    Attributes:
        P: :math:`P_y`, shape (f, f), ``max |P| <= 1``.
        q: :math:`q_y`, shape (f,), ``max |q| <= 2`` (the two parts of the linear term are each <= 1).
        free: The indices of the gimbals that are not fixed, in order (f of them).
        center: The box centre :math:`c`, rad/s, n floats: the rates of the fixed gimbals.
        half: The half-widths :math:`D`, rad/s, n floats.
        lb: The box's lower bounds, rad/s, n floats.
        ub: The box's upper bounds, rad/s, n floats.
        linear: The quadratic term is below :data:`NEAR_LINEAR` of the linear one (nearly a linear
            program), which the law solves by the exact active-set method itself (no backend).
        Pl: ``P`` as f lists of f floats.
        ql: ``q`` as f floats.
        uniform: The half-width ``d`` when the box is ``[-d, d]^n`` with every gimbal free (then
            ``x = d y``), else 0.
    """

    P: FloatArray
    q: FloatArray
    free: list[int]
    center: list[float]
    half: list[float]
    lb: list[float]
    ub: list[float]
    linear: bool
    Pl: list[list[float]]
    ql: list[float]
    uniform: float = 0.0


def _log(v: float) -> float:
    return math.log(v) if v > 0.0 else -math.inf


def scale_qp(
    P: list[list[float]], q1: list[float], t: float, q0: list[float], lb: list[float], ub: list[float]
) -> ScaledQP:
    r"""The QP :math:`\min \tfrac12 x^T P x + (t q_1 + q_0)^T x`, :math:`l \le x \le u`, normalised.

    Plain Python floats (at n = 4 each numpy call costs more than its arithmetic).

    Args:
        P: Symmetric positive-definite Hessian, n lists of n floats, of moderate magnitude.
        q1: The linear term per unit request, n floats.
        t: The request's size (>= 0; 0 for no request).
        q0: The rest of the linear term, n floats.
        lb: Finite lower bounds, rad/s, n floats.
        ub: Finite upper bounds, rad/s, n floats, ``lb <= ub``.

    Returns:
        The :class:`ScaledQP`; its ``P`` and ``q`` are finite when the inputs are.
    """
    if not any(q0) and uniform_width(lb, ub):
        return _uniform(P, q1, t, lb, ub)
    half = [0.5 * u - 0.5 * lo for lo, u in zip(lb, ub)]
    center = [0.5 * lo + 0.5 * u for lo, u in zip(lb, ub)]
    cut = max(ZERO_WIDTH, REL_WIDTH * max(half))
    free = [i for i, h in enumerate(half) if h > cut]
    if not free:
        return ScaledQP(np.zeros((0, 0)), np.zeros(0), free, center, half, lb, ub, False, [], [])
    d = max(half[i] for i in free)
    A, b, g = _in_box_variables(P, q1, q0, half, center, free, d)
    Pl, ql, linear = _normalised(A, b, g, d, t)
    return ScaledQP(np.array(Pl), np.array(ql), free, center, half, lb, ub, linear, Pl, ql)


def _in_box_variables(
    P: list[list[float]],
    q1: list[float],
    q0: list[float],
    half: list[float],
    center: list[float],
    free: list[int],
    d: float,
) -> tuple[list[list[float]], list[float], list[float]]:
    """The free gimbals' QP in the box's variables, up to the common width ``d``: ``(A, b, g)``.

    ``A = D P D``, ``b = D (P c + q0)``, ``g = D q1`` with ``D = diag(half_i / d)`` over the free
    gimbals (D = I when every gimbal is free with one width); :func:`_normalised` folds ``d`` in.
    """
    rows = [P[i] for i in free]
    centred = not any(center)
    if len(free) == len(half) and min(half) == d:  # every gimbal free, one width: D = d I
        b = list(q0) if centred else [sum(map(mul, row, center)) + c0 for row, c0 in zip(rows, q0)]
        return rows, b, list(q1)
    dn = [half[i] / d for i in free]
    A = [[row[j] * di * dj for j, dj in zip(free, dn)] for row, di in zip(rows, dn)]
    b = [di * (sum(map(mul, row, center)) + q0[i]) for i, row, di in zip(free, rows, dn)]
    g = [di * q1[i] for i, di in zip(free, dn)]
    return A, b, g


def _normalised(
    A: list[list[float]], b: list[float], g: list[float], d: float, t: float
) -> tuple[list[list[float]], list[float], bool]:
    """``(P_y, q_y, nearly linear)``: the QP divided by its largest coefficient, flushed of denormals.

    ``sigma = max(d p_max, b_max, t g_max)`` is formed from logarithms: ``t g_max`` may overflow and
    ``d p_max`` underflow.
    """
    p_max = max(max(map(abs, r)) for r in A)
    b_max, g_max = max(map(abs, b)), max(map(abs, g))
    log_d = _log(d)
    log_t = _log(t)
    log_sigma = max(log_d + _log(p_max), _log(b_max), log_t + _log(g_max))
    quad = math.exp(log_d - log_sigma)  # d / sigma <= 1 / p_max
    linear = quad * p_max < NEAR_LINEAR
    if quad * p_max < QUAD_FLOOR:
        quad = QUAD_FLOOR / p_max
    inv_sigma = math.exp(-log_sigma)
    ratio = math.exp(min(log_t - log_sigma, 700.0))
    Pl = [[v * quad for v in r] for r in A]
    ql = [bi * inv_sigma + gi * ratio for bi, gi in zip(b, g)]
    if any(0.0 < abs(v) < FLUSH for v in ql) or any(0.0 < abs(v) < FLUSH for r in Pl for v in r):
        Pl = [[v if abs(v) >= FLUSH else 0.0 for v in r] for r in Pl]
        ql = [v if abs(v) >= FLUSH else 0.0 for v in ql]
    return Pl, ql, linear


def uniform_width(lb: list[float], ub: list[float]) -> float:
    """``d`` when the box is ``[-d, d]^n`` with ``d`` above :data:`ZERO_WIDTH`, else 0 (n floats each)."""
    d = ub[0]
    n = len(ub)
    return d if d > ZERO_WIDTH and ub.count(d) == n and lb.count(-d) == n else 0.0


def uniform_factors(p_max: float, g_max: float, d: float, t: float) -> tuple[float, float, bool]:
    """The factors of the box ``[-d, d]^n`` without ``q0``: ``P_y = quad P``, ``q_y = ratio q_1``.

    ``quad = d / sigma`` and ``ratio = t / sigma`` with ``sigma = max(d p_max, t g_max)``, formed from
    logarithms (:func:`scale_qp`), ``p_max = max_i P_ii`` (``|P_ij| <= max_i P_ii`` for a
    positive-definite P) and ``g_max = max |q_1|``. Also returns whether the QP is nearly linear.
    """
    log = math.log  # d > ZERO_WIDTH; t and g_max may be 0
    log_d = log(d)
    log_t = log(t) if t > 0.0 else -math.inf
    log_sigma = log_d + _log(p_max)
    if g_max > 0.0:
        log_sigma = max(log_sigma, log_t + log(g_max))
    quad = math.exp(log_d - log_sigma)
    linear = quad * p_max < NEAR_LINEAR
    if quad * p_max < QUAD_FLOOR:
        quad = QUAD_FLOOR / p_max
    return quad, math.exp(min(log_t - log_sigma, 700.0)), linear


def uniform_qp(
    Pl: list[list[float]],
    ql: list[float],
    d: float,
    lb: list[float],
    ub: list[float],
    factors: tuple[float, float, bool],
) -> ScaledQP:
    """The :class:`ScaledQP` of the box ``[-d, d]^n`` from ``P_y``, ``q_y`` and :func:`uniform_factors`.

    ``P`` and ``q_1`` are of moderate size (:func:`scale_qp`), so an entry can fall below :data:`FLUSH`
    only when a factor is below :data:`~qpsteer.qp.tolerances.TINY_FACTOR`; the entries are then flushed here.
    """
    n = len(ql)
    quad, ratio, linear = factors
    if quad < TINY_FACTOR or ratio < TINY_FACTOR:
        Pl = [[v if abs(v) >= FLUSH else 0.0 for v in r] for r in Pl]
        ql = [v if abs(v) >= FLUSH else 0.0 for v in ql]
    return ScaledQP(np.array(Pl), np.array(ql), list(range(n)), [0.0] * n, [d] * n, lb, ub, linear, Pl, ql, d)


def _uniform(P: list[list[float]], q1: list[float], t: float, lb: list[float], ub: list[float]) -> ScaledQP:
    """:func:`scale_qp` for the common box ``[-d, d]^n`` without ``q0``: ``y = x / d``, one factor each."""
    d = ub[0]
    factors = uniform_factors(max([r[i] for i, r in enumerate(P)]), max(map(abs, q1)), d, t)
    quad, ratio, _ = factors
    return uniform_qp([[v * quad for v in r] for r in P], [v * ratio for v in q1], d, lb, ub, factors)


def unscale(sq: ScaledQP, y: list[float]) -> list[float]:
    """The rates ``x = c + D y`` (n floats, rad/s, inside the box) for the free gimbals' ``y`` (f floats).

    ``y`` is clipped onto [-1, 1]; ``y = -1`` and ``y = 1`` give the bounds exactly.
    """
    d = sq.uniform
    if d:  # x = d y on [-d, d]^n: |d y| <= d for |y| <= 1, and d (+-1) = +-d exactly
        if max(map(abs, y)) <= 1.0:
            return [d * v for v in y]
        return [d * min(max(v, -1.0), 1.0) for v in y]
    x = list(sq.center)
    lb, ub, half = sq.lb, sq.ub, sq.half
    for i, v in zip(sq.free, y):
        if v >= 1.0:
            x[i] = ub[i]
        elif v <= -1.0:
            x[i] = lb[i]
        else:
            x[i] = min(max(x[i] + half[i] * v, lb[i]), ub[i])
    return x


def to_scaled(sq: ScaledQP, x: list[float]) -> list[float]:
    """Rates ``x`` (n floats, rad/s) as the normalised ``y`` of the free gimbals, clipped to [-1, 1]."""
    return [min(max((x[i] - sq.center[i]) / sq.half[i], -1.0), 1.0) for i in sq.free]


def split_request(hdot: FloatArray) -> tuple[list[float], float]:
    """``hdot / t`` and ``t`` (a power of two near ``max |hdot_i|``, so the division is exact).

    ``t = 1`` for requests between 1e-3 and 1e3 N m (the rates are then computed exactly as without
    scaling), ``([0, 0, 0], 0)`` below :data:`HDOT_ZERO`.
    """
    h0, h1, h2 = hdot.tolist()
    peak = max(abs(h0), abs(h1), abs(h2))
    if peak < HDOT_ZERO:
        return [0.0, 0.0, 0.0], 0.0
    if MODERATE_REQUEST[0] <= peak <= MODERATE_REQUEST[1]:
        return [h0, h1, h2], 1.0
    t = math.ldexp(1.0, math.frexp(peak)[1] - 1)  # peak / t in [1, 2): no overflow at the float maximum
    return [h0 / t, h1 / t, h2 / t], t
