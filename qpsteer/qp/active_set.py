r"""The exact solution of strictly convex box QPs: one at a time, or N at once.

Every function here solves

.. math:: \min_x\; \tfrac12 x^T P x + q^T x \quad \text{s.t.} \quad l \le x \le u

with :math:`P` symmetric positive definite, by one method in two forms side by side:

- **One QP** (plain Python floats: at the n = 4 of a CMG pyramid each numpy call would cost as
  much as its arithmetic). :func:`refine_active_set` is the primal active-set method started from
  a guess (an iterative solver's answer): from the right active set it ends after one small
  Cholesky solve and a KKT check. :func:`solve_exact` is the reference: for n <= 8 it enumerates
  every active set.
- **N QPs at once** (numpy over the rows, the rows last: each entry an (N,) array), in
  :mod:`qpsteer.qp.active_set_batch`: :func:`~qpsteer.qp.active_set_batch.solve_exact_batch` and
  :func:`~qpsteer.qp.active_set_batch.solve_exact_columns` run the same active-set method on every
  row at once (a Cholesky factorisation written over the rows, no ``np.linalg`` call per row), then
  enumerate any row it did not end in ``4 n + 10`` iterations (none in our tests; a safeguard).

Both forms share their rules and tolerances (:mod:`qpsteer.qp.tolerances`: the working set starts
on the bounds the guess touches, the first blocking bound is added, the most violated multiplier
beyond :func:`~qpsteer.qp.tolerances.multiplier_tolerance` is released; the enumeration keeps the
feasible candidate of least objective). Each row's answer is the minimiser, unique for
positive-definite P: the batched rows equal :func:`solve_exact` to round-off times the condition
number of the free block (``tests/qp/test_active_set_batch.py``). The generated flight C
(``qpsteer/codegen/c/qp_solve.c``) is the one-QP form in C.
"""

from __future__ import annotations

import itertools
import math
import operator
from operator import mul
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, real_array
from qpsteer.errors import InfeasibleError, NonFiniteError, ParameterError, ShapeError
from qpsteer.qp.problem import BoxQP
from qpsteer.qp.tolerances import NEAR_BOUND, PRIMAL_RTOL, SYMMETRY_RTOL, multiplier_tolerance

__all__ = ["ActiveSetResult", "box_scale", "refine_active_set", "refine_unit_box", "solve_exact"]


class ActiveSetResult(NamedTuple):
    """The result of :func:`refine_active_set` (unpacks as ``x, active, iterations, converged``).

    Attributes:
        x: The solution, inside the box, shape (n,).
        active: -1 at the lower bound, +1 at the upper bound, 0 free; shape (n,).
        iterations: Active-set iterations used (each one equality-constrained solve).
        converged: The KKT conditions hold; if not, ``x`` is the last feasible iterate.
    """

    x: FloatArray
    active: FloatArray
    iterations: int
    converged: bool


def _cholesky_solve(A: list[list[float]], b: list[float]) -> list[float] | None:
    """Solve ``A x = b`` for a small symmetric positive-definite A by Cholesky, or None if not SPD.

    Row-oriented, with the inner products as ``sum(map(mul, ...))`` (C loops, no Python frames):
    the rows of L grow as they are computed, so each product stops at the right length.
    """
    k = len(b)
    if k == 3:
        return _cholesky_solve3(A, b)
    L: list[list[float]] = []
    for i in range(k):
        Ai = A[i]
        Li: list[float] = []
        for j in range(i):
            Lj = L[j]
            Li.append((Ai[j] - sum(map(mul, Li, Lj))) / Lj[j])
        v = Ai[i] - sum(map(mul, Li, Li))
        if not v > 0.0:
            return None
        Li.append(math.sqrt(v))
        L.append(Li)
    y: list[float] = []
    for i in range(k):
        Li = L[i]
        y.append((b[i] - sum(map(mul, Li, y))) / Li[i])
    x = [0.0] * k
    for i in range(k - 1, -1, -1):
        s = 0.0
        for p in range(i + 1, k):
            s += L[p][i] * x[p]
        x[i] = (y[i] - s) / L[i][i]
    return x


