r"""The exact solution of strictly convex box QPs: one at a time, or N at once.

Every function here solves

.. math:: \min_x\; \tfrac12 x^T P x + q^T x \quad \text{s.t.} \quad l \le x \le u

with :math:`P` symmetric positive definite, by one method in two forms side by side:

- **One QP** (plain Python floats: at the n = 4 of a CMG pyramid each numpy call would cost as
  much as its arithmetic). :func:`refine_active_set` is the primal active-set method started from
  a guess (an iterative solver's answer): from the right active set it ends after one small
  Cholesky solve and a KKT check. :func:`solve_exact` is the reference: for n <= 8 it enumerates
  every active set.
- **N QPs at once** (numpy over the rows, the rows last: each entry an (N,) array).
  :func:`solve_exact_batch` and :func:`solve_exact_columns` run the same active-set method on every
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

from qpsteer._validate import FloatArray
from qpsteer.errors import InfeasibleError, NonFiniteError, ParameterError, ShapeError
from qpsteer.qp.problem import BoxQP
from qpsteer.qp.tolerances import NEAR_BOUND, PRIMAL_RTOL, SYMMETRY_RTOL, multiplier_tolerance

__all__ = [
    "ENUMERATE_MAX_N",
    "ActiveSetResult",
    "BatchBoxResult",
    "refine_active_set",
    "refine_unit_box",
    "solve_exact",
    "solve_exact_batch",
    "solve_exact_columns",
]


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


def _floats(v: Any) -> Any:
    """``v`` as (nested) lists of floats: lists pass through, arrays are converted."""
    return v if type(v) is list else np.asarray(v, dtype=float).tolist()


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
    """
    ql, lbl, ubl, x0l = _floats(q), _floats(lb), _floats(ub), _floats(x0)
    cap = 4 * len(ql) + 10 if max_iter is None else max_iter
    sc = box_scale(lbl, ubl) if scale is None else scale
    hint = None if active is None else _floats(active)
    x, act, it, ok = _refine(_floats(P), ql, lbl, ubl, x0l, cap, sc, hint)
    return ActiveSetResult(np.array(x, dtype=float), np.array(act), it, ok)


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

#: Largest n whose rows the fallback enumerates vectorised (3^6 = 729 active sets); above it,
#: :func:`~qpsteer.qp.solve_exact` per row.
ENUMERATE_MAX_N = 6


class BatchBoxResult(NamedTuple):
    """The result of :func:`solve_exact_batch`.

    Attributes:
        x: The minimisers, inside the boxes, shape (N, n).
        active: -1 at the lower bound, +1 at the upper bound, 0 free, shape (N, n).
        iterations: Active-set iterations per row (N,) (each one subsystem solve); the enumerated
            rows count the iterations they took before it plus the :math:`3^n` candidates.
        enumerated: True for the rows solved by enumeration, bool (N,).

    Rows are solved independently: a row's answer does not depend on the other rows.
    """

    x: FloatArray
    active: FloatArray
    iterations: np.ndarray
    enumerated: np.ndarray


