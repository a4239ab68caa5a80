r"""The pointwise IKP: at each momentum sample, the gimbal angles that maximise m on the fibre.

This is the paper's Lagrange-multiplier formulation of the IKP (Sec. I): with the performance index
:math:`p(\theta) = m^2(\theta)`, a stationary point of :math:`p` subject to :math:`f(\theta) = h`
satisfies the n + 3 equations

.. math:: \nabla m^2(\theta) - J(\theta)^T \lambda = 0, \qquad f(\theta) - h = 0

in the n + 3 unknowns :math:`(\theta, \lambda)`. Each sample is solved with IPOPT (a local
maximiser of :math:`m^2` under the equality constraints, whose KKT conditions are exactly these
equations) warm-started from the previous sample's :math:`(\theta, \lambda)`, a continuation along
the path. The residual of the n + 3 equations is reported per sample.

Angles are unwrapped (each sample's solution is taken modulo 2 pi nearest the previous one), so
only genuine changes of configuration count. A continuation follows one branch of maximisers until
that branch ends (it meets a saddle and disappears) or stops being reachable; the next sample then
lands on another branch, and the gimbal angles jump. Jumps are reported
(:attr:`PointwiseResult.jumps`): a gimbal-angle solution produced at momentum intervals cannot be
"differentiated" into flyable rates across them, which is why the global IKP
(:mod:`qpsteer.offline.ikp`) couples the samples through the rate limit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector, real_number
from qpsteer.errors import ParameterError, SolverError
from qpsteer.model.array import CMGArray, check_array
from qpsteer.model.symbolic import SymbolicKinematics, kinematics
from qpsteer.offline.ikp import OfflineResult
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT

__all__ = ["PointwiseResult", "project_to_constraint", "solve_pointwise_ikp"]


@dataclass(frozen=True)
class PointwiseResult:
    """The pointwise IKP along a momentum path.

    Attributes:
        t: Sample times, s, shape (N,).
        theta: Gimbal angles, rad, shape (N, n).
        h: Momentum achieved ``f(theta_k)``, N m s, shape (N, 3).
        h_ref: Momentum requested, N m s, shape (N, 3).
        m: Singularity measure, shape (N,).
        lam: Lagrange multipliers of ``f(theta) = h``, shape (N, 3).
        residual: Infinity norm of the n + 3 stationarity equations per sample, shape (N,).
        status: IPOPT's return status per sample.
        iterations: IPOPT iterations per sample, shape (N,).
        jumps: One dict per branch jump: ``index`` (the sample after the jump), ``t`` (s),
            ``h`` (N m s), ``step`` (largest gimbal-angle change, rad), ``rate`` (that change over
            ``dt``, rad/s), ``m_before``, ``m_after``.
        dt: Sample interval, s.
        jump_tol: Gimbal-angle change (rad, infinity norm) above which a step counts as a jump.
        solve_time: Total wall time, s.
    """

    t: FloatArray
    theta: FloatArray
    h: FloatArray
    h_ref: FloatArray
    m: FloatArray
    lam: FloatArray
    residual: FloatArray
    status: tuple[str, ...]
    iterations: FloatArray
    jumps: tuple[dict[str, Any], ...]
    dt: float
    jump_tol: float
    solve_time: float
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """Every sample converged."""
        return all(s in ("Solve_Succeeded", "Solved_To_Acceptable_Level") for s in self.status)

    @property
    def constraint_violation(self) -> float:
        """``max_k |f(theta_k) - h_k|_inf``, N m s."""
        return float(np.max(np.abs(self.h - self.h_ref)))

    def as_offline(self, rate_limit: float = DEFAULT_RATE_LIMIT) -> OfflineResult:
        """The same path as an :class:`~qpsteer.offline.OfflineResult` (``method = "pointwise"``).

        Its ``theta_dot`` are the forward differences, which include the jumps.
        """
        N = self.t.size
        rates = np.diff(self.theta, axis=0) / self.dt if N > 1 else np.zeros((0, self.theta.shape[1]))
        rates = np.vstack([rates, rates[-1:]]) if N > 1 else np.zeros_like(self.theta)
        return OfflineResult(
            t=self.t, theta=self.theta, theta_dot=rates, h=self.h, h_ref=self.h_ref, m=self.m,
            constraint_violation=self.constraint_violation,
            status="Solve_Succeeded" if self.success else "Pointwise_Failed", success=self.success,
            iterations=int(np.sum(self.iterations)), solve_time=self.solve_time,
            objective=float(-np.sum(self.m**2)), dt=self.dt, rate_limit=rate_limit,
            method="pointwise", info={"jumps": list(self.jumps)},
        )  # fmt: skip


_SOLVERS: dict[tuple[int, bytes, float], ca.Function] = {}


def _solver(kin: SymbolicKinematics, key: tuple[int, bytes], tol: float) -> ca.Function:
    """``(h, theta_init, lam_init) -> (theta, lam, m2)``: one IPOPT solve, built once per geometry."""
    cache_key = (key[0], key[1], tol)
    cached = _SOLVERS.get(cache_key)
    if cached is not None:
        return cached
    opti = ca.Opti()
    x = opti.variable(kin.n)
    h = opti.parameter(3)
    opti.minimize(-kin.m2(x))
    g = kin.momentum(x) - h
    opti.subject_to(g == 0)
    opti.solver(
        "ipopt",
        {"print_time": False, "error_on_fail": False},
        {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": 500},
    )
    fn = opti.to_function("pointwise_ikp", [h, x, opti.lam_g], [x, opti.lam_g, kin.m2(x)])
    _SOLVERS[cache_key] = fn
    return fn


def solve_pointwise_ikp(
    array: CMGArray,
    h_path: ArrayLike,
    dt: float = 1.0,
    theta0: ArrayLike | None = None,
    jump_tol: float | None = None,
    tol: float = 1e-10,
) -> PointwiseResult:
    """Solve the pointwise IKP (maximise m subject to ``f(theta) = h_k``) at each sample, by continuation.

    Args:
        array: The CMG array.
        h_path: Momentum samples, N m s, shape (N, 3).
        dt: Sample interval, s (for ``t`` and the implied rates of jumps).
        theta0: Starting guess for the first sample, rad (default zeros). The first sample's
            solution is the maximiser IPOPT reaches from it.
        jump_tol: A step whose largest gimbal-angle change exceeds this (rad) is a branch jump;
            default ``max(0.05, 10 * median step)`` (0.05 rad = 5 rad/s at dt = 0.01 s).
        tol: IPOPT tolerance.

    Raises:
        InputTypeError, ShapeError, NonFiniteError: ``array`` is not a CMGArray, or ``h_path`` is
            not a finite (N, 3) array of real numbers.
        ParameterError: ``dt``, ``jump_tol`` or ``tol`` is not a finite real number > 0.
        SolverError: A sample did not converge (``status`` its IPOPT status, ``result`` the
            :class:`PointwiseResult` up to and including that sample).
    """
    from qpsteer.model.symbolic import geometry_key
    from qpsteer.offline.ikp import check_path

    wall = time.perf_counter()
    check_array(array)
    h, dt = check_path(h_path, dt, min_samples=1)
    for name, value in (("jump_tol", jump_tol), ("tol", tol)):
        if value is not None and real_number(value, name) <= 0:
            raise ParameterError(f"{name} must be a finite number > 0, got {value!r}")
    tol = float(tol)
    n = array.n
    kin = kinematics(array)
    solve = _solver(kin, geometry_key(array), tol)
    x = np.zeros(n) if theta0 is None else as_vector(theta0, n, "theta0", " rad")
    lam = np.zeros(3)
    thetas, lams, statuses, iters = [], [], [], []
    failed: str | None = None
    for k in range(h.shape[0]):
        x_dm, lam_dm, _ = solve(h[k], x, lam)
        st = solve.stats()
        statuses.append(str(st.get("return_status", "unknown")))
        iters.append(int(st.get("iter_count", 0)))
        x_new = np.asarray(x_dm).reshape(n)
        # The same configuration modulo 2 pi, nearest the previous sample's angles.
        x = x_new if k == 0 else x + (np.mod(x_new - x + np.pi, 2 * np.pi) - np.pi)
        lam = np.asarray(lam_dm).reshape(3)
        thetas.append(x)
        lams.append(lam)
        if not st.get("success", False):
            failed = statuses[-1]
            break
    theta = np.array(thetas)
    lam_arr = np.array(lams)
    N = theta.shape[0]
    h_ach = np.asarray(kin.momentum.map(N)(theta.T)).T
    m2 = np.maximum(np.asarray(kin.m2.map(N)(theta.T)).ravel(), 0.0)
    grad = np.asarray(kin.grad_m2.map(N)(theta.T)).T
    J = np.asarray(kin.jacobian.map(N)(theta.T)).reshape(3, N, n).transpose(1, 0, 2)
    # CasADi's Lagrangian is -m^2 + lam^T (f - h): stationarity -grad m^2 + J^T lam = 0.
    stat = -grad + np.einsum("kij,ki->kj", J, lam_arr)
    residual = np.maximum(np.max(np.abs(stat), axis=1), np.max(np.abs(h_ach - h[:N]), axis=1))
    steps = np.max(np.abs(np.diff(theta, axis=0)), axis=1) if N > 1 else np.zeros(0)
    m = np.sqrt(m2)
    if jump_tol is None:
        jump_tol = max(0.05, 10.0 * float(np.median(steps))) if steps.size else 0.05
    jumps = tuple(
        {
            "index": int(k + 1),
            "t": float((k + 1) * dt),
            "h": h[k + 1].tolist(),
            "step": float(steps[k]),
            "rate": float(steps[k] / dt),
            "m_before": float(m[k]),
            "m_after": float(m[k + 1]),
        }
        for k in np.flatnonzero(steps > jump_tol)
    )
    res = PointwiseResult(
        t=np.asarray(np.arange(N) * float(dt), dtype=np.float64),
        theta=theta, h=h_ach, h_ref=h[:N], m=m, lam=lam_arr,
        residual=residual, status=tuple(statuses), iterations=np.array(iters), jumps=jumps,
        dt=float(dt), jump_tol=float(jump_tol), solve_time=time.perf_counter() - wall,
    )  # fmt: skip
    if failed is not None:
        raise SolverError(
            f"pointwise IKP: IPOPT returned {failed} at sample {N - 1} (h = {h[N - 1].tolist()} N m s)",
            status=failed,
            result=res,
        )
    return res


def project_to_constraint(array: CMGArray, theta: ArrayLike, tol: float = 1e-10) -> FloatArray:
    """Gimbal angles with the same momentum as ``theta`` on the constraint ``c = 0`` (eq. (7)).

    Solves the pointwise IKP (maximise m subject to ``f = f(theta)``) from ``theta``; the
    maximiser is a stationary point of m on the fibre, so ``c = 0`` there.

    Raises:
        InputTypeError, ShapeError, NonFiniteError: Bad ``array`` or ``theta``.
        SolverError: IPOPT does not converge.
    """
    check_array(array)
    th = as_vector(theta, array.n, "theta", " rad")
    res = solve_pointwise_ikp(array, array.momentum(th)[None, :], theta0=th, tol=tol)
    return np.asarray(res.theta[0])