def _cholesky_solve3(A: list[list[float]], b: list[float]) -> list[float] | None:
    """:func:`_cholesky_solve` written out for 3 x 3 (the free block with one bound active, n = 4)."""
    (a00, _, _), (a10, a11, _), (a20, a21, a22) = A
    if not a00 > 0.0:
        return None
    l00 = math.sqrt(a00)
    l10 = a10 / l00
    l20 = a20 / l00
    d1 = a11 - l10 * l10
    if not d1 > 0.0:
        return None
    l11 = math.sqrt(d1)
    l21 = (a21 - l20 * l10) / l11
    d2 = a22 - (l20 * l20 + l21 * l21)
    if not d2 > 0.0:
        return None
    l22 = math.sqrt(d2)
    y0 = b[0] / l00
    y1 = (b[1] - l10 * y0) / l11
    y2 = (b[2] - (l20 * y0 + l21 * y1)) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - (l10 * x1 + l20 * x2)) / l00
    return [x0, x1, x2]


def _refine(
    P: list[list[float]],
    q: list[float],
    lb: list[float],
    ub: list[float],
    x0: list[float],
    cap: int,
    scale: float,
    hint: list[float] | None = None,
) -> tuple[list[float], list[float], int, bool]:
    """The active-set method of :func:`refine_active_set` on plain lists; ``scale`` bounds ``|lb|, |ub|``.

    Written in plain floats for the small n of CMG arrays, where each numpy call would cost as much
    as its arithmetic: the common path (the guess has the right active set) is one Cholesky solve of
    the free subsystem and one multiplier check.
    """
    n = len(q)
    rng = range(n)
    x, act, fixed, trace = _working_set(P, lb, ub, x0, NEAR_BOUND * (1.0 + scale), hint)
    # Multipliers below this count as zero (|P_ij| <= trace P for positive-definite P).
    gtol = multiplier_tolerance(trace, scale, math.sqrt(sum(map(mul, q, q))))
    for it in range(1, cap + 1):
        free = [i for i in rng if act[i] == 0.0]
        xb = [0.0 if a == 0.0 else (lo if a < 0.0 else hi) for a, lo, hi in zip(act, lb, ub)]
        if free:
            rhs = [-(q[i] + sum(map(mul, P[i], xb))) for i in free]
            sol = _cholesky_solve([list(map(P[i].__getitem__, free)) for i in free], rhs)
            if sol is None:
                return list(map(min, map(max, x, lb), ub)), act, it, False
            xs = xb
            for i, v in zip(free, sol):
                xs[i] = v
            alpha, jb, side = _first_blocking(free, x, xs, lb, ub)
            if jb >= 0:
                # Step from x towards xs up to the first bound it meets, and add that bound.
                step = max(alpha, 0.0)
                x = [min(max(v + step * (w - v), lo), hi) for v, w, lo, hi in zip(x, xs, lb, ub)]
                act[jb] = side
                x[jb] = lb[jb] if side < 0 else ub[jb]
                continue
            x = xs
            if len(free) == n:
                return x, act, it, True
        else:
            x = xb
        j = _most_violated(P, q, x, act, fixed, gtol)
        if j < 0:
            return x, act, it, True
        act[j] = 0.0
    return list(map(min, map(max, x, lb), ub)), act, cap, False


def _working_set(
    P: list[list[float]],
    lb: list[float],
    ub: list[float],
    x0: list[float],
    near: float,
    hint: list[float] | None,
) -> tuple[list[float], list[float], list[bool], float]:
    """The start of :func:`_refine`: ``x0`` clipped, its active bounds (or ``hint``'s), and trace P.

    Returns ``(x, act, fixed, trace)``: ``act[i]`` is -1 (at the lower bound), 1 (upper) or 0 (free);
    ``fixed[i]`` says ``lb[i] == ub[i]``.
    """
    x = list(map(min, map(max, x0, lb), ub))
    fixed = list(map(operator.eq, lb, ub))
    act = [0.0] * len(x)
    trace = 0.0
    for i in range(len(x)):
        trace += P[i][i]
        if x[i] <= lb[i] + near or fixed[i]:
            act[i] = -1.0
        elif x[i] >= ub[i] - near:
            act[i] = 1.0
        if hint is not None and hint[i] != 0.0 and not fixed[i]:
            act[i] = hint[i]
            x[i] = lb[i] if hint[i] < 0.0 else ub[i]
    return x, act, fixed, trace


def _first_blocking(
    free: list[int], x: list[float], xs: list[float], lb: list[float], ub: list[float]
) -> tuple[float, int, float]:
    """The first bound met on the way from ``x`` to ``xs``: ``(step, gimbal, side)``, gimbal -1 if none."""
    alpha, jb, side = 1.0, -1, 0.0
    for i in free:
        if xs[i] < lb[i]:
            t, sd = (lb[i] - x[i]) / (xs[i] - x[i]), -1.0
        elif xs[i] > ub[i]:
            t, sd = (ub[i] - x[i]) / (xs[i] - x[i]), 1.0
        else:
            continue
        if jb < 0 or t < alpha:
            alpha, jb, side = t, i, sd
    return alpha, jb, side


