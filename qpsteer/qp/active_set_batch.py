r"""N strictly convex box QPs solved exactly at once: :func:`solve_exact_batch`, :func:`solve_exact_columns`.

The batched form of :mod:`qpsteer.qp.active_set` (its module docstring states the method): numpy
over the rows, the rows last (each entry an (N,) array), a Cholesky factorisation written over the
rows (no ``np.linalg`` call per row), the same rules and tolerances
(:mod:`qpsteer.qp.tolerances`), and any row that does not end in ``4 n + 10`` iterations
enumerated (none in our tests; a safeguard). Each row equals
:func:`~qpsteer.qp.active_set.solve_exact` to round-off times the condition number of the free
block (``tests/qp/test_active_set_batch.py``).
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray
from qpsteer.errors import InfeasibleError, NonFiniteError, ParameterError, ShapeError
from qpsteer.qp.active_set import solve_exact
from qpsteer.qp.problem import BoxQP
from qpsteer.qp.tolerances import PRIMAL_RTOL, SYMMETRY_RTOL, multiplier_tolerance

__all__ = ["ENUMERATE_MAX_N", "BatchBoxResult", "solve_exact_batch", "solve_exact_columns"]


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