def _cholesky_solve_columns(M: FloatArray, b: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """Solve ``M x = b`` for N symmetric positive-definite matrices, by Cholesky written over the rows.

    Args:
        M: Shape (n, n, N): ``M[i, j]`` is entry (i, j) of every matrix.
        b: Shape (n, N).

    Returns:
        ``x`` (n, N) and ``ok`` (N,): False where a pivot was not positive (x is then not meaningful).
    """
    n, N = b.shape
    L = [[np.zeros(0)] * n for _ in range(n)]
    ok = np.ones(N, dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(n):
            d = M[j, j].copy()
            for p in range(j):
                d -= L[j][p] * L[j][p]
            ok &= d > 0.0
            L[j][j] = np.sqrt(np.where(d > 0.0, d, 1.0))
            for i in range(j + 1, n):
                v = M[i, j].copy()
                for p in range(j):
                    v -= L[i][p] * L[j][p]
                L[i][j] = v / L[j][j]
        y = [np.zeros(0)] * n
        for i in range(n):
            v = b[i].copy()
            for p in range(i):
                v -= L[i][p] * y[p]
            y[i] = v / L[i][i]
        x = np.empty((n, N))
        for i in range(n - 1, -1, -1):
            v = y[i].copy()
            for p in range(i + 1, n):
                v -= L[p][i] * x[p]
            x[i] = v / L[i][i]
    return x, ok


def _matvec_columns(P: FloatArray, x: FloatArray) -> FloatArray:
    """``P x`` per row: P (n, n, N), x (n, N) -> (n, N)."""
    out = P[:, 0] * x[0]
    for j in range(1, x.shape[0]):
        out += P[:, j] * x[j]
    return out


def _subspace_minimiser_columns(
    P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, act: FloatArray
) -> tuple[FloatArray, np.ndarray]:
    """The minimiser with the variables ``act != 0`` at their bounds, the others free: (n, N) layout."""
    n = q.shape[0]
    free = act == 0.0
    xb = np.where(act < 0.0, lb, np.where(act > 0.0, ub, 0.0))
    M = np.where(free[:, None, :] & free[None, :, :], P, np.eye(n)[:, :, None])
    rhs = np.where(free, -(q + _matvec_columns(P, xb)), xb)
    x, ok = _cholesky_solve_columns(M, rhs)
    return np.where(free, x, xb), ok


def _tolerances_columns(
    P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Per-row primal (as in :func:`~qpsteer.qp.solve_exact`) and multiplier tolerances (the refinement's)."""
    n = q.shape[0]
    scale = np.maximum(
        np.max(np.where(np.isfinite(lb), np.abs(lb), 0.0), axis=0),
        np.max(np.where(np.isfinite(ub), np.abs(ub), 0.0), axis=0),
    )
    trace = sum(P[i, i] for i in range(n))
    gtol = multiplier_tolerance(trace, scale, np.sqrt(np.sum(q * q, axis=0)))
    return np.asarray(PRIMAL_RTOL * (1.0 + scale)), np.asarray(gtol)


def _enumerate_columns(
    P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, tol: FloatArray
) -> FloatArray:
    """Every active set on every row (:func:`~qpsteer.qp.solve_exact`'s method, vectorised), (n, N)."""
    n, N = q.shape
    best_f = np.full(N, np.inf)
    best_x = np.minimum(np.maximum(np.zeros((n, N)), lb), ub)
    fixed = lb == ub
    for combo in itertools.product((0.0, -1.0, 1.0), repeat=n):
        act = np.broadcast_to(np.array(combo)[:, None], (n, N))
        act = np.where(fixed, -1.0, act)
        bound = np.where(act < 0.0, lb, np.where(act > 0.0, ub, 0.0))
        skip = np.any(fixed & (np.broadcast_to(np.array(combo)[:, None], (n, N)) == 0.0), axis=0)
        skip |= ~np.all(np.isfinite(bound), axis=0)
        with np.errstate(invalid="ignore", over="ignore"):
            x, ok = _subspace_minimiser_columns(P, q, lb, ub, act)
        feasible = ok & ~skip & np.all((x >= lb - tol) & (x <= ub + tol), axis=0)
        x = np.minimum(np.maximum(x, lb), ub)
        with np.errstate(invalid="ignore", over="ignore"):
            f = 0.5 * np.sum(x * _matvec_columns(P, x), axis=0) + np.sum(q * x, axis=0)
        better = feasible & (f < best_f)
        best_f = np.where(better, f, best_f)
        best_x[:, better] = x[:, better]
    return best_x


def _refine_columns(
    P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, act: FloatArray, gtol: FloatArray, cap: int
) -> tuple[FloatArray, FloatArray, np.ndarray, np.ndarray]:
    """The primal active-set method of :func:`~qpsteer.qp.refine_active_set`, over the rows ((n, N) layout).

    From the clipped guess with the bounds of ``act``, each iteration solves the free subsystem;
    a row whose solution leaves the box steps to the first bound it meets and adds it, a row at a
    feasible subspace minimiser releases the bound with the most violated multiplier, or ends.
    Returns ``x``, ``act``, the iterations per row and whether each row ended.
    """
    N = q.shape[1]
    fixed = lb == ub
    x = np.where(act < 0.0, lb, np.where(act > 0.0, ub, np.minimum(np.maximum(0.0, lb), ub)))
    iterations = np.zeros(N, dtype=np.int64)
    done = np.zeros(N, dtype=bool)
    rows = np.arange(N)
    sub = (P, q, lb, ub, x, act, fixed, gtol)
    for _ in range(cap):
        if rows.size == 0:
            break
        Pr, qr, lr, ur, xr, ar, fr, gr = sub
        xs, ok = _subspace_minimiser_columns(Pr, qr, lr, ur, ar)
        if not np.all(ok):
            raise ParameterError(
                f"solve_exact_batch needs positive-definite P: a Cholesky pivot failed in row {rows[~ok][0]}"
            )
        iterations[rows] += 1
        free = ar == 0.0
        low, high = free & (xs < lr), free & (xs > ur)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(low, (lr - xr) / (xs - xr), np.where(high, (ur - xr) / (xs - xr), np.inf))
        blocked = np.any(low | high, axis=0)
        jb = np.argmin(ratio, axis=0)
        cols = np.arange(rows.size)
        alpha = np.maximum(ratio[jb, cols], 0.0)
        stepped = np.minimum(np.maximum(xr + np.where(blocked, alpha, 1.0) * (xs - xr), lr), ur)
        xr = np.where(blocked, stepped, xs)
        b = np.flatnonzero(blocked)
        side = np.where(high[jb[b], b], 1.0, -1.0)
        ar[jb[b], b] = side
        xr[jb[b], b] = np.where(side > 0.0, ur[jb[b], b], lr[jb[b], b])
        g = _matvec_columns(Pr, xr) + qr
        v = np.where((ar != 0.0) & ~fr, ar * g, -np.inf)
        j = np.argmax(v, axis=0)
        release = ~blocked & (v[j, cols] > gr)
        r = np.flatnonzero(release)
        ar[j[r], r] = 0.0
        ended = ~blocked & ~release
        x[:, rows] = xr
        act[:, rows] = ar
        done[rows[ended]] = True
        keep = ~ended
        rows = rows[keep]
        sub = (
            Pr[:, :, keep],
            qr[:, keep],
            lr[:, keep],
            ur[:, keep],
            xr[:, keep],
            ar[:, keep],
            fr[:, keep],
            gr[keep],
        )
    return x, act, iterations, done


def _check(P: ArrayLike, q: ArrayLike, lb: ArrayLike, ub: ArrayLike) -> tuple[FloatArray, ...]:
    """The inputs as float arrays (N, n, n), (N, n), (N, n), (N, n), checked."""
    Pa = np.asarray(P, dtype=float)
    qa = np.asarray(q, dtype=float)
    if qa.ndim != 2 or Pa.shape != (qa.shape[0], qa.shape[1], qa.shape[1]):
        raise ShapeError(f"solve_exact_batch needs P (N, n, n) and q (N, n), got {Pa.shape} and {qa.shape}")
    N, n = qa.shape
    try:
        la = np.broadcast_to(np.asarray(lb, dtype=float), (N, n))
        ua = np.broadcast_to(np.asarray(ub, dtype=float), (N, n))
    except ValueError:
        raise ShapeError(f"lb and ub must have shape (n,) or ({N}, {n}) with n = {n}") from None
    if not (np.all(np.isfinite(Pa)) and np.all(np.isfinite(qa))):
        raise NonFiniteError("solve_exact_batch needs finite P and q")
    if np.any(np.isnan(la)) or np.any(np.isnan(ua)):
        raise NonFiniteError("solve_exact_batch: lb and ub must not be NaN")
    if np.any(la > ua):
        row, i = np.argwhere(la > ua)[0]
        raise InfeasibleError(f"lb > ub in row {row} at index {i}")
    peak = np.max(np.abs(Pa), axis=(1, 2), keepdims=True) if N else Pa
    if not np.all(np.abs(Pa - np.swapaxes(Pa, 1, 2)) <= SYMMETRY_RTOL * peak):
        raise ParameterError("solve_exact_batch needs symmetric P")
    return Pa, qa, la, ua


def solve_exact_batch(
    P: ArrayLike,
    q: ArrayLike,
    lb: ArrayLike,
    ub: ArrayLike,
    active: ArrayLike | None = None,
    max_iter: int | None = None,
) -> BatchBoxResult:
    r"""The minimisers of N box QPs :math:`\min \tfrac12 x^T P_j x + q_j^T x`, :math:`l_j \le x \le u_j`.

    Args:
        P: Symmetric positive-definite Hessians, shape (N, n, n).
        q: Linear terms, shape (N, n).
        lb: Lower bounds, shape (n,) (the same for every row) or (N, n); ``lb == ub`` fixes a variable.
        ub: Upper bounds, shape (n,) or (N, n).
        active: The first guess of the active set, shape (N, n): -1 lower, +1 upper, 0 free (for
            instance the bounds the unconstrained minimiser violates); default all free. A wrong
            guess costs iterations, never the answer.
        max_iter: Active-set iterations before a row is enumerated; default ``4 n + 10``.

    Returns:
        A :class:`BatchBoxResult`; row j's ``x`` equals ``solve_exact(BoxQP(P[j], q[j], lb[j], ub[j]))``.

    Raises:
        ShapeError: Shapes that do not agree.
        NonFiniteError: NaN or inf in P or q, NaN in a bound.
        InfeasibleError: Some ``lb > ub``.
        ParameterError: P not symmetric, or not positive definite on some row (the minimiser
            would not be unique).
    """
    Pa, qa, la, ua = _check(P, q, lb, ub)
    N, n = qa.shape
    Pt = np.ascontiguousarray(Pa.transpose(1, 2, 0))
    qt, lt, ut = (np.ascontiguousarray(v.T) for v in (qa, la, ua))
    act = None if active is None else np.broadcast_to(np.asarray(active, dtype=float), (N, n)).T
    x, iterations, enumerated = solve_exact_columns(Pt, qt, lt, ut, act, max_iter)
    xo = np.ascontiguousarray(x.T)
    active_out = np.where(xo <= la, -1.0, np.where(xo >= ua, 1.0, 0.0))
    return BatchBoxResult(xo, active_out, iterations, enumerated)


def solve_exact_columns(
    P: FloatArray,
    q: FloatArray,
    lb: FloatArray,
    ub: FloatArray,
    active: FloatArray | None = None,
    max_iter: int | None = None,
) -> tuple[FloatArray, np.ndarray, np.ndarray]:
    """:func:`solve_exact_batch` on checked inputs with the rows last: P (n, n, N); q, lb, ub (n, N).

    The layout of the per-row kernels (each entry a contiguous (N,) array), for a caller that builds
    its QPs in it (:mod:`qpsteer.laws.qp.batch`); ``active`` (n, N) or None.

    Returns:
        ``x`` (n, N) inside the boxes, the iterations (N,) and whether each row was enumerated (N,).
    """
    n, N = q.shape
    act = np.zeros((n, N)) if active is None else np.sign(active).astype(float)
    act[((act < 0.0) & ~np.isfinite(lb)) | ((act > 0.0) & ~np.isfinite(ub))] = 0.0  # no infinite bound
    act[lb == ub] = -1.0
    tol, gtol = _tolerances_columns(P, q, lb, ub)
    cap = 4 * n + 10 if max_iter is None else int(max_iter)
    x, _, iterations, done = _refine_columns(P, q, lb, ub, act, gtol, cap)
    rows = np.flatnonzero(~done)
    if rows.size:
        if n <= ENUMERATE_MAX_N:
            x[:, rows] = _enumerate_columns(P[:, :, rows], q[:, rows], lb[:, rows], ub[:, rows], tol[rows])
        else:
            for r in rows:
                qp = BoxQP(P[:, :, r].copy(), q[:, r].copy(), lb[:, r].copy(), ub[:, r].copy())
                x[:, r] = solve_exact(qp)
        iterations[rows] += 3**n
    return np.minimum(np.maximum(x, lb), ub), iterations, ~done
