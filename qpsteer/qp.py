r"""Per-step QP steering: the SR inverse as a weighted least-squares QP with box gimbal-rate limits.

Each control step solves

.. math::
    \min_x\; \tfrac12 (J x - \dot h)^T W (J x - \dot h) + \tfrac12 (x - x_{ref})^T K (x - x_{ref})
    \quad \text{s.t.} \quad l \le x \le u

for the gimbal rates :math:`x = \dot\theta` (rad/s), with

- :math:`J` the array Jacobian at the current gimbal angles (3 x n, N m s / rad);
- :math:`W` a symmetric positive-definite torque-error weight (default :math:`I`);
- :math:`K = (k + \varepsilon) I` with :math:`k` the paper's SR schedule (:func:`~qpsteer.laws.sr_gain`)
  and :math:`\varepsilon` = :data:`K_FLOOR` = 1e-8 a floor that keeps the QP strictly convex when
  :math:`k = 0` (its Hessian :math:`J^T W J + K` has the eigenvalue :math:`k + \varepsilon` along
  the null space of :math:`J`);
- :math:`x_{ref}` the null-motion preference: zero, or :math:`\lambda n / m` from
  :class:`~qpsteer.laws.NondirectionalNull`;
- :math:`l, u` the rate box: :math:`\pm` ``rate_limit`` (2 rad/s by default, per-gimbal values
  allowed), intersected with optional explicit ``bounds``, with :math:`l = u = 0` for ``locked``
  gimbals, and with :math:`|x - x_{prev}| \le a\,\Delta t` when ``accel_limit`` :math:`a` is set.

As a QP in the standard form :math:`\tfrac12 x^T P x + q^T x`:

.. math::
    P = J^T W J + (k + \varepsilon) I, \qquad q = -J^T W \dot h - (k + \varepsilon)\, x_{ref}.

**Box inactive.** The optimum is :math:`x = (J^T W J + cI)^{-1}(J^T W \dot h + c\,x_{ref})` with
:math:`c = k + \varepsilon`. Since :math:`J x_{ref} = 0`, for :math:`W = I` this is exactly
:math:`J^T (J J^T + c I)^{-1} \dot h + x_{ref}`: the closed-form SR (plus null motion) law with
:math:`k` replaced by :math:`k + \varepsilon`. The floor moves the rates by about
:math:`\varepsilon / (\sigma_{min}^2 + k)` relative; where the schedule gives :math:`k = 0`
(:math:`m > m_{CR} = 1`) the pyramid has :math:`\sigma_{min}^2 > 0.3`, so 1e-8 costs < 4e-8
relative. A smaller floor buys nothing: the null component of the solution is
:math:`(\text{null part of } q) / c`, and the rounding error of forming :math:`q` (about
1e-16 :math:`|\dot h|`) divided by :math:`c` is 1e-8 rad/s at :math:`c` = 1e-8 but 1e-4 at 1e-12.

**Box active.** The array delivers the torque closest (in :math:`W`) to the request that the box
allows, and :attr:`Step.torque_error <qpsteer.laws.Step.torque_error>` says how far it fell short.

**Accuracy: "solved" is not the answer.** Along the null direction of :math:`J` the QP's curvature
is only :math:`c = k + \varepsilon` (1e-8 when :math:`k = 0`), so any solver that stops on a
residual tolerance :math:`\epsilon` can be off by :math:`\epsilon / c` there: OSQP reported
``solved`` at ``eps_abs = eps_rel = 1e-8`` (and with polishing) yet its rates were off by up to
2 rad/s on random states with :math:`k = 0`. OSQP's polishing does not help: it is skipped when no
bound is active and its regularised refinement converges at rate :math:`\delta / (\delta + c)`.
So after every iterative solver the law runs an **exact active-set refinement**
(:func:`refine_active_set`): a primal active-set method for the box QP started from the solver's
answer clipped onto the box; it usually ends after one 4 x 4 solve and a KKT check. The solver
supplies the active set and the law verifies it. ``refine=False`` turns it off (raw solver output).
The exact active-set backends (``"daqp"``, ``"quadprog"``) are not refined by default.

**Fallback.** Whatever the solver does, the rates are finite and inside the box. If the solver
does not report success, raises, returns non-finite values or leaves the box by more than
:data:`BOX_SLACK` (relative), the law uses the closed-form SR solution plus the null preference,
scaled uniformly into the box (direction-preserving, when 0 is inside the box; otherwise clipped),
and sets ``Step.fallback = True``; :attr:`Trajectory.fallbacks <qpsteer.Trajectory.fallbacks>`
counts them. A solver answer that passes the check is clipped onto the box, so the rates never
leave it.

Solvers (``solver=``): ``"osqp"`` keeps one persistent :class:`osqp.OSQP` workspace per law instance
(set up once with a fixed dense upper-triangular sparsity pattern for :math:`P` and :math:`A = I`,
then ``update(Px=, q=, l=, u=)`` and a warm-started solve every step; the solve calls the 1.x
binding object ``OSQP._solver`` directly, because ``OSQP.solve()`` copies its info struct into a
``SimpleNamespace`` at a cost of about 10 us, more than the ADMM iterations). Any other name is a
`qpsolvers <https://qpsolvers.github.io/qpsolvers/>`_ backend: ``"proxqp"``, ``"piqp"``,
``"clarabel"``, ``"highs"`` through :func:`qpsolvers.solve_problem`; ``"daqp"`` and ``"quadprog"``
called directly (qpsolvers' per-call checks cost 7-8 us, twice DAQP's own solve at n = 4), with
``"qpsolvers:daqp"``, ``"qpsolvers:quadprog"`` and ``"qpsolvers:osqp"`` (OSQP through qpsolvers'
one-shot call, which builds a new workspace every step) going through qpsolvers. See
:func:`available_solvers`; the per-step costs are in the README (Per-step QP steering).
"""