def _most_violated(
    P: list[list[float]], q: list[float], x: list[float], act: list[float], fixed: list[bool], gtol: float
) -> int:
    """The active bound whose multiplier has the wrong sign the most (above ``gtol``), or -1.

    KKT: at the lower bound the gradient must be >= 0, at the upper bound <= 0.
    """
    j, worst = -1, gtol
    for i in range(len(x)):
        if act[i] != 0.0 and not fixed[i]:
            v = act[i] * (sum(map(mul, P[i], x)) + q[i])
            if v > worst:
                j, worst = i, v
    return j


def box_scale(lb: list[float], ub: list[float]) -> float:
    """The largest finite ``|bound|`` (0 when none is finite): the scale of the box's tolerances."""
    return max([abs(v) for v in lb + ub if math.isfinite(v)], default=0.0)


def refine_active_set(
    P: ArrayLike,
    q: ArrayLike,
    lb: ArrayLike,
    ub: ArrayLike,
    x0: ArrayLike,
    max_iter: int | None = None,
    scale: float | None = None,
    active: ArrayLike | None = None,
) -> ActiveSetResult:
    r"""Exact solution of :math:`\min \tfrac12 x^T P x + q^T x` s.t. :math:`l \le x \le u` from a guess.

    A primal active-set method for a strictly convex box QP. The guess is clipped onto the box and
    the bounds it touches (within :data:`~qpsteer.qp.tolerances.NEAR_BOUND` relative), and those
    named in ``active``, form the first working set; each iteration solves the equality-constrained
    subproblem on the free variables exactly (Cholesky), then either steps to the first blocking
    bound (adding it) or, at a feasible subspace minimiser, releases the bound with the most
    violated multiplier, until the KKT conditions hold (multipliers to
    :func:`~qpsteer.qp.tolerances.multiplier_tolerance`). From the active set of an iterative
    solver it ends after one solve.

    Args:
        P: Positive-definite Hessian, shape (n, n).
        q: Linear term, shape (n,).
        lb: Lower bounds, shape (n,), ``lb <= ub`` (``lb == ub`` fixes a variable; ``-inf`` allowed).
        ub: Upper bounds, shape (n,) (``inf`` allowed).
        x0: The starting guess, shape (n,) (need not be feasible).
        max_iter: Iteration cap; default ``4 n + 10``.
        scale: The largest finite ``|bound|``, if the caller has it (computed otherwise).
        active: Bounds to start with besides those ``x0`` touches, shape (n,): -1 lower, +1 upper,
            0 none; for instance the bounds the unconstrained minimiser violates (a wrong guess
            costs iterations, never the answer).

    Returns:
        An :class:`ActiveSetResult`. A P that is not positive definite on the free variables ends
        the method with ``converged = False``.

    Raises:
        ShapeError, InputTypeError, NonFiniteError: As :class:`~qpsteer.qp.BoxQP` for ``P``, ``q``,
            ``lb``, ``ub``; ``x0`` not n finite real numbers, ``active`` not n entries of -1, 0, 1.
        ParameterError: ``max_iter`` not an integer >= 1.
    """
    qp = BoxQP(P, q, lb, ub)  # type: ignore[arg-type]  # converted and checked there
    n = qp.n
    guess = real_array(x0, "x0", f"shape ({n},)")
    if guess.shape != (n,) or not np.all(np.isfinite(guess)):
        raise (ShapeError if guess.shape != (n,) else NonFiniteError)(
            f"x0 must be {n} finite numbers (the guess), got {guess.tolist()}"
        )
    hint = None
    if active is not None:
        act = real_array(active, "active", f"shape ({n},)")
        if act.shape != (n,) or not np.all(np.isin(act, (-1.0, 0.0, 1.0))):
            raise (ShapeError if act.shape != (n,) else ParameterError)(
                f"active must be {n} entries of -1 (lower bound), 0 (none) or 1 (upper), got {act.tolist()}"
            )
        hint = act.tolist()
    if max_iter is not None and (
        isinstance(max_iter, (bool, np.bool_)) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1
    ):
        raise ParameterError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    ql, lbl, ubl, x0l = qp.q.tolist(), qp.lb.tolist(), qp.ub.tolist(), guess.tolist()
    cap = 4 * n + 10 if max_iter is None else int(max_iter)
    sc = box_scale(lbl, ubl) if scale is None else scale
    x, working, it, ok = _refine(qp.P.tolist(), ql, lbl, ubl, x0l, cap, sc, hint)
    return ActiveSetResult(np.array(x, dtype=float), np.array(working), it, ok)


