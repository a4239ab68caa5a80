"""The QP law, :class:`QPSteering`: its parameters, its box, and one step.

The package docstring (:mod:`qpsteer.laws.qp`) says what a step does, in order.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector, check_indices, positive_weights
from qpsteer.errors import ParameterError, ShapeError
from qpsteer.laws.base import check_null, check_positive, finish_step
from qpsteer.laws.gradient import GradientNull
from qpsteer.laws.protocol import BatchedNull, NullMotion, SteeringLaw, Step, StepBatch
from qpsteer.laws.qp.batch import BatchBox, qp_step_batch
from qpsteer.laws.qp.free import FreeGimbals, with_measure
from qpsteer.laws.qp.solve import DEFAULT_STEP_BUDGET, BackendSolving, make_law_backend
from qpsteer.laws.schedules import sr_gain
from qpsteer.laws.sr import check_sr_schedule, weighted_solve
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import ArrayState
from qpsteer.qp.active_set import box_scale
from qpsteer.qp.limits import (
    DEFAULT_RATE_LIMIT,
    AccelerationLimit,
    Bounds,
    Box,
    Hold,
    RateLimit,
    intersect,
    margin,
    scale_into,
)
from qpsteer.qp.problem import (
    K_FLOOR,
    BoxQP,
    as_weight_matrix,
    sr_inputs,
    sr_qp,
    sr_scaled,
    sr_terms,
)
from qpsteer.qp.scaling import ScaledQP, scale_qp, split_request, uniform_width, unscale
from qpsteer.qp.tolerances import BOX_SLACK
from qpsteer.qp.verify import solve_linear_limit

__all__ = ["BOX_INACTIVE", "LINEAR_LIMIT", "ZERO_WIDTH_BOX", "QPSteering"]

#: ``Step.status`` of a step whose closed-form rates lie in the box (no solver call).
BOX_INACTIVE = "closed-form (box inactive)"


#: One step's values before its QP (:meth:`QPSteering._setup`), a plain tuple (built every control
#: step; a NamedTuple's constructor cost 0.5 us), unpacked by each part of the step as
#: ``state, sched, hdot, lbl, ubl, d, h2, k_n, k, xr, lam, b, t, gw``: the whole array's kinematics;
#: the kinematics the schedule and the null motion see (the free gimbals' with ``locked=``); the
#: request, N m; the box, rad/s; its half-width when it is ``[-d, d]^n``, else 0; ``h_ref^2``; the SR
#: weight, normalised and on ``J J^T``; the null preference, rad/s, and its gain; the request split
#: as ``t b`` (:func:`~qpsteer.qp.scaling.split_request`); the gimbal weights (None: all 1).
_StepSetup = tuple[
    ArrayState, ArrayState, FloatArray, list[float], list[float], float, float, float, float, list[float],
    float, list[float], float, "FloatArray | None",
]  # fmt: skip


#: What a batch call leaves as it is: the mutex, the backend (solver memory only) and its warm flag;
#: everything else (the previous rates, the box) is restored after it.
_BATCH_KEEPS = ("_mutex", "_backend", "_warm_n")


class QPSteering(BackendSolving, SteeringLaw):
    r"""SR steering as a per-step weighted least-squares QP with box gimbal-rate limits.

    Args:
        rate_limit: Gimbal-rate limit, rad/s, > 0: a scalar or one value per gimbal.
        k0: The paper's SR schedule for k (:func:`~qpsteer.laws.sr_gain`): ``k0 / m`` below ``m_cr``.
        k_max: The schedule's cap on k.
        m_cr: The measure below which the schedule acts (k = 0 above it).
        null: Null-motion preference :math:`x_{ref}`, e.g. ``NondirectionalNull()``; None for zero.
        solver: A name from :func:`qpsteer.qp.available_solvers`: ``"osqp"`` (persistent workspace,
            default), ``"daqp"``, ``"quadprog"`` (direct), any qpsolvers backend (``"proxqp"``,
            ``"piqp"``, ...), or ``"qpsolvers:NAME"``.
        weights: Torque-error weight W: None (identity), a scalar, a (3,) diagonal or an SPD (3, 3).
        accel_limit: Gimbal acceleration limit a, rad/s^2 (scalar or per gimbal): adds
            :math:`|x - x_{prev}| \le a\,dt` with :math:`x_{prev}` the previous step's rates. The law
            is then ``stateful`` (meant for sampled control); :meth:`reset` forgets :math:`x_{prev}`.
        dt: Control interval for ``accel_limit``, s.
        bounds: Explicit ``(lower, upper)`` rate bounds, rad/s (scalars or per gimbal), intersected
            with ``+-rate_limit``.
        locked: Indices of failed gimbals: the law steers the free gimbals of
            ``array.with_locked(locked, theta[locked])`` (their m for the SR schedule, their null
            motion; the locked rates are 0). ``"qp-sr+null"`` then needs four free gimbals.
            :mod:`qpsteer.laws.qp.free` has the details.
        hold: Indices of gimbals held still (``lb = ub = 0``) while the schedule and the null motion
            see the whole array; the pre-``with_locked`` meaning of ``locked``, which also allows
            fewer than three free gimbals.
        refine: Run the exact active-set refinement on the solver's answer; default (None) on for
            iterative backends, off for the exact ones (``"daqp"``, ``"quadprog"``), whose answers
            are refined only when they fail the KKT check (:func:`qpsteer.qp.verify.kkt_ok`).
        gimbal_weights: Per-gimbal weights ``w_i > 0`` (n values, or None for all 1): the QP's
            damping becomes ``(k + eps) diag(1 / w)``, so that a gimbal with a small weight moves
            less; the box-inactive closed form is then the weighted minimum-norm SR inverse
            ``W J^T (J W J^T + k I)^-1 hdot`` (as ``"sr"``'s ``weights=``).
        step_budget: Seconds one backend call may take (default 10 ms, :data:`DEFAULT_STEP_BUDGET`):
            the solver's time limit where it has one (OSQP, DAQP, Clarabel, HiGHS); every solve is
            also bounded by an iteration limit (:data:`qpsteer.qp.backends.qpsolvers.PROFILES`).
            Hitting either is a solver failure: the law retries cold once (if it had warm-started
            and half the budget is left), then falls back inside the box and flags the step. A
            busy machine can make a solve miss the time limit (README, "Under load"). None: no
            time limit, only the iteration limit, so the rates do not depend on the load. Explicit
            solver settings (``time_limit=``, ``max_iter=``) take precedence.
        **solver_settings: The backend's settings (OSQP names for ``"osqp"``, e.g. ``max_iter=1``),
            over its defaults (:data:`~qpsteer.qp.OSQP_DEFAULTS`, ...).

    Raises:
        ParameterError: A non-positive or non-finite ``rate_limit``, ``accel_limit``, ``dt``,
            ``step_budget``, a bad SR schedule, weights, ``null``, ``locked`` or ``refine`` entry, or a
            solver setting value out of range (``eps_abs=-1``, ``rho=0``, ``max_iter=0`` or ``"ten"``).
        InfeasibleError: ``lower > upper`` for some gimbal (after intersecting with the limit).
        ShapeError: Per-gimbal values of mismatched lengths, bad ``weights`` shape.
        UnknownNameError: An unknown solver (the message lists the installed ones).
        SolverUnavailableError: A qpsolvers backend that is not installed.
        UnknownKeywordError: A solver setting the solver does not take (the message lists them).
    """

    exact = False

    def __init__(
        self,
        rate_limit: ArrayLike = DEFAULT_RATE_LIMIT,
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
        hold: Iterable[int] = (),
        refine: bool | None = None,
        step_budget: float | None = DEFAULT_STEP_BUDGET,
        gimbal_weights: ArrayLike | None = None,
        **solver_settings: Any,
    ) -> None:
        self._mutex = threading.Lock()
        self._rate = RateLimit(rate_limit)
        self.rate_limit = self._rate.limit
        self.k0, self.k_max, self.m_cr = check_sr_schedule(k0, k_max, m_cr)
        self.null = check_null(null)
        self.weights = as_weight_matrix(weights)
        self.gimbal_weights = positive_weights(gimbal_weights, "gimbal_weights")
        self.dt = check_positive(dt, "dt")
        self._accel = None if accel_limit is None else AccelerationLimit(accel_limit, self.dt)
        self.accel_limit = None if self._accel is None else self._accel.limit
        self.stateful = self._accel is not None
        self._bounds = _as_bounds(bounds)
        self.bounds = None if self._bounds is None else (self._bounds.lower, self._bounds.upper)
        self.locked = check_indices(locked, "locked")
        self.hold = check_indices(hold, "hold")
        self._fixed_box = Hold(self.locked + self.hold)  # the box: both are 0
        self._free_gimbals = FreeGimbals(self.locked) if self.locked else None
        self.solver = solver
        self.step_budget = None if step_budget is None else check_positive(step_budget, "step_budget")
        self._backend = make_law_backend(solver, solver_settings, self.step_budget)
        self.solver_settings = dict(solver_settings)
        if refine is not None and not isinstance(refine, (bool, np.bool_)):
            raise ParameterError(f"refine must be True, False or None, got {refine!r}")
        self.refine = (not self._backend.exact) if refine is None else bool(refine)
        self.name = (
            "qp-sr" if null is None else ("qp-sr+lg" if isinstance(null, GradientNull) else "qp-sr+null")
        )
        self._n = -1
        self._prev: list[float] | None = None  # the previous step's rates, rad/s
        self._warm_n = -1  # the size of the last QP the backend solved (its workspace is warm)
        self._unit = self._minus = np.ones(0)
        self._zero: list[float] = []
        self._check_box_early()

    def _check_box_early(self) -> None:
        """Fail at construction on an infeasible box when its size is known from the arguments."""
        sizes = {lim.size for lim in (self._rate, self._bounds, self._accel) if lim and lim.size}
        if self.gimbal_weights is not None:
            sizes.add(len(self.gimbal_weights))
        if len(sizes) > 1:
            raise ShapeError(f"per-gimbal parameters have different lengths {sorted(sizes)}")
        if sizes or self._bounds is not None:
            self._static_box(sizes.pop() if sizes else max(self._fixed_box.indices, default=0) + 1)

    def _static_box(self, n: int) -> None:
        """Set up the box without the acceleration limit for n gimbals, and its tolerances."""
        limits = (self._rate, self._bounds, self._fixed_box if self._fixed_box.indices else None, self._accel)
        box = intersect(*[lim.box(n) for lim in limits if lim is not None])
        self._lb0, self._ub0 = box
        self._lbl, self._ubl = box.lb.tolist(), box.ub.tolist()
        self._scale = box_scale(self._lbl, self._ubl)
        self._d0 = uniform_width(self._lbl, self._ubl)  # d when the box is [-d, d]^n, else 0
        self._slack = BOX_SLACK * (1.0 + self._scale)
        self._active_tol = 1e-9 * (1.0 + self._scale)
        self._n = n

    def _box(self, n: int) -> tuple[FloatArray, FloatArray, list[float], list[float]]:
        """The box of this step (with the acceleration limit around the previous rates).

        On an array of another size than the last step's, the law starts afresh (as after
        :meth:`reset`): the previous rates belong to the other array.
        """
        if n != self._n:
            self._static_box(n)
            self._prev = None
            self._warm_n = -1
            self._backend.reset()
        if self._accel is None or self._prev is None:
            return self._lb0, self._ub0, self._lbl, self._ubl
        lb, ub = intersect(Box(self._lb0, self._ub0), self._accel.box(n, np.array(self._prev)))
        return lb, ub, lb.tolist(), ub.tolist()

    def free_gimbals(self, array: CMGArray) -> int:
        """The gimbals the law steers: ``array.n`` less the ``locked`` ones."""
        return array.n - len(self.locked)

    def reset(self) -> None:
        """Forget the previous rates (acceleration limit, warm start) and the solver's workspace."""
        with self._mutex:
            self._prev = None
            self._warm_n = -1
            self._backend.reset()

    def gain(self, m: float) -> float:
        """The SR weighting factor k for the normalised singularity measure m / h_ref^3."""
        return sr_gain(m, self.k0, self.k_max, self.m_cr)

    def box_qp(self, array: CMGArray, theta: ArrayLike, hdot: ArrayLike) -> BoxQP:
        """The QP this law poses at ``theta`` (rad, (n,)) for request ``hdot`` (N m, (3,)), as a BoxQP.

        Built from the step's own set-up (the box, the SR weight, the null preference: what
        :meth:`rates` computes before it solves), so it is the QP the step solves, before the
        step normalises it for the backend (:func:`~qpsteer.qp.scaling.scale_qp`: a change of
        variables with the same minimiser). With ``accel_limit`` the box depends on the previous
        step's rates (the law's current state).

        Raises:
            ShapeError, NonFiniteError: Bad ``theta`` or ``hdot``.
        """
        th = as_vector(theta, array.n, "theta", " rad")
        hd = as_vector(hdot, 3, "hdot", " N m")
        with self._mutex:
            state, _, _, lbl, ubl, _, _, _, k, xr, _, _, _, gw = self._setup(array, th, hd)
        return sr_qp(state, hd, k, xr, self.weights, np.array(lbl), np.array(ubl), gimbal_weights=gw)

    def problem(self, array: CMGArray, theta: ArrayLike, hdot: ArrayLike) -> Any:
        """:meth:`box_qp` as a :class:`qpsolvers.Problem` (dense P, q, lb, ub; no G, h, A, b)."""
        return self.box_qp(array, theta, hdot).to_qpsolvers()

    def _fallback(
        self, state: ArrayState, hdot: FloatArray, k: float, xr: list[float], lb: list[float], ub: list[float]
    ) -> list[float]:
        """Closed-form SR (with k; weighted by ``gimbal_weights``) plus the null preference, in the box."""
        b, t = split_request(hdot)
        gw = self._gimbal_weights_for(state.n)
        part = state.solve(b, k)[0] if gw is None else weighted_solve(state, b, k, tuple(gw.tolist()))[0]
        x = [t * p + r for p, r in zip(part, xr)]
        if not math.isfinite(
            sum(x)
        ):  # |hdot| near the float maximum: keep the direction, well outside the box
            big = 2.0 * max(max(map(abs, lb)), max(map(abs, ub))) / max(max(map(abs, part)), 1e-300)
            x = [big * p for p in part]
        return scale_into(x, lb, ub)

    def _gimbal_weights_for(self, n: int) -> FloatArray | None:
        """The per-gimbal weights, checked against the array's n (None: all 1)."""
        gw = self.gimbal_weights
        free = self._free_gimbals
        if gw is not None and free is not None and gw.shape[0] == n + len(self.locked):
            return gw[list(free.free)]  # the free gimbals' weights
        if gw is not None and gw.shape[0] != n:
            raise ShapeError(f"gimbal_weights has {gw.shape[0]} entries, the array has {n} CMGs")
        return gw

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        with self._mutex:
            return self._step_exclusive(array, theta, hdot)

    def _step_batch(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        """N steps at once: a :class:`~qpsteer.laws.protocol.StepBatch` (:mod:`qpsteer.laws.qp.batch`).

        Batched: the closed-form rows vectorised, the box-active rows by one batched exact
        active-set solve (status ``"exact (batched active set)"``), every row from the law's
        current state (with ``accel_limit``, the previous rates of the last :meth:`rates` call),
        which is left unchanged.
        """
        with self._mutex:
            saved = {k: v for k, v in self.__dict__.items() if k not in _BATCH_KEEPS}
            try:
                return self._batch(array, theta, hdot)
            finally:
                self.__dict__.update(saved)

    def _batch(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> StepBatch:
        """:meth:`_step_batch` with the mutex held and the state to be restored."""
        n = array.n
        lb0, ub0, _, _ = self._box(n)  # on an array of another size it starts afresh, as per call
        prev = self._prev

        def per_call(th: FloatArray, hd: FloatArray) -> list[Step]:
            steps = []
            for i in range(th.shape[0]):
                self._prev = None if prev is None else list(prev)
                steps.append(self._step_exclusive(array, th[i], np.ascontiguousarray(hd[i])))
            return steps

        plain = self.weights is None and self.gimbal_weights is None and self._free_gimbals is None
        if not plain or not (self.null is None or isinstance(self.null, BatchedNull)):
            return StepBatch.from_steps(per_call(theta, hdot), n, vectorized=False)
        d = self._d0 if self._accel is None or prev is None else 0.0
        box = BatchBox(lb0, ub0, d, self._active_tol)
        schedule = (self.k0, self.k_max, self.m_cr)
        statuses = (BOX_INACTIVE, ZERO_WIDTH_BOX)
        return qp_step_batch(array, theta, hdot, box, schedule, self.null, per_call, statuses)

    def _step_exclusive(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        """One step with the instance mutex held: the closed form if it lies in the box, else the QP."""
        setup = self._setup(array, theta, hdot)
        closed = self._closed_form(setup)
        if isinstance(closed, Step):
            return closed
        return self._box_step(setup, closed)

    def _setup(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> _StepSetup:
        """What one step needs before its QP: the kinematics, box, SR schedule and null preference."""
        state = ArrayState(array, theta)
        n = state.n
        _, _, lbl, ubl = self._box(n)
        free = self._free_gimbals  # locked=: the schedule, null motion and split from the free gimbals
        sched = state if free is None else free.state(array, theta)
        d = self._d0 if self._accel is None or self._prev is None else 0.0  # [-d, d]^n: margins from |x|
        # The SR schedule on the normalised Jacobian J / h_ref (Step.k is that k_n); on J J^T it is
        # k_n h_ref^2, so the published k0, k_max, m_cr hold for any rotor momentum.
        h2 = sched.array.h_ref**2
        k_n = sr_gain(sched.m / sched.scale3, self.k0, self.k_max, self.m_cr)
        xr, lam = ([0.0] * sched.n, 0.0) if self.null is None else self.null.compute(sched)
        if free is not None:
            xr = free.embed(xr, n)
        b, t = split_request(hdot)
        gw = self._gimbal_weights_for(n)
        return state, sched, hdot, lbl, ubl, d, h2, k_n, k_n * h2, xr, lam, b, t, gw

    def _closed_form(self, su: _StepSetup) -> Step | list[float] | None:
        """The box-inactive step, or the closed-form rates that leave the box (None if there are none).

        With ``W = I`` the QP's unconstrained optimum is the closed-form SR (+ null) law with
        ``k + K_FLOOR``; when it lies in the box it is the QP's optimum.
        """
        if self.weights is not None:
            return None
        state, sched, hdot, lbl, ubl, d, h2, k_n, k, xr, lam, b, t, gw = su  # locals: a hot path
        free, n = self._free_gimbals, state.n
        c = k + K_FLOOR * h2
        if gw is None:
            part = sched.solve_damped(b, c)
        else:  # the weighted minimum-norm SR inverse (J x_ref = 0 for null motion)
            sgw = self._gimbal_weights_for(sched.n)
            part = weighted_solve(sched, b, c, tuple(sgw.tolist()))[0]  # type: ignore[union-attr]
        if part is None:
            return None
        if free is not None:
            part = free.embed(part, n)
        if t != 1.0:
            part = [t * p for p in part]
        x = [p + r for p, r in zip(part, xr)]
        inside = d - max(map(abs, x)) if d else margin(lbl, x, ubl)
        if inside < 0.0:
            return x
        step = finish_step(
            state, hdot, part, xr, k_n, lam, False, status=BOX_INACTIVE,
            bound_active=inside <= self._active_tol, extras={"refine_iterations": 0},
        )  # fmt: skip
        self._prev = x
        return step if free is None else with_measure(step, sched.m)

    def _scaled(self, su: _StepSetup) -> ScaledQP:
        """The step's QP, normalised for the backends (:func:`~qpsteer.qp.scaling.scale_qp`)."""
        state, _, _, lbl, ubl, d, _, _, k, xr, _, b, t, gw = su
        n = state.n
        if t == 1.0 and d and self.weights is None and gw is None:
            return sr_scaled(state, b, k, xr, lbl, ubl)  # the common case, built normalised
        rows, bw, c, _ = sr_inputs(state, b, k, xr, self.weights, gw)
        if t == 1.0:  # a request of moderate size: the linear term in one piece
            Pl, ql = sr_terms(rows, bw, c, xr)
            return scale_qp(Pl, ql, 1.0, self._zeros(n), lbl, ubl)
        # t q1 + q0, so that t q1 is never formed
        Pl, ql = sr_terms(rows, bw, c, self._zeros(n))
        cw = c if isinstance(c, list) else [c] * n
        return scale_qp(Pl, ql, t, [-ci * v for ci, v in zip(cw, xr)], lbl, ubl)

    def _box_step(self, su: _StepSetup, closed: list[float] | None) -> Step:
        """The step whose box is active: the QP solved (or the fallback), split into its parts."""
        state, sched, hdot, lbl, ubl, d, _, k_n, k, xr, lam, _, _, _ = su
        free, n = self._free_gimbals, state.n
        t0 = time.perf_counter()
        sq = self._scaled(su)
        extras: dict[str, Any] = {"refine_iterations": 0}
        if not sq.free:  # a box of zero width: one answer
            xl, status, iters, ok = list(sq.center), ZERO_WIDTH_BOX, 0, True
        elif sq.linear:  # nearly a linear program: the exact active set, not a backend
            yl, iters, ok = solve_linear_limit(sq)
            status, extras = LINEAR_LIMIT, {"refine_iterations": iters, "refine_converged": ok}
            xl = unscale(sq, yl) if ok else []
        else:
            yl, status, iters, ok, extras = self._solve_scaled(sq, closed)
            xl = unscale(sq, yl) if ok else []
        if not ok and free is None:
            xl = self._fallback(state, hdot, k, xr, lbl, ubl)
        elif not ok and free is not None:
            pick = free.pick
            xl = free.embed(self._fallback(sched, hdot, k, pick(xr), pick(lbl), pick(ubl)), n)
        inside = d - max(map(abs, xl)) if d else margin(lbl, xl, ubl)
        solve_time = time.perf_counter() - t0
        # The null part is x projected onto the null space of J; the particular part is the rest.
        null = state.null_part(xl) if free is None else free.embed(sched.null_part(free.pick(xl)), n)
        part = [v - w for v, w in zip(xl, null)]
        step = finish_step(
            state, hdot, part, null, k_n, lam, False, total=xl, fallback=not ok, status=status,
            iterations=iters, solve_time=solve_time, bound_active=inside <= self._active_tol,
            extras=extras,
        )  # fmt: skip
        self._prev = xl
        return step if free is None else with_measure(step, sched.m)

    def _zeros(self, n: int) -> list[float]:
        if len(self._zero) != n:
            self._zero = [0.0] * n
        return self._zero

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the mutex (the backend pickles itself without its solver module), taken under it."""
        with self._mutex:
            return {k: v for k, v in self.__dict__.items() if k != "_mutex"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore, with a new mutex."""
        self.__dict__.update(state)
        self._mutex = threading.Lock()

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
        if self.accel_limit is not None:
            out["accel_limit"] = self.accel_limit.tolist()
            out["dt"] = self.dt
        if self.weights is not None:
            out["weights"] = self.weights.tolist()
        if self.gimbal_weights is not None:
            out["gimbal_weights"] = self.gimbal_weights.tolist()
        if self.bounds is not None:
            out["bounds"] = (self.bounds[0].tolist(), self.bounds[1].tolist())
        if self.locked:
            out["locked"] = list(self.locked)
        if self.hold:
            out["hold"] = list(self.hold)
        out.update(self.solver_settings)
        return out


def _as_bounds(bounds: tuple[ArrayLike, ArrayLike] | None) -> Bounds | None:
    """``bounds=`` as :class:`~qpsteer.qp.limits.Bounds`, or None; a ParameterError if not a pair."""
    if bounds is None:
        return None
    try:
        lo, hi = bounds
    except (TypeError, ValueError):
        raise ParameterError(f"bounds must be a pair (lower, upper), got {bounds!r}") from None
    return Bounds(lo, hi)


#: ``Step.status`` of a step whose box is a single point (every gimbal fixed; no solver call).
ZERO_WIDTH_BOX = "box of zero width (one answer)"

#: ``Step.status`` of a step whose QP is nearly a linear program (exact active set, no backend call).
LINEAR_LIMIT = "nearly a linear program (exact active set)"