from __future__ import annotations

import importlib.util
import inspect
import itertools
import math
import time
from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector
from qpsteer.array import CMGArray
from qpsteer.errors import (
    InfeasibleError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    SolverUnavailableError,
    UnknownKeywordError,
    UnknownNameError,
)
from qpsteer.laws.base import (
    Geometry,
    NullMotion,
    SteeringLaw,
    Step,
    check_null,
    check_positive,
    finish_step,
    sr_gain,
)
from qpsteer.laws.null import NondirectionalNull
from qpsteer.laws.sr import check_sr_schedule

__all__ = [
    "BOX_SLACK",
    "K_FLOOR",
    "OSQP_DEFAULTS",
    "QPSteering",
    "available_solvers",
    "make_qp_sr",
    "make_qp_sr_null",
    "refine_active_set",
    "solve_exact",
]

#: The floor :math:`\varepsilon` in :math:`K = (k + \varepsilon) I` (see the module docstring).
K_FLOOR = 1e-8

#: A solver answer outside the box by more than ``BOX_SLACK * (1 + max |bound|)`` is a failure.
BOX_SLACK = 1e-6

#: Settings of the persistent OSQP workspace. eps 1e-8 makes OSQP's active set right on nearly every
#: step, so the exact refinement ends after one solve. ``check_dualgap`` is off: OSQP 1.x's
#: duality-gap test doubles the iterations at this eps (median 50 instead of 25 on the x_axis
#: maneuver) and the refinement checks optimality exactly anyway. OSQP's own polishing is off: the
#: refinement supersedes it, and it prints to the C stdout even with ``verbose=False``.
OSQP_DEFAULTS: dict[str, Any] = {
    "eps_abs": 1e-8,
    "eps_rel": 1e-8,
    "check_dualgap": False,
    "max_iter": 10000,
    "polishing": False,
    "warm_starting": True,
    "verbose": False,
}

#: Default settings per backend (merged under the user's settings). proxqp's qpsolvers default
#: ``eps_abs = 1e-5`` leaves the box by 5e-6 rad/s, so it is tightened.
_BACKEND_DEFAULTS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-8, "eps_rel": 1e-8, "check_dualgap": False, "max_iter": 10000, "polishing": False},
    "highs": {"output_flag": False},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
}

#: Exact active-set backends: not refined by default, and called directly (without qpsolvers'
#: per-call problem checks and conversions, which cost more than the solve at n = 4) under their
#: plain names; ``"qpsolvers:daqp"`` and ``"qpsolvers:quadprog"`` go through qpsolvers.
_DIRECT = ("daqp", "quadprog")

#: Solver names qpsolvers knows (whether or not the package is installed here).
_QPSOLVERS_KNOWN = (
    "clarabel", "cvxopt", "daqp", "ecos", "gurobi", "highs", "hpipm", "jaxopt_osqp", "kvxopt", "mosek",
    "osqp", "piqp", "proxqp", "qpalm", "qpax", "qpoases", "qpswift", "quadprog", "scs", "sip",
)  # fmt: skip


def _qpsolvers_installed() -> list[str]:
    import qpsolvers

    return sorted(qpsolvers.available_solvers)


def available_solvers() -> list[str]:
    """The ``solver=`` names usable here.

    ``"osqp"`` (persistent workspace), the installed qpsolvers backends under their plain names
    (``"daqp"`` and ``"quadprog"`` called directly), then ``"qpsolvers:NAME"`` for the backends that
    also have a direct path (OSQP through qpsolvers' one-shot call, DAQP, quadprog).
    """
    backends = _qpsolvers_installed()
    names = ["osqp"] if importlib.util.find_spec("osqp") is not None else []
    names += [b for b in backends if b != "osqp"]
    names += [f"qpsolvers:{b}" for b in ("daqp", "osqp", "quadprog") if b in backends]
    return names


def _resolve_solver(solver: str) -> tuple[str, str]:
    """``(kind, backend)``; kind is ``"osqp"``, ``"daqp"``, ``"quadprog"`` (direct) or ``"qpsolvers"``."""
    installed = available_solvers()
    if not isinstance(solver, str):
        raise UnknownNameError(f"solver must be a name, got {solver!r}; installed: {', '.join(installed)}")
    via = solver.startswith("qpsolvers:")
    backend = solver.split(":", 1)[1] if via else solver
    if backend not in _QPSOLVERS_KNOWN:
        raise UnknownNameError(f"unknown QP solver {solver!r}; installed: {', '.join(installed)}")
    if backend not in _qpsolvers_installed():
        raise SolverUnavailableError(
            f"QP solver {solver!r} is not installed (pip install 'qpsteer[{backend}]'); "
            f"installed: {', '.join(installed)}"
        )
    if not via and (backend == "osqp" or backend in _DIRECT):
        return backend, backend
    return "qpsolvers", backend