def refine_unit_box(
    P: list[list[float]], q: list[float], y0: list[float], active: list[float] | None = None
) -> tuple[list[float], int, bool]:
    """:func:`refine_active_set` on the box ``[-1, 1]^n`` of a normalised QP, in plain floats.

    The per-step form (no array is built): ``P`` n lists of n floats, ``q``, ``y0`` and ``active``
    n floats. Returns ``(y, iterations, converged)``, the same numbers as :func:`refine_active_set`
    with ``lb = -1``, ``ub = 1`` and ``scale = 1``.
    """
    n = len(q)
    y, _, it, ok = _refine(P, q, [-1.0] * n, [1.0] * n, y0, 4 * n + 10, 1.0, active)
    return y, it, ok


def solve_exact(problem: BoxQP | Any) -> FloatArray:
    r"""The exact solution of a box-constrained strictly convex QP, for reference and tests.

    For ``n <= 8`` variables by enumeration of the active sets: every assignment of each variable
    to free, lower or upper bound is solved exactly on the free variables, and the feasible
    candidate with the lowest objective is the optimum (the optimum's own active set is among the
    candidates and every feasible point costs at least the optimum). Larger problems use
    :func:`refine_active_set` from the unconstrained minimiser.

    Args:
        problem: A :class:`~qpsteer.qp.BoxQP`, or a :class:`qpsolvers.Problem` with ``P``, ``q``,
            ``lb``, ``ub`` only (as returned by ``QPSteering.problem``).

    Returns:
        The minimiser, shape (n,), inside the box.

    Raises:
        ParameterError: The problem has general constraints or no bounds, or P is not symmetric
            positive definite (the minimiser would not be unique), or so ill-conditioned that a
            block solve fails (never numpy's ``LinAlgError``).
        InfeasibleError: Some ``lb > ub``.
    """
    qp = problem if isinstance(problem, BoxQP) else BoxQP.from_qpsolvers(problem)
    P, q, lb, ub = qp.P, qp.q, qp.lb, qp.ub
    if np.any(lb > ub):
        raise InfeasibleError(f"lb > ub at index {int(np.flatnonzero(lb > ub)[0])}")
    if not np.all(np.isfinite(P)) or not np.allclose(
        P, P.T, rtol=0.0, atol=SYMMETRY_RTOL * float(np.max(np.abs(P)))
    ):
        raise ParameterError("solve_exact needs a finite symmetric P")
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        raise ParameterError("solve_exact needs a strictly convex QP: P is not positive definite") from None
    try:
        return _enumerate(P, q, lb, ub, qp.n)
    except np.linalg.LinAlgError as exc:
        raise ParameterError(f"solve_exact: P is too ill-conditioned to solve ({exc})") from None


def _enumerate(P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, n: int) -> FloatArray:
    """:func:`solve_exact` after its checks (may raise ``LinAlgError`` on a numerically singular block)."""
    if n > 8:
        x0 = np.linalg.solve(P, -q)
        return refine_active_set(P, q, lb, ub, x0, max_iter=100 * n).x
    scale = 1.0 + box_scale(lb.tolist(), ub.tolist())
    tol = PRIMAL_RTOL * scale
    best: tuple[float, FloatArray] | None = None
    for combo in itertools.product((0, -1, 1), repeat=n):
        c = np.array(combo)
        if np.any((lb == ub) & (c == 0)):
            continue
        x = np.where(c < 0, lb, np.where(c > 0, ub, 0.0))
        free = c == 0
        if not np.all(np.isfinite(x[~free])):
            continue
        if free.any():
            rhs = -q[free] - P[np.ix_(free, ~free)] @ x[~free]
            # A principal submatrix of a positive-definite P is positive definite: this solve is regular.
            x[free] = np.linalg.solve(P[np.ix_(free, free)], rhs)
        if np.all(x >= lb - tol) and np.all(x <= ub + tol):
            x = np.minimum(np.maximum(x, lb), ub)
            f = float(0.5 * x @ P @ x + q @ x)
            if best is None or f < best[0]:
                best = (f, x)
    if best is None:  # every box with lb <= ub has a feasible candidate (its own active set's)
        raise InfeasibleError("no feasible point found for the box QP")
    return best[1]


# -- N QPs at once: the same method over the rows (rows last) --------------------------------------
