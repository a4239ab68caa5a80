r"""A receding-horizon steering law: :class:`PredictiveQP` (``"qp-mpc"``), one QP per control step.

The paper's local laws cannot anticipate: on its X maneuver every one of them either leaves the rate
box or gives up torque, while the offline global inverse kinematics (:mod:`qpsteer.offline`) meets
both. A control step often knows its future request (a planned slew, a maneuver table). This law
plans the gimbal rates over a horizon of that future and flies the first of them.

**The problem at each step** (time t, angles :math:`\theta_0`, request :math:`\dot h_0`). The
horizon T is cut into N intervals of :math:`\Delta = T/N`; the rates :math:`u_k` (n each) are held
on interval k, so the angles at the nodes are :math:`\theta_{k+1} = \theta_0 + \Delta\sum_{j\le k}
u_j`. The momentum the request asks for at node k is :math:`h^*_k = h(\theta_0) + \Delta \sum_{j<k}
\dot h_{pre}(t + (j + \tfrac12)\Delta)` with the preview :math:`\dot h_{pre}` (below). Around the
nominal plan :math:`\bar u` (the previous plan shifted to t: warm start, real-time iteration in the
sense of Diehl et al.) with its nodes :math:`\bar\theta_k`, :math:`J_k = J(\bar\theta_k)`, the
residual :math:`r_k = h(\bar\theta_k) - h^*_k`, the measure :math:`\bar m_k` and its gradient
:math:`g_k = \partial m/\partial\theta(\bar\theta_k)`, and :math:`\delta\theta_k = \theta_k -
\bar\theta_k` (linear in :math:`d = u - \bar u`), the QP in d is

.. math::

    \min_d \; \sum_{k=1}^{N} \Big( w_h \|r_k + J_k\,\delta\theta_k\|^2
        + w_m \big[m_{ref} - \bar m_k - g_k^T\delta\theta_k\big]_{+}^2
        + w_t \|\delta\theta_k\|^2 \Big)
        + w_0 \|J(\theta_0)(\bar u_0 + d_0) - \dot h_0\|^2 + w_u \|\bar u + d\|^2

    \text{s.t.} \quad -r \le \bar u_k + d_k \le r, \qquad |\bar u_0 + d_0 - u_{prev}| \le a\,\delta t,

Gauss-Newton on the momentum path (tracked at every node, so a torque given up early is asked back
later), on the singularity measure kept above :math:`m_{ref}` (the bracket's active rows, as in a
least-squares penalty) and on a trust region that keeps the linearisation valid, with the request
of this step weighted heavily (:math:`w_0`). Momenta are normalised by the largest rotor momentum
:math:`h_{ref}`, m by :math:`h_{ref}^3`, so the weights are dimensionless. The Hessian is block
structured: block (i, j) is :math:`\Delta^2\sum_{k > \max(i,j)} M_k`, assembled from suffix sums in
a few array operations; the box is a box, so every :mod:`qpsteer.qp.backends` backend solves it
(OSQP on one persistent workspace by default). ``iterations`` re-linearises about the new plan that
many times per step (one: real-time iteration).

**The step flown** is the plan's first rate with the torque of this step made exact where the box
allows: :math:`u = \mathrm{clip}(u_0 + J^+(\dot h_0 - J u_0))`. A solve that fails (or runs out of
``step_budget`` or its iteration limit) falls back to the shifted nominal plan, corrected the same
way, with ``Step.fallback`` set. Every step's rates are finite and inside the box (and the
acceleration box, when ``accel_limit`` is set).

**The preview.** :meth:`PredictiveQP.set_preview` takes the future request: a callable
``t -> (3,)`` N m or a constant. :func:`qpsteer.simulate` passes the maneuver's request; the
attitude loop passes the controller's moment reference (:meth:`Controller.moment_preview`, without
the gyroscopic term it cannot know); a flight loop calls it itself. Without a preview the law
assumes the present request held over the horizon (``Step.extras["preview"]`` says which).

The law is stateful (its plan): ``reset()`` forgets it, :func:`qpsteer.simulate` runs it sampled
only, and an instance serves one loop at a time (a lock serialises concurrent calls). A copy
(``pickle``) has the parameters and a fresh plan, and no preview (a callable may not pickle).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from qpsteer._validate import GAIN_MAX, FloatArray, as_vector, check_request
from qpsteer.errors import InputTypeError, ParameterError
from qpsteer.laws.base import check_positive
from qpsteer.laws.protocol import SteeringLaw, Step
from qpsteer.model.array import CMGArray
from qpsteer.model.singularity import measure_gradient
from qpsteer.qp.backends import Backend, make_backend

__all__ = ["MPC_OSQP_SETTINGS", "PredictiveQP"]

#: OSQP settings of the law's workspace: 1e-5 is ample for a plan re-solved every step (the flown
#: step's torque is made exact afterwards), and 1e-8 (the QP laws' setting) costs 4x the iterations.
MPC_OSQP_SETTINGS: dict[str, Any] = {"eps_abs": 1e-5, "eps_rel": 1e-5}

#: A rate this close to the limit (rad/s) counts as on the bound (``Step.bound_active``).
_ON_BOUND = 1e-9

#: The preview: the future request, ``t -> (3,)`` N m.
Preview = Callable[[float], Any]


class PredictiveQP(SteeringLaw):
    """Receding-horizon QP steering (module docstring): plan N rates over T seconds, fly the first.

    Args:
        horizon: T, s, > 0 (default 1.2: the pyramid reaches the X singular state about 1.15 s
            into the paper's X maneuver, and the plan must see it coming).
        steps: N, the intervals of the horizon (an integer >= 1; default 12, 0.1 s each).
        rate_limit: The gimbal-rate box, rad/s, > 0 (default 2).
        accel_limit: The largest change of the flown rate per second, rad/s^2 (default 50), or None:
            every step after the first is boxed to ``|u - u_prev| <= accel_limit * (t - t_prev)`` (the
            first, like every rate-command law's, is not; a call whose t does not advance counts as
            ``dt`` later). Without it the
            plan can switch between the two mirror escapes of a null motion from one step to the next
            (3.7 rad/s in 10 ms on a test request); 50 rad/s^2 bounds that to 0.5 rad/s, at a cost of
            0.01 in min m on the X maneuver (docs/mpc.md).
        m_ref: The normalised measure ``m / h_ref^3`` the plan keeps above where it can (default 1.5,
            above the pyramid's 1.09 at rest, so the term is always active: it pushes m up).
        singularity_weight: w_m (default 200).
        momentum_weight: w_h (default 1e3).
        torque_weight: w_0, on this step's request (default 1e3; the flown step is made exact after).
        trust_weight: w_t (default 1e-2).
        rate_weight: w_u (default 1e-4).
        smoothing_weight: w_s, on the change of rate from step to step and from the rate flown last
            (default 1e-2): it keeps the plan from switching between escape branches.
        iterations: Linearisations per step (an integer >= 1; default 1, real-time iteration).
        dt: The control interval, s (default 0.01): the first interval of the horizon, the one the
            step's rates are held for; the other N - 1 share the rest of it.
        solver: A :mod:`qpsteer.qp.backends` name (default ``"osqp"``, one persistent workspace).
        step_budget: Seconds one solve may take (the solver's time limit), or None (default): none.
            A step that runs out falls back (flagged); with None, only the iteration limit bounds it.
        **solver_settings: The solver's own settings (over :data:`MPC_OSQP_SETTINGS` for OSQP).

    Raises:
        ParameterError: A parameter out of range (the message says which and what is valid); the
            horizon, ``m_ref`` and the weights at most :data:`~qpsteer._validate.GAIN_MAX` (1e12).
        UnknownNameError, SolverUnavailableError, UnknownKeywordError: As for
            :func:`qpsteer.qp.backends.make_backend`.
    """

    name = "qp-mpc"
    stateful = True
    timed = True
    base_applies_to = "any array"

    def __init__(
        self,
        horizon: float = 1.2,
        steps: int = 12,
        rate_limit: float = 2.0,
        accel_limit: float | None = 50.0,
        m_ref: float = 1.5,
        singularity_weight: float = 200.0,
        momentum_weight: float = 1e3,
        torque_weight: float = 1e3,
        trust_weight: float = 1e-2,
        rate_weight: float = 1e-4,
        smoothing_weight: float = 1e-2,
        iterations: int = 1,
        dt: float = 0.01,
        solver: str = "osqp",
        step_budget: float | None = None,
        **solver_settings: Any,
    ) -> None:
        self._mutex = threading.Lock()
        self.horizon = check_positive(horizon, "horizon")
        self.steps = _count(steps, "steps", 1, 200)
        self.rate_limit = check_positive(rate_limit, "rate_limit")
        self.accel_limit = None if accel_limit is None else check_positive(accel_limit, "accel_limit")
        self.m_ref = check_positive(m_ref, "m_ref")
        self.singularity_weight = check_positive(singularity_weight, "singularity_weight", allow_zero=True)
        self.momentum_weight = check_positive(momentum_weight, "momentum_weight", allow_zero=True)
        self.torque_weight = check_positive(torque_weight, "torque_weight")
        self.trust_weight = check_positive(trust_weight, "trust_weight")
        self.rate_weight = check_positive(rate_weight, "rate_weight", allow_zero=True)
        self.smoothing_weight = check_positive(smoothing_weight, "smoothing_weight", allow_zero=True)
        for key in ("horizon", "m_ref", "singularity_weight", "momentum_weight", "torque_weight",
                    "trust_weight", "smoothing_weight"):  # fmt: skip
            if getattr(self, key) > GAIN_MAX:  # (the QP's terms overflow to inf, OSQP calls it non-convex)
                raise ParameterError(f"{key} must be <= {GAIN_MAX:g}, got {getattr(self, key)!r}")
        self.iterations = _count(iterations, "iterations", 1, 20)
        self.dt = check_positive(dt, "dt")
        self.solver = solver
        self.step_budget = None if step_budget is None else check_positive(step_budget, "step_budget")
        self.solver_settings = dict(solver_settings)
        osqp = isinstance(solver, str) and solver == "osqp"  # (an array would compare elementwise)
        settings = {**MPC_OSQP_SETTINGS, **solver_settings} if osqp else solver_settings
        self._backend: Backend = make_backend(solver, settings, budget=self.step_budget)
        self._preview: Preview | None = None
        self.reset()

    # -- state -----------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the plan and the last step (the preview stays: it belongs to the maneuver)."""
        self._plan: FloatArray | None = None  # (N, n) rad/s, from self._t_plan
        self._t_plan = 0.0
        self._prev: FloatArray | None = None
        self._backend.reset()

    @property
    def preview(self) -> Preview | None:
        """The preview in use (:meth:`set_preview`), or None: the present request held."""
        return self._preview

    def set_preview(self, preview: Preview | Any | None) -> None:
        """The future request the plan follows: a callable ``t -> (3,)`` N m, a constant (3,), or None.

        None: the present request held over the horizon.

        Raises:
            ShapeError, NonFiniteError, InputTypeError: A constant that is not a finite (3,) vector.
        """
        if preview is None or callable(preview):
            self._preview = preview
            return
        constant = as_vector(preview, 3, "preview", " N m")
        self._preview = lambda t: constant

    def __getstate__(self) -> dict[str, Any]:
        """The parameters, a fresh plan and no preview (the mutex and a callable do not pickle)."""
        with self._mutex:
            state = {k: v for k, v in self.__dict__.items() if k != "_mutex"}
        state.update(_preview=None, _plan=None, _prev=None, _t_plan=0.0)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore, with a new mutex."""
        self.__dict__.update(state)
        self._mutex = threading.Lock()

    def params(self) -> dict[str, Any]:
        """The law's parameters, for summaries and reprs."""
        out: dict[str, Any] = {
            "horizon": self.horizon, "steps": self.steps, "rate_limit": self.rate_limit,
            "accel_limit": self.accel_limit, "m_ref": self.m_ref,
            "singularity_weight": self.singularity_weight, "momentum_weight": self.momentum_weight,
            "torque_weight": self.torque_weight, "trust_weight": self.trust_weight,
            "rate_weight": self.rate_weight, "smoothing_weight": self.smoothing_weight,
            "iterations": self.iterations, "dt": self.dt, "solver": self.solver,
            "step_budget": self.step_budget,
        }  # fmt: skip
        out.update(self.solver_settings)
        return out

    # -- the step --------------------------------------------------------------------------------

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        return self._step_at(array, theta, hdot, 0.0)

    def _step_at(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> Step:
        check_request(hdot.tolist(), float(array.h_ref))
        with self._mutex:
            return self._plan_and_fly(array, theta, hdot, t)

    def intervals(self) -> FloatArray:
        """The horizon's N interval lengths, s: ``dt`` first (the step flown), the rest equal."""
        first = min(self.dt, self.horizon)
        if self.steps == 1:
            return np.array([self.horizon])
        return np.concatenate([[first], np.full(self.steps - 1, (self.horizon - first) / (self.steps - 1))])

    def _nominal(self, n: int, t: float) -> FloatArray:
        """The previous plan shifted to t (piecewise constant, its last rate held); zeros without one."""
        N = self.steps
        plan = self._plan
        if plan is None or plan.shape[1] != n or t < self._t_plan or t - self._t_plan > self.horizon:
            return np.zeros((N, n))
        tau = self.intervals()
        ends = np.cumsum(tau)
        mids = (t - self._t_plan) + ends - 0.5 * tau  # the new intervals' midpoints on the old grid
        index = np.minimum(np.searchsorted(ends, mids), N - 1)
        return plan[index].copy()

    def _box(self, n: int, t: float) -> tuple[FloatArray, FloatArray]:
        """The rate box of every planned rate, (N, n) each, with the first step's acceleration box."""
        lo = np.full((self.steps, n), -self.rate_limit)
        hi = np.full((self.steps, n), self.rate_limit)
        if self.accel_limit is not None and self._prev is not None and self._prev.shape == (n,):
            elapsed = t - self._t_plan
            reach = self.accel_limit * (elapsed if elapsed > 0.0 else self.dt)  # t not given: one dt
            lo[0] = np.maximum(lo[0], self._prev - reach)
            hi[0] = np.minimum(hi[0], self._prev + reach)
        return lo, hi

    def _targets(self, h0: FloatArray, hdot: FloatArray, t: float) -> tuple[FloatArray, str]:
        """The momentum the request asks for at the N nodes, (N, 3) N m s, and the preview's kind."""
        tau = self.intervals()
        if self._preview is None:
            increments = hdot * tau[:, None]
            kind = "held"
        else:
            mids = t + np.cumsum(tau) - 0.5 * tau
            values = [as_vector(self._preview(float(s)), 3, f"preview({s:g})", " N m") for s in mids]
            increments = np.array(values) * tau[:, None]
            kind = "given"
        return h0 + np.cumsum(increments, axis=0), kind

    def _qp(
        self, array: CMGArray, theta: FloatArray, hdot: FloatArray, nominal: FloatArray, targets: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(P, q, nodes)`` of the QP in d about ``nominal`` (normalised: module docstring)."""
        N, n = nominal.shape
        tau = self.intervals()
        scale = float(array.h_ref)
        nodes = theta + np.cumsum(tau[:, None] * nominal, axis=0)  # theta_1 .. theta_N
        J = array.jacobian(nodes) / scale  # (N, 3, n)
        r = (array.momentum(nodes) - targets) / scale  # (N, 3)
        m = np.sqrt(np.abs(np.linalg.det(J @ J.transpose(0, 2, 1))))
        g = measure_gradient(array, nodes) / scale**3  # (N, n)
        Jt = J.transpose(0, 2, 1)
        short = np.maximum(self.m_ref - m, 0.0)
        active = (short > 0.0)[:, None, None]
        M = (
            self.momentum_weight * (Jt @ J)
            + self.singularity_weight * active * (g[:, :, None] * g[:, None, :])
            + self.trust_weight * np.eye(n)
        )
        v = self.momentum_weight * np.einsum("kij,kj->ki", Jt, r)
        v -= self.singularity_weight * short[:, None] * g
        C = np.cumsum(M[::-1], axis=0)[::-1]  # C[i] = sum_{k >= i} M_k: rate block i moves nodes i..N-1
        c = np.cumsum(v[::-1], axis=0)[::-1]
        block = np.maximum.outer(np.arange(N), np.arange(N))
        weights = np.repeat(tau, n)
        P = C[block].transpose(0, 2, 1, 3).reshape(N * n, N * n) * np.outer(weights, weights)
        q = weights * c.reshape(N * n)
        P[np.diag_indices(N * n)] += self.rate_weight
        q += self.rate_weight * nominal.reshape(N * n)
        J0 = array.jacobian(theta) / scale
        P[:n, :n] += self.torque_weight * (J0.T @ J0)
        q[:n] += self.torque_weight * (J0.T @ (J0 @ nominal[0] - hdot / scale))
        if self.smoothing_weight > 0.0:
            D = _differences(N, n, self._prev is not None and self._prev.shape == (n,))
            gap = D @ nominal.reshape(N * n)
            if self._prev is not None and self._prev.shape == (n,):
                gap[:n] -= self._prev
            P += self.smoothing_weight * (D.T @ D)
            q += self.smoothing_weight * (D.T @ gap)
        return P, q, m

    def _plan_and_fly(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> Step:
        n = array.n
        lo, hi = self._box(n, t)
        plan = np.clip(self._nominal(n, t), lo, hi)
        targets, kind = self._targets(array.momentum(theta), hdot, t)
        status, iterations, ok, spent = "solved", 0, True, 0.0
        predicted = np.zeros(self.steps)
        for _ in range(self.iterations):
            P, q, predicted = self._qp(array, theta, hdot, plan, targets)
            start = time.perf_counter()
            result = self._backend._solve(P, q, (lo - plan).reshape(-1), (hi - plan).reshape(-1))
            spent += time.perf_counter() - start
            iterations += result.iterations
            x = result.x
            if not result.success or x is None or not np.all(np.isfinite(x)):
                status, ok = f"fallback: {result.status}", False
                break
            status = str(result.status)
            plan = np.clip(plan + np.asarray(x).reshape(plan.shape), lo, hi)
        rates, J = self._exact_torque(array, theta, hdot, plan[0], lo[0], hi[0])
        plan[0] = rates
        self._plan, self._t_plan, self._prev = plan, t, rates
        return self._result(array, J, hdot, rates, status, ok, iterations, spent, predicted, kind)

    @staticmethod
    def _exact_torque(
        array: CMGArray, theta: FloatArray, hdot: FloatArray, u: FloatArray, lo: FloatArray, hi: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``u`` corrected to deliver ``hdot`` inside the step's box where it can, and J.

        ``u + J^+ (hdot - J u)``, clipped; while the torque is not met and some gimbal is not on a
        bound, the rest of the torque is put on those free gimbals (``J_free^+``), clipped again.
        """
        J = array.jacobian(theta)
        x = np.clip(u + np.linalg.lstsq(J, hdot - J @ u, rcond=1e-12)[0], lo, hi)
        for _ in range(len(x)):
            rest = hdot - J @ x
            free = (x > lo + _ON_BOUND) & (x < hi - _ON_BOUND)
            if np.linalg.norm(rest) <= 1e-12 * max(1.0, float(np.linalg.norm(hdot))) or not free.any():
                break
            x[free] += np.linalg.lstsq(J[:, free], rest, rcond=1e-12)[0]
            x = np.clip(x, lo, hi)
        return x, J

    def _result(
        self,
        array: CMGArray,
        J: FloatArray,
        hdot: FloatArray,
        rates: FloatArray,
        status: str,
        ok: bool,
        iterations: int,
        spent: float,
        predicted: FloatArray,
        kind: str,
    ) -> Step:
        particular = np.asarray(np.linalg.lstsq(J, J @ rates, rcond=1e-12)[0], dtype=float)
        m = float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))
        return Step(
            theta_dot=rates,
            particular=particular,
            null=rates - particular,
            m=m,
            k=0.0,
            torque_error=hdot - J @ rates,
            fallback=not ok,
            status=status,
            iterations=int(iterations),
            solve_time=spent,
            bound_active=bool(np.any(np.abs(rates) >= self.rate_limit - _ON_BOUND)),
            extras={"preview": kind, "horizon_min_m": float(np.min(predicted)) if predicted.size else m},
        )


def _differences(N: int, n: int, first: bool) -> FloatArray:
    """The operator of the rate changes ``u_k - u_{k-1}``, (N n, N n) or ((N - 1) n, N n).

    With ``first``, row block 0 is ``u_0`` (the caller subtracts the rate flown last from it).
    """
    D = np.eye(N * n) - np.eye(N * n, k=-n)
    return D if first else D[n:]


def _count(value: Any, name: str, low: int, high: int) -> int:
    """An integer in [low, high], else a ParameterError saying so."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputTypeError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    if not low <= int(value) <= high:
        raise ParameterError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)