def _valid_settings(backend: str) -> list[str] | None:
    """The setting names a solver accepts, or None when they cannot be listed (accept any)."""
    try:
        if backend == "osqp":
            import osqp

            names = [k for k in osqp.OSQP().ext.OSQPSettings.__dict__ if not k.startswith("_")]
            return sorted({*names, "rho", "solver_type", "cg_preconditioner"})
        if backend == "daqp":
            import daqp

            skip = {"H", "f", "A", "bupper", "blower", "sense", "primal_start", "dual_start"}
            return sorted(p for p in inspect.signature(daqp.solve).parameters if p not in skip)
        if backend == "quadprog":
            return []
        if backend == "proxqp":
            import proxsuite

            qp = proxsuite.proxqp.dense.QP(1, 0, 0, True)
            return sorted([a for a in dir(qp.settings) if not a.startswith("_")] + ["backend"])
        if backend == "piqp":
            import piqp

            return sorted(
                [a for a in dir(piqp.DenseSolver().settings) if not a.startswith("_")] + ["backend"]
            )
        if backend == "clarabel":
            import clarabel

            return sorted(a for a in dir(clarabel.DefaultSettings()) if not a.startswith("_"))
        if backend == "highs":
            import highspy

            return sorted(a for a in dir(highspy.HighsOptions()) if not a.startswith("_"))
    except (ImportError, AttributeError, TypeError, ValueError):  # pragma: no cover - odd installs
        return None
    return None


_DAQP_STATUS = {
    1: "solved",
    2: "soft-optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "initial point overdetermined",
}


def _solution_info(sol: Any) -> tuple[str, int]:
    """The backend's own status string and iteration count from a qpsolvers Solution, if it has them."""
    extras = getattr(sol, "extras", None) or {}
    info = extras.get("info")
    status = getattr(info, "status", None) if info is not None else extras.get("status")
    iters: Any = getattr(info, "iter", 0) if info is not None else extras.get("iterations", 0)
    try:
        n_iter = int(np.ravel(iters)[0]) if np.size(iters) else 0
    except (TypeError, ValueError):
        n_iter = 0
    if status is None:
        text = "solved" if sol.found else "failed"
    else:
        text = str(status).rsplit(".", 1)[-1]
    return text, n_iter


