r"""SR steering as a per-step QP with box gimbal-rate limits: :class:`QPSteering` (``"qp-sr"``, ...).

Each step poses the SR inverse with the null-motion preference as the box QP of
:func:`qpsteer.qp.sr_qp` (the formulation and its accuracy are explained in :mod:`qpsteer.qp.problem`)
over the box of :mod:`qpsteer.qp.limits`, and:

1. **Box inactive.** With :math:`W = I` the QP's unconstrained optimum is the closed-form SR (+ null)
   law with :math:`k + \varepsilon` (:data:`~qpsteer.qp.K_FLOOR`). When those rates lie in the box
   they are the QP's optimum (the KKT conditions with no active bound are exactly the closed form),
   so they are returned without calling the solver: ``Step.status`` is :data:`BOX_INACTIVE`.
2. **Box active.** The backend (:mod:`qpsteer.qp.backends`) solves the QP. Its answer must be
   finite and inside the box to :data:`~qpsteer.qp.BOX_SLACK` (relative); it is clipped onto the
   box and, for iterative backends, made exact by :func:`~qpsteer.qp.refine_active_set` (the solver
   supplies the active set, the refinement verifies it).
3. **Fallback.** If the backend fails, raises, or returns rates that fail that check, the law uses
   the closed-form SR solution (with :math:`k`) plus the null preference, scaled uniformly into the
   box (direction-preserving when 0 is inside it, clipped otherwise), and sets ``Step.fallback``.

The rates are always finite and inside the box.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector
from qpsteer.array import CMGArray
from qpsteer.errors import ParameterError, ShapeError, UnknownKeywordError
from qpsteer.kinematics import ArrayState
from qpsteer.laws.base import NullMotion, SteeringLaw, Step, check_null, check_positive, finish_step, sr_gain
from qpsteer.laws.null import NondirectionalNull
from qpsteer.laws.sr import check_sr_schedule
from qpsteer.qp.active_set import box_scale, refine_active_set
from qpsteer.qp.backends import BackendResult, make_backend
from qpsteer.qp.limits import AccelerationLimit, Bounds, Box, Locked, RateLimit, intersect, margin, scale_into
from qpsteer.qp.problem import BOX_SLACK, K_FLOOR, BoxQP, as_weight_matrix, sr_qp

__all__ = ["BOX_INACTIVE", "QPSteering", "make_qp_sr", "make_qp_sr_null"]

#: ``Step.status`` of a step whose closed-form rates lie in the box (no solver call).
BOX_INACTIVE = "closed-form (box inactive)"


class QPSteering(SteeringLaw):
    r"""SR steering as a per-step weighted least-squares QP with box gimbal-rate limits.

    Args:
        rate_limit: Gimbal-rate limit, rad/s, > 0: a scalar or one value per gimbal.
        k0, k_max, m_cr: The paper's SR schedule for k (:func:`~qpsteer.laws.sr_gain`).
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
        locked: Indices of locked gimbals (their rates are held at 0: ``lb = ub = 0``).
        refine: Run the exact active-set refinement on the solver's answer; default (None) on for
            iterative backends, off for the exact ones (``"daqp"``, ``"quadprog"``).
        **solver_settings: The backend's settings (OSQP names for ``"osqp"``, e.g. ``max_iter=1``),
            over its defaults (:data:`~qpsteer.qp.OSQP_DEFAULTS`, ...).

    Raises:
        ParameterError: A non-positive or non-finite ``rate_limit``, ``accel_limit``, ``dt``, a bad
            SR schedule, weights, ``null`` or ``locked`` entry.
        InfeasibleError: ``lower > upper`` for some gimbal (after intersecting with the limit).
        ShapeError: Per-gimbal values of mismatched lengths, bad ``weights`` shape.
        UnknownNameError: An unknown solver (the message lists the installed ones).
        SolverUnavailableError: A qpsolvers backend that is not installed.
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
        self._rate = RateLimit(rate_limit)
        self.rate_limit = self._rate.limit
        self.k0, self.k_max, self.m_cr = check_sr_schedule(k0, k_max, m_cr)
        self.null = check_null(null)
        self.weights = as_weight_matrix(weights)
        self.dt = check_positive(dt, "dt")
        self._accel = None if accel_limit is None else AccelerationLimit(accel_limit, self.dt)
        self.accel_limit = None if self._accel is None else self._accel.limit
        self.stateful = self._accel is not None
        self._bounds: Bounds | None = None
        if bounds is not None:
            try:
                lo, hi = bounds
            except (TypeError, ValueError):
                raise ParameterError(f"bounds must be a pair (lower, upper), got {bounds!r}") from None
            self._bounds = Bounds(lo, hi)
        self.bounds = None if self._bounds is None else (self._bounds.lower, self._bounds.upper)
        self._locked = Locked(locked)
        self.locked = self._locked.indices
        self.solver = solver
        try:
            self._backend = make_backend(solver, solver_settings)
        except UnknownKeywordError as exc:
            raise UnknownKeywordError(f"{exc}; law parameters: dt, bounds, locked, refine") from None
        self.solver_settings = dict(solver_settings)
        self.refine = (not self._backend.exact) if refine is None else bool(refine)
        self.name = "qp-sr" if null is None else "qp-sr+null"
        self._n = -1
        self._prev: list[float] | None = None  # the previous step's rates, rad/s
        # Fail early on an infeasible box when its size is known from the arguments.
        sizes = {lim.size for lim in (self._rate, self._bounds, self._accel) if lim and lim.size}
        if len(sizes) > 1:
            raise ShapeError(f"per-gimbal parameters have different lengths {sorted(sizes)}")
        if sizes or self._bounds is not None:
            self._static_box(sizes.pop() if sizes else max(self.locked, default=0) + 1)

    def _static_box(self, n: int) -> None:
        """Set up the box without the acceleration limit for n gimbals, and its tolerances."""
        limits = (self._rate, self._bounds, self._locked if self.locked else None, self._accel)
        box = intersect(*[lim.box(n) for lim in limits if lim is not None])
        self._lb0, self._ub0 = box
        self._lbl, self._ubl = box.lb.tolist(), box.ub.tolist()
        self._scale = box_scale(self._lbl, self._ubl)
        self._slack = BOX_SLACK * (1.0 + self._scale)
        self._active_tol = 1e-9 * (1.0 + self._scale)
        self._n = n

    def _box(self, n: int) -> tuple[FloatArray, FloatArray, list[float], list[float]]:
        """The box of this step (with the acceleration limit around the previous rates)."""
        if n != self._n:
            self._static_box(n)
        if self._accel is None or self._prev is None:
            return self._lb0, self._ub0, self._lbl, self._ubl
        lb, ub = intersect(Box(self._lb0, self._ub0), self._accel.box(n, np.array(self._prev)))
        return lb, ub, lb.tolist(), ub.tolist()

    def reset(self) -> None:
        """Forget the previous rates (acceleration limit, warm start) and the solver's workspace."""
        self._prev = None
        self._backend.reset()

    def gain(self, m: float) -> float:
        """The SR weighting factor k for singularity measure m."""
        return sr_gain(m, self.k0, self.k_max, self.m_cr)

    def box_qp(self, array: CMGArray, theta: ArrayLike, hdot: ArrayLike) -> BoxQP:
        """The QP this law poses at ``theta`` (rad, (n,)) for request ``hdot`` (N m, (3,)), as a BoxQP.

        With ``accel_limit`` the box depends on the previous step's rates (the law's current state).

        Raises:
            ShapeError, NonFiniteError: Bad ``theta`` or ``hdot``.
        """
        state = array.state(theta)
        hd = as_vector(hdot, 3, "hdot", " N m")
        lb, ub, _, _ = self._box(state.n)
        xr = [0.0] * state.n if self.null is None else self.null.compute(state)[0]
        return sr_qp(state, hd, self.gain(state.m), xr, self.weights, lb.copy(), ub.copy())

    def problem(self, array: CMGArray, theta: ArrayLike, hdot: ArrayLike) -> Any:
        """:meth:`box_qp` as a :class:`qpsolvers.Problem` (dense P, q, lb, ub; no G, h, A, b)."""
        return self.box_qp(array, theta, hdot).to_qpsolvers()

    def _solve(self, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray) -> BackendResult:
        backend = self._backend
        x0 = np.array(self._prev) if backend.warm and self._prev is not None else None
        return backend.solve(P, q, lb, ub, x0)

    def _fallback(
        self, state: ArrayState, hdot: FloatArray, k: float, xr: list[float], lb: list[float], ub: list[float]
    ) -> list[float]:
        """Closed-form SR (with k) plus the null preference, scaled into the box."""
        x = [p + r for p, r in zip(state.solve(hdot.tolist(), k)[0], xr)]
        return scale_into(x, lb, ub)

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        state = ArrayState(array, theta)
        n = state.n
        lb, ub, lbl, ubl = self._box(n)
        k = sr_gain(state.m, self.k0, self.k_max, self.m_cr)
        xr, lam = ([0.0] * n, 0.0) if self.null is None else self.null.compute(state)
        hint = None
        if self.weights is None:
            part = state.solve_damped(hdot.tolist(), k + K_FLOOR)
            if part is not None:
                x = [p + r for p, r in zip(part, xr)]
                inside = margin(lbl, x, ubl)
                if inside >= 0.0:
                    step = finish_step(
                        state, hdot, part, xr, k, lam, False, status=BOX_INACTIVE,
                        bound_active=inside <= self._active_tol, extras={"refine_iterations": 0},
                    )  # fmt: skip
                    self._prev = x
                    return step
                if self.refine:  # the bounds the unconstrained optimum violates: a first working set
                    hint = [1.0 if v > hi else (-1.0 if v < lo else 0.0) for lo, v, hi in zip(lbl, x, ubl)]
        qp = sr_qp(state, hdot, k, xr, self.weights, lb, ub)
        t0 = time.perf_counter()
        try:
            x_raw, status, iters, ok = self._solve(qp.P, qp.q, lb, ub)
        except Exception as exc:  # any solver error takes the fallback path
            x_raw, status, iters, ok = None, f"error: {type(exc).__name__}: {exc}", 0, False
        xl: list[float] = []
        inside = 0.0
        if ok and x_raw is not None and len(x_raw) == n:
            xl = x_raw.tolist() if type(x_raw) is np.ndarray else np.asarray(x_raw, dtype=float).tolist()
            inside = margin(lbl, xl, ubl)
            if not math.isfinite(inside):
                ok, status = False, f"{status} (non-finite rates)"
            elif inside < -self._slack:
                ok, status = False, f"{status} (leaves the box by {-inside:.3g} rad/s)"
            elif inside < 0.0:  # within the slack: clip onto the box
                xl = [min(max(v, lo), hi) for lo, v, hi in zip(lbl, xl, ubl)]
                inside = 0.0
        else:
            ok = False
        extras: dict[str, Any] = {"refine_iterations": 0}
        if ok and self.refine:
            res = refine_active_set(qp.P, qp.q, lbl, ubl, xl, scale=self._scale, active=hint)
            xl = res.x.tolist()
            inside = margin(lbl, xl, ubl)
            extras = {"refine_iterations": res.iterations, "refine_converged": res.converged}
        elif not ok:
            xl = self._fallback(state, hdot, k, xr, lbl, ubl)
            inside = margin(lbl, xl, ubl)
        solve_time = time.perf_counter() - t0
        # The null part is x projected onto the null space of J; the particular part is the rest.
        null = state.null_part(xl)
        part = [v - w for v, w in zip(xl, null)]
        step = finish_step(
            state, hdot, part, null, k, lam, False, total=xl, fallback=not ok, status=status,
            iterations=iters, solve_time=solve_time, bound_active=inside <= self._active_tol,
            extras=extras,
        )  # fmt: skip
        self._prev = xl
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
        if self.accel_limit is not None:
            out["accel_limit"] = self.accel_limit.tolist()
            out["dt"] = self.dt
        if self.weights is not None:
            out["weights"] = self.weights.tolist()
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
    null = NondirectionalNull(lam_max)
    return QPSteering(rate_limit, k0, k_max, m_cr, null, solver, weights, accel_limit, **solver_settings)