def _box_vector(value: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1:
        raise ShapeError(
            f"{name} must be a scalar or a vector of one value per gimbal, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _positive_vector(value: ArrayLike, name: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a number or a vector of numbers, got {value!r}") from exc
    if arr.ndim > 1:
        raise ShapeError(
            f"{name} must be a scalar or a vector of one value per gimbal, got shape {arr.shape}"
        )
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ParameterError(f"{name} must be finite and > 0 (rad/s), got {arr.tolist()}")
    return arr


def _per_gimbal(arr: FloatArray, n: int, name: str) -> FloatArray:
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ShapeError(
            f"{name} must be a scalar or have shape ({n},) for an array of {n} CMGs, got {arr.shape}"
        )
    return arr.astype(float, copy=True)


def _weight_matrix(weights: ArrayLike | None) -> FloatArray | None:
    if weights is None:
        return None
    try:
        w = np.asarray(weights, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"weights must be a scalar, (3,) or (3, 3) array, got {weights!r}") from exc
    if not np.all(np.isfinite(w)):
        raise NonFiniteError(f"weights must be finite, got {w.tolist()}")
    if w.ndim == 0:
        w = np.full(3, float(w))
    if w.shape == (3,):
        if np.any(w <= 0):
            raise ParameterError(f"weights must be > 0, got {w.tolist()}")
        return np.diag(w)
    if w.shape != (3, 3):
        raise ShapeError(f"weights must be a scalar, shape (3,) or (3, 3), got shape {w.shape}")
    if not np.allclose(w, w.T, rtol=1e-12, atol=1e-12):
        raise ParameterError("weights must be a symmetric matrix")
    try:
        np.linalg.cholesky(w)
    except np.linalg.LinAlgError:
        raise ParameterError("weights must be positive definite") from None
    return 0.5 * (w + w.T)


def _cholesky_solve(A: list[list[float]], b: list[float]) -> list[float] | None:
    """Solve ``A x = b`` for a small symmetric positive-definite A by Cholesky, or None if not SPD."""
    k = len(b)
    L = [[0.0] * k for _ in range(k)]
    for i in range(k):
        Li = L[i]
        for j in range(i + 1):
            Lj = L[j]
            v = A[i][j] - sum([Li[p] * Lj[p] for p in range(j)])
            if i == j:
                if not v > 0.0:
                    return None
                Li[i] = math.sqrt(v)
            else:
                Li[j] = v / Lj[j]
    y = [0.0] * k
    for i in range(k):
        y[i] = (b[i] - sum([L[i][p] * y[p] for p in range(i)])) / L[i][i]
    x = [0.0] * k
    for i in range(k - 1, -1, -1):
        x[i] = (y[i] - sum([L[p][i] * x[p] for p in range(i + 1, k)])) / L[i][i]
    return x


def _refine(
    P: list[list[float]],
    q: list[float],
    lb: list[float],
    ub: list[float],
    x0: list[float],
    cap: int,
    scale: float,
) -> tuple[list[float], list[float], int, bool]:
    """The active-set method of :func:`refine_active_set` on plain lists; ``scale`` bounds ``|lb|, |ub|``.

    Written in plain floats for the small n of CMG arrays, where each numpy call would cost as much
    as its arithmetic: the common path (the guess has the right active set) is one Cholesky solve of
    the free subsystem and one multiplier check.
    """
    n = len(q)
    rng = range(n)
    near = 1e-7 * (1.0 + scale)
    x = [min(max(v, lo), hi) for v, lo, hi in zip(x0, lb, ub)]
    fixed = [lo == hi for lo, hi in zip(lb, ub)]
    act = [0.0] * n
    for i in rng:
        if x[i] <= lb[i] + near or fixed[i]:
            act[i] = -1.0
        elif x[i] >= ub[i] - near:
            act[i] = 1.0
    # Multipliers below this count as zero (|P_ij| <= trace P for positive-definite P).
    gtol = 1e-12 * (sum([P[i][i] for i in rng]) * (1.0 + 2.0 * scale) + math.sqrt(sum([v * v for v in q])))
    for it in range(1, cap + 1):
        free = [i for i in rng if act[i] == 0.0]
        xb = [0.0 if a == 0.0 else (lo if a < 0.0 else hi) for a, lo, hi in zip(act, lb, ub)]
        if free:
            rhs = [-(q[i] + sum([pij * v for pij, v in zip(P[i], xb)])) for i in free]
            sol = _cholesky_solve([[P[i][j] for j in free] for i in free], rhs)
            if sol is None:
                return [min(max(v, lo), hi) for v, lo, hi in zip(x, lb, ub)], act, it, False
            xs = xb
            for i, v in zip(free, sol):
                xs[i] = v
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
        # KKT: at the lower bound the gradient must be >= 0, at the upper bound <= 0.
        j, worst = -1, gtol
        for i in rng:
            if act[i] != 0.0 and not fixed[i]:
                v = act[i] * (sum([pij * xv for pij, xv in zip(P[i], x)]) + q[i])
                if v > worst:
                    j, worst = i, v
        if j < 0:
            return x, act, it, True
        act[j] = 0.0
    return [min(max(v, lo), hi) for v, lo, hi in zip(x, lb, ub)], act, cap, False


def refine_active_set(
    P: ArrayLike,
    q: ArrayLike,
    lb: ArrayLike,
    ub: ArrayLike,
    x0: ArrayLike,
    max_iter: int | None = None,
) -> tuple[FloatArray, FloatArray, int, bool]:
    r"""Exact solution of :math:`\min \tfrac12 x^T P x + q^T x` s.t. :math:`l \le x \le u` from a guess.

    A primal active-set method for a strictly convex box QP. The guess is clipped onto the box and
    the bounds it touches (within 1e-7 relative) form the first working set; each iteration solves
    the equality-constrained subproblem on the free variables exactly (Cholesky), then either steps
    to the first blocking bound (adding it) or, at a feasible subspace minimiser, releases the bound
    with the most violated multiplier, until the KKT conditions hold (multipliers to 1e-12
    relative). From the active set of an iterative solver it ends after one solve (about 10 us
    for n = 4).

    Args:
        P: Positive-definite Hessian, shape (n, n).
        q: Linear term, shape (n,).
        lb: Lower bounds, shape (n,), ``lb <= ub`` (``lb == ub`` fixes a variable).
        ub: Upper bounds, shape (n,).
        x0: The starting guess, shape (n,) (need not be feasible).
        max_iter: Iteration cap; default ``4 n + 10``.

    Returns:
        ``(x, active, iterations, converged)``: the solution inside the box; ``active`` with -1 at
        the lower bound, +1 at the upper bound, 0 free; the iterations used; whether the KKT
        conditions were met (if not, ``x`` is the last feasible iterate).
    """
    Pa = np.asarray(P, dtype=float)
    qa = np.asarray(q, dtype=float)
    cap = 4 * qa.shape[0] + 10 if max_iter is None else max_iter
    lba, uba = np.asarray(lb, dtype=float), np.asarray(ub, dtype=float)
    scale = max(float(np.max(np.abs(lba))), float(np.max(np.abs(uba))))
    x, act, it, ok = _refine(
        Pa.tolist(), qa.tolist(), lba.tolist(), uba.tolist(), np.asarray(x0, dtype=float).tolist(), cap, scale
    )
    return np.array(x), np.array(act), it, ok


def solve_exact(problem: Any) -> FloatArray:
    r"""The exact solution of a box-constrained strictly convex QP, for reference and tests.

    For ``n <= 8`` variables by enumeration of the active sets: every assignment of each variable
    to free, lower or upper bound is solved exactly on the free variables, and the feasible
    candidate with the lowest objective is the optimum (the optimum's own active set is among the
    candidates and every feasible point costs at least the optimum). Larger problems use
    :func:`refine_active_set` from the unconstrained minimiser.

    Args:
        problem: A :class:`qpsolvers.Problem` with ``P``, ``q``, ``lb``, ``ub`` (no G, h, A, b),
            as returned by :meth:`QPSteering.problem`.

    Returns:
        The minimiser, shape (n,), inside the box.

    Raises:
        ParameterError: The problem has general constraints or no bounds.
        InfeasibleError: Some ``lb > ub``.
    """
    P = np.asarray(problem.P.toarray() if hasattr(problem.P, "toarray") else problem.P, dtype=float)
    q = np.asarray(problem.q, dtype=float)
    if problem.G is not None or problem.A is not None or problem.lb is None or problem.ub is None:
        raise ParameterError("solve_exact handles box-constrained problems only (lb, ub; no G/h/A/b)")
    lb = np.asarray(problem.lb, dtype=float)
    ub = np.asarray(problem.ub, dtype=float)
    if np.any(lb > ub):
        raise InfeasibleError(f"lb > ub at index {int(np.flatnonzero(lb > ub)[0])}")
    n = q.shape[0]
    if n > 8:
        x0 = np.linalg.solve(P, -q)
        return refine_active_set(P, q, lb, ub, x0, max_iter=100 * n)[0]
    scale = 1.0 + float(np.max(np.abs(lb))) + float(np.max(np.abs(ub)))
    tol = 1e-10 * scale
    best: tuple[float, FloatArray] | None = None
    for combo in itertools.product((0, -1, 1), repeat=n):
        c = np.array(combo)
        if np.any((lb == ub) & (c == 0)):
            continue
        x = np.where(c < 0, lb, np.where(c > 0, ub, 0.0))
        free = c == 0
        if free.any():
            rhs = -q[free] - P[np.ix_(free, ~free)] @ x[~free]
            x[free] = np.linalg.solve(P[np.ix_(free, free)], rhs)
        if np.all(x >= lb - tol) and np.all(x <= ub + tol):
            x = np.minimum(np.maximum(x, lb), ub)
            f = float(0.5 * x @ P @ x + q @ x)
            if best is None or f < best[0]:
                best = (f, x)
    assert best is not None  # the all-bounds vertex (or a fixed point) is always feasible
    return best[1]


class QPSteering(SteeringLaw):
    r"""SR steering as a per-step weighted least-squares QP with box gimbal-rate limits.

    See the module docstring for the formulation, accuracy and fallback.

    Args:
        rate_limit: Gimbal-rate limit, rad/s, > 0: a scalar or one value per gimbal.
        k0, k_max, m_cr: The paper's SR schedule for k (:func:`~qpsteer.laws.sr_gain`).
        null: Null-motion preference :math:`x_{ref}`, e.g. ``NondirectionalNull()``; None for zero.
        solver: ``"osqp"`` (persistent workspace, default), a qpsolvers backend name (``"daqp"``,
            ``"quadprog"``, ``"proxqp"``, ``"piqp"``, ``"clarabel"``, ``"highs"``) or
            ``"qpsolvers:osqp"``; see :func:`available_solvers`.
        weights: Torque-error weight W: None (identity), a scalar, a (3,) diagonal or an SPD (3, 3).
        accel_limit: Gimbal acceleration limit a, rad/s^2 (scalar or per gimbal): adds
            :math:`|x - x_{prev}| \le a\,dt` with :math:`x_{prev}` the previous step's rates. It is
            meant for sampled (zero-order-hold) control; :meth:`reset` forgets :math:`x_{prev}`.
        dt: Control interval for ``accel_limit``, s.
        bounds: Explicit ``(lower, upper)`` rate bounds, rad/s (scalars or per gimbal), intersected
            with ``+-rate_limit``.
        locked: Indices of locked gimbals (their rates are held at 0: ``lb = ub = 0``).
        refine: Run the exact active-set refinement (:func:`refine_active_set`) on the solver's
            answer; default (None) on for iterative solvers, off for ``"daqp"`` and ``"quadprog"``.
        **solver_settings: Passed to the solver (OSQP setting names for ``"osqp"``, e.g.
            ``max_iter=1``), over :data:`OSQP_DEFAULTS` or the backend defaults.

    Raises:
        ParameterError: A non-positive or non-finite ``rate_limit``, ``accel_limit``, ``dt``, a bad
            SR schedule, weights, ``null`` or ``locked`` entry.
        InfeasibleError: ``lower > upper`` for some gimbal (after intersecting with the limit).
        ShapeError: Per-gimbal values of mismatched lengths, bad ``weights`` shape.
        UnknownNameError: An unknown solver (the message lists the installed ones).
        SolverUnavailableError: A known qpsolvers backend that is not installed.
        UnknownKeywordError: A solver setting the solver does not take (the message lists them).
    """

    exact = False

    def __init__(
        self,
        rate_limit: ArrayLike = 2.0,
        k0: float = 0.1,
        k_max: float = 0.2,
        m_cr: float = 1.0,
        null: NullMotion | None = None,
        solver: str = "osqp",
        weights: ArrayLike | None = None,
        accel_limit: ArrayLike | None = None,
        *,
        dt: float = 0.01,
        bounds: tuple[ArrayLike, ArrayLike] | None = None,
        locked: Iterable[int] = (),
        refine: bool | None = None,
        **solver_settings: Any,
    ) -> None:
        self.rate_limit = _positive_vector(rate_limit, "rate_limit")
        self.k0, self.k_max, self.m_cr = check_sr_schedule(k0, k_max, m_cr)
        self.null = check_null(null)
        self.weights = _weight_matrix(weights)
        self.accel_limit = None if accel_limit is None else _positive_vector(accel_limit, "accel_limit")
        self.dt = check_positive(dt, "dt")
        if bounds is None:
            self.bounds: tuple[FloatArray, FloatArray] | None = None
        else:
            try:
                lo, hi = bounds
            except (TypeError, ValueError):
                raise ParameterError(f"bounds must be a pair (lower, upper), got {bounds!r}") from None
            lo_a, hi_a = _box_vector(lo, "bounds[0]"), _box_vector(hi, "bounds[1]")
            if lo_a.ndim and hi_a.ndim and lo_a.shape != hi_a.shape:
                raise ShapeError(f"bounds: lower has shape {lo_a.shape}, upper {hi_a.shape}")
            self.bounds = (lo_a, hi_a)
        try:
            self.locked = tuple(sorted({int(i) for i in locked}))
        except (TypeError, ValueError):
            raise ParameterError(f"locked must be gimbal indices, got {locked!r}") from None
        if any(i < 0 for i in self.locked):
            raise ParameterError(f"locked gimbal indices must be >= 0, got {list(self.locked)}")
        self.solver = solver
        self._kind, self._backend = _resolve_solver(solver)
        if solver_settings:
            valid = _valid_settings(self._backend)
            bad = sorted(set(solver_settings) - set(valid)) if valid is not None else []
            if bad:
                raise UnknownKeywordError(
                    f"solver {solver!r} got unknown setting(s) {', '.join(bad)}; "
                    f"valid: {', '.join(valid or [])}; law parameters: dt, bounds, locked, refine"
                )
        self.solver_settings = dict(solver_settings)
        if self._kind == "osqp":
            self._settings = {**OSQP_DEFAULTS, **solver_settings}
        else:
            self._settings = {**_BACKEND_DEFAULTS.get(self._backend, {}), **solver_settings}
        import qpsolvers.solvers

        self._sparse = self._kind == "qpsolvers" and self._backend not in qpsolvers.solvers.dense_solvers
        # qpsolvers warns when a backend cannot use initvals; pass them only to those that do.
        self._warm = self._backend in ("osqp", "proxqp", "daqp", "piqp")
        self.refine = (self._backend not in _DIRECT) if refine is None else bool(refine)
        self.name = "qp-sr" if null is None else "qp-sr+null"
        self._n = -1
        self._x_prev: FloatArray | None = None
        self._ws: Any = None
        self._accel: FloatArray | None = None
        self._slack = BOX_SLACK
        self._active_tol = 1e-9
        # Static box (rate limit, bounds, locks), for the array size in use.
        self._lb0 = np.zeros(0)
        self._ub0 = np.zeros(0)
        self.reset()
        # Fail early on an infeasible box when its size is known from the arguments.
        sizes = {a.shape[0] for a in self._sized_args() if a.ndim}
        if len(sizes) > 1:
            raise ShapeError(f"per-gimbal parameters have different lengths {sorted(sizes)}")
        if sizes:
            self._static_box(sizes.pop())
        elif self.bounds is not None:
            self._static_box(max(self.locked, default=0) + 1)

    # -- set-up -------------------------------------------------------------------------------

    def _sized_args(self) -> list[FloatArray]:
        args = [self.rate_limit]
        if self.accel_limit is not None:
            args.append(self.accel_limit)
        if self.bounds is not None:
            args.extend(self.bounds)
        return args

    def _static_box(self, n: int) -> tuple[FloatArray, FloatArray]:
        """The box without the acceleration limit, for n gimbals (cached)."""
        if n == self._n:
            return self._lb0, self._ub0
        r = _per_gimbal(self.rate_limit, n, "rate_limit")
        lb, ub = -r, r.copy()
        if self.bounds is not None:
            lb = np.maximum(lb, _per_gimbal(self.bounds[0], n, "bounds[0]"))
            ub = np.minimum(ub, _per_gimbal(self.bounds[1], n, "bounds[1]"))
        if self.locked:
            if self.locked[-1] >= n:
                raise ParameterError(f"locked gimbal index {self.locked[-1]} out of range for {n} CMGs")
            idx = list(self.locked)
            lb[idx] = 0.0
            ub[idx] = 0.0
        if np.any(lb > ub):
            i = int(np.flatnonzero(lb > ub)[0])
            raise InfeasibleError(
                f"empty rate box for gimbal {i}: lower bound {lb[i]:g} > upper bound {ub[i]:g} rad/s "
                f"(bounds intersected with +-rate_limit)"
            )
        self._accel = (
            None if self.accel_limit is None else _per_gimbal(self.accel_limit, n, "accel_limit") * self.dt
        )
        self._lb0, self._ub0, self._n = lb, ub, n
        self._scale = float(np.max(np.abs(np.concatenate([lb, ub]))))
        self._slack = BOX_SLACK * (1.0 + self._scale)
        self._active_tol = 1e-9 * (1.0 + self._scale)
        # Upper-triangle CSC pattern of a dense n x n P: column j holds rows 0..j.
        cols = [j for j in range(n) for _ in range(j + 1)]
        rows = [i for j in range(n) for i in range(j + 1)]
        self._tri = (np.array(rows), np.array(cols))
        self._indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
        self._ws = None
        self._A0 = np.zeros((0, n))
        self._sense = np.zeros(n, dtype=np.intc)
        self._C = np.hstack((np.eye(n), -np.eye(n)))
        return lb, ub

    def reset(self) -> None:
        """Forget the previous rates (acceleration limit) and the solver's warm-start state."""
        self._x_prev = None
        self._ws = None

    def gain(self, m: float) -> float:
        """The SR weighting factor k for singularity measure m."""
        return sr_gain(m, self.k0, self.k_max, self.m_cr)

    # -- the problem --------------------------------------------------------------------------

    def _box(self, n: int) -> tuple[FloatArray, FloatArray]:
        lb, ub = self._static_box(n)
        if self._accel is not None and self._x_prev is not None:
            lb = np.maximum(lb, self._x_prev - self._accel)
            ub = np.minimum(ub, self._x_prev + self._accel)
        return lb, ub

    def _pose(
        self, geo: Geometry, hdot: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, float, float, FloatArray]:
        """``(J, P, q, lb, ub, k, lam, x_ref)`` for the state in ``geo``."""
        n = geo.n
        k = sr_gain(geo.m, self.k0, self.k_max, self.m_cr)
        c = k + K_FLOOR
        J = np.array(geo.rows)
        if self.null is None:
            xr_list, lam = [0.0] * n, 0.0
        else:
            xr_list, lam = self.null.compute(geo)
        if self.weights is None:
            P = J.T @ J
            # q = -J^T hdot - c x_ref, in plain floats (three numpy calls would cost more).
            r0, r1, r2 = geo.rows
            h0, h1, h2 = hdot.tolist()
            q = np.array([-(a * h0 + b * h1 + d * h2) - c * x for a, b, d, x in zip(r0, r1, r2, xr_list)])
        else:
            WJ = self.weights @ J
            P = J.T @ WJ
            q = -(WJ.T @ hdot) - c * np.array(xr_list)
        P.flat[:: n + 1] += c
        xr = np.array(xr_list)
        lb, ub = self._box(n)
        return J, P, q, lb, ub, k, lam, xr

    def problem(self, array: CMGArray, theta: ArrayLike, hdot: ArrayLike) -> Any:
        """The QP this law poses at ``theta`` for request ``hdot``, as a :class:`qpsolvers.Problem`.

        ``P`` (dense, n x n), ``q``, ``lb``, ``ub``; no general constraints. With ``accel_limit``
        the box depends on the previous step's rates (the law's current state).

        Raises:
            ShapeError, NonFiniteError: Bad ``theta`` or ``hdot``.
        """
        import qpsolvers

        th = as_vector(theta, array.n, "theta", " rad")
        hd = as_vector(hdot, 3, "hdot", " N m")
        _, P, q, lb, ub, *_ = self._pose(Geometry(array, th), hd)
        return qpsolvers.Problem(P, q, lb=lb.copy(), ub=ub.copy())

    # -- solvers ------------------------------------------------------------------------------

    def _osqp_setup(self, n: int) -> Any:
        import osqp
        from scipy import sparse

        # A positive-definite placeholder with every upper-triangle entry stored (scipy would drop
        # explicit zeros of the real P); the real values come with the first update(Px=...).
        data = np.where(self._tri[0] == self._tri[1], float(n), 0.5)
        P0 = sparse.csc_matrix((data, self._tri[0], self._indptr), shape=(n, n))
        A = sparse.identity(n, format="csc")
        ws = osqp.OSQP()
        ws.setup(P0, np.zeros(n), A, self._lb0.copy(), self._ub0.copy(), **self._settings)
        self._solved = osqp.SolverStatus.OSQP_SOLVED
        return ws

    def _solve(
        self, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> tuple[Any, str, int, bool]:
        """``(x or None, status, iterations, success)`` from the configured solver."""
        kind = self._kind
        if kind == "osqp":
            ws = self._ws
            if ws is None:
                ws = self._ws = self._osqp_setup(q.shape[0])
            ws.update(Px=P[self._tri], q=q, l=lb, u=ub)
            core = getattr(ws, "_solver", None)
            if core is None:  # pragma: no cover - a future osqp without the 1.x binding object
                res = ws.solve(raise_error=False)
                info = res.info
                return res.x, info.status, info.iter, info.status_val == self._solved
            # osqp 1.x's OSQP.solve() wraps this call and then copies some 30 info fields into a
            # SimpleNamespace, which costs more than the ADMM iterations at n = 4.
            core.solve()
            info = core.info
            return core.solution.x, info.status, info.iter, info.status_val == self._solved
        if kind == "daqp":
            import daqp

            x, _, flag, info = daqp.solve(
                P, q, self._A0, ub, lb, self._sense, primal_start=self._x_prev, **self._settings
            )
            return x, _DAQP_STATUS.get(flag, f"exitflag {flag}"), int(info.get("iterations", 0)), flag > 0
        if kind == "quadprog":
            import quadprog

            out = quadprog.solve_qp(P, -q, self._C, np.concatenate((lb, -ub)), 0, **self._settings)
            return out[0], "solved", int(out[3][0]), True
        import qpsolvers

        if self._sparse:
            from scipy import sparse

            prob = qpsolvers.Problem(sparse.csc_matrix(P), q, lb=lb, ub=ub)
        else:
            prob = qpsolvers.Problem(P, q, lb=lb, ub=ub)
        init = self._x_prev if self._warm else None
        sol = qpsolvers.solve_problem(prob, solver=self._backend, initvals=init, **self._settings)
        status, iters = _solution_info(sol)
        return (sol.x if sol.found else None), status, iters, bool(sol.found)

    # -- the step -----------------------------------------------------------------------------

    def _exact(
        self,
        geo: Geometry,
        hdot: FloatArray,
        k: float,
        xr: FloatArray,
        P: FloatArray,
        q: FloatArray,
        lbl: list[float],
        ubl: list[float],
        xl: list[float],
    ) -> tuple[list[float], int]:
        """The exact QP solution from an iterative solver's answer ``xl``, and the refinement iterations.

        When the answer touches no bound and W = I, the candidate is the unconstrained optimum
        ``x_ref + J^T (J J^T + (k + eps) I)^{-1} hdot`` (``J x_ref = 0``): if it lies in the box it is
        the solution (strict convexity), at the cost of one 3 x 3 solve. Otherwise, or if it leaves
        the box, :func:`refine_active_set`'s active-set method runs from ``xl``.
        """
        near = 1e-7 * (1.0 + self._scale)
        if self.weights is None and min([min(v - lo, hi - v) for lo, v, hi in zip(lbl, xl, ubl)]) > near:
            part = geo.solve_damped(hdot.tolist(), k + K_FLOOR)
            if part is not None:
                cand = [p + r for p, r in zip(part, xr.tolist())]
                if all([lo <= v <= hi for lo, v, hi in zip(lbl, cand, ubl)]):
                    return cand, 0
        x, _, iters, _ = _refine(P.tolist(), q.tolist(), lbl, ubl, xl, 4 * len(xl) + 10, self._scale)
        return x, iters

    def _fallback(
        self, geo: Geometry, hdot: FloatArray, k: float, xr: FloatArray, lb: list[float], ub: list[float]
    ) -> list[float]:
        """Closed-form SR plus the null preference, scaled uniformly into the box.

        Gimbals with ``lb == ub`` (locked) are set to their bound and left out of the scaling. When
        0 is outside the box (an acceleration limit away from rest) the rates are clipped instead.
        """
        b = hdot.tolist()
        part = geo.solve_damped(b, k)
        if part is None:
            part = geo.pinv_svd(b)[0]
        xrl = xr.tolist()
        x = [p + r for p, r in zip(part, xrl, strict=True)]
        if not math.isfinite(sum(x)):  # pragma: no cover - the closed form is always finite
            x = [0.0] * len(x)
        n = len(x)
        if all(lb[i] <= 0.0 <= ub[i] for i in range(n)):
            s = 1.0
            for i in range(n):
                if lb[i] == ub[i]:
                    continue
                if x[i] > ub[i]:
                    s = min(s, ub[i] / x[i])
                elif x[i] < lb[i]:
                    s = min(s, lb[i] / x[i])
            x = [lb[i] if lb[i] == ub[i] else s * x[i] for i in range(n)]
        return [min(max(x[i], lb[i]), ub[i]) for i in range(n)]

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        geo = Geometry(array, theta)
        n = geo.n
        J, P, q, lb, ub, k, lam, xr = self._pose(geo, hdot)
        lbl, ubl = lb.tolist(), ub.tolist()
        t0 = time.perf_counter()
        try:
            x, status, iters, ok = self._solve(P, q, lb, ub)
        except Exception as exc:  # any solver error takes the fallback path
            x, status, iters, ok = None, f"error: {type(exc).__name__}: {exc}", 0, False
        refine_iters = 0
        xl: list[float] = []
        if ok and x is not None and len(x) == n:
            xl = x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]
            if not math.isfinite(sum(xl)):
                ok, status = False, f"{status} (non-finite rates)"
            else:
                out = -min([min(v - lo, hi - v) for lo, v, hi in zip(lbl, xl, ubl)])
                if out > self._slack:
                    ok, status = False, f"{status} (leaves the box by {out:.3g} rad/s)"
                elif out > 0.0:  # within the slack: clip onto the box
                    xl = [min(max(v, lo), hi) for lo, v, hi in zip(lbl, xl, ubl)]
        else:
            ok = False
        if ok and self.refine:
            xl, refine_iters = self._exact(geo, hdot, k, xr, P, q, lbl, ubl, xl)
        elif not ok:
            xl = self._fallback(geo, hdot, k, xr, lbl, ubl)
        solve_time = time.perf_counter() - t0
        # The null part is x projected onto the null space of J (J null = 0 up to rounding);
        # the particular (torque-producing) part is the rest.
        cof = geo.cofactor
        if cof is not None:
            m2 = geo.m * geo.m
            if m2 > 1e-24:
                s = sum([c * v for c, v in zip(cof, xl)]) / m2
                null = [s * c for c in cof]
            else:
                null = [0.0] * n
        else:
            xa = np.array(xl)
            null = (xa - np.linalg.pinv(J) @ (J @ xa)).tolist()
        part = [v - w for v, w in zip(xl, null)]
        # A bound is active when some rate is within 1e-9 (relative to the box size) of it.
        bound_active = min([min(v - lo, hi - v) for lo, v, hi in zip(lbl, xl, ubl)]) <= self._active_tol
        step = finish_step(
            geo,
            hdot,
            part,
            null,
            k,
            lam,
            False,
            total=xl,
            fallback=not ok,
            status=status,
            iterations=iters,
            solve_time=solve_time,
            bound_active=bound_active,
            extras={"refine_iterations": refine_iters},
        )
        self._x_prev = step.theta_dot.copy()
        return step

    def params(self) -> dict[str, Any]:
        """The law's parameters, for summaries and reprs."""
        rl: Any = float(self.rate_limit) if self.rate_limit.ndim == 0 else self.rate_limit.tolist()
        out: dict[str, Any] = {
            "rate_limit": rl,
            "k0": self.k0,
            "k_max": self.k_max,
            "m_cr": self.m_cr,
            "null": self.null,
            "solver": self.solver,
        }
        if self.weights is not None:
            out["weights"] = self.weights.tolist()
        if self.accel_limit is not None:
            out["accel_limit"] = self.accel_limit.tolist()
            out["dt"] = self.dt
        if self.bounds is not None:
            out["bounds"] = (self.bounds[0].tolist(), self.bounds[1].tolist())
        if self.locked:
            out["locked"] = list(self.locked)
        out.update(self.solver_settings)
        return out


def make_qp_sr(
    rate_limit: ArrayLike = 2.0,
    k0: float = 0.1,
    k_max: float = 0.2,
    m_cr: float = 1.0,
    solver: str = "osqp",
    weights: ArrayLike | None = None,
    accel_limit: ArrayLike | None = None,
    **solver_settings: Any,
) -> QPSteering:
    """The ``"qp-sr"`` law: :class:`QPSteering` without null motion.

    Other :class:`QPSteering` keywords (``dt``, ``bounds``, ``locked``, ``refine``) and solver
    settings pass through; unknown ones raise :class:`~qpsteer.errors.UnknownKeywordError`.
    """
    return QPSteering(rate_limit, k0, k_max, m_cr, None, solver, weights, accel_limit, **solver_settings)


def make_qp_sr_null(
    lam_max: float = 3.0,
    rate_limit: ArrayLike = 2.0,
    k0: float = 0.1,
    k_max: float = 0.2,
    m_cr: float = 1.0,
    solver: str = "osqp",
    weights: ArrayLike | None = None,
    accel_limit: ArrayLike | None = None,
    **solver_settings: Any,
) -> QPSteering:
    """The ``"qp-sr+null"`` law: :class:`QPSteering` preferring ``NondirectionalNull(lam_max)`` null motion.

    Other keywords pass through as in :func:`make_qp_sr`.
    """
    return QPSteering(
        rate_limit,
        k0,
        k_max,
        m_cr,
        NondirectionalNull(lam_max),
        solver,
        weights,
        accel_limit,
        **solver_settings,
    )
