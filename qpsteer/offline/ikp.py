r"""The global inverse kinematic problem (IKP) over a whole momentum path, solved with IPOPT.

Given momentum samples :math:`h_0, \dots, h_{N-1}` every :math:`\Delta t`, find gimbal angles
:math:`\theta_0, \dots, \theta_{N-1}` with

.. math::
    f(\theta_k) = h_k \ \ (k = 0 \dots N-1), \qquad
    |\theta_{k+1,i} - \theta_{k,i}| \le \dot\theta_{max}\, \Delta t, \qquad
    \theta_0 = \theta_{init}\ \text{(when given)},

that keep the array away from singular states. Two objectives (``objective=``):

``"maxmin"`` (default)
    maximise the smallest :math:`m^2` along the path through an epigraph variable :math:`s`
    (:math:`m^2(\theta_k) \ge s`), plus a small log barrier and a small rate penalty:
    :math:`\min\ -s - w_b \tfrac1N \sum_k \log m_k^2 + w_r \tfrac1{N-1} \sum_k |\Delta\theta_k / \Delta t|^2`.
``"barrier"``
    the same without :math:`s`: :math:`\min\ -w_b' \tfrac1N \sum_k \log m_k^2 + w_r \dots`.

IPOPT needs a good initial guess: started from zero gimbal angles it tends to follow the
pseudoinverse's path into the elliptic singularity. The default initial guess is therefore the
trajectory of a local law (``"sr+null"``) simulated on the same path.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector
from qpsteer.array import CMGArray
from qpsteer.errors import InfeasibleProblemError, ParameterError, ShapeError, SolverError, UnknownNameError
from qpsteer.maneuvers import Maneuver
from qpsteer.offline.symbolic import kinematics
from qpsteer.simulate import Trajectory

__all__ = [
    "DEFAULT_IPOPT_OPTIONS",
    "OBJECTIVES",
    "OfflineResult",
    "ikp_for_maneuver",
    "maneuver_path",
    "solve_ikp",
    "warm_start_guess",
]

#: Objective names of :func:`solve_ikp`.
OBJECTIVES = ("maxmin", "barrier")

#: IPOPT options used unless overridden by ``solver_options`` (keys without the ``ipopt.`` prefix).
DEFAULT_IPOPT_OPTIONS: dict[str, Any] = {
    "print_level": 0,
    "sb": "yes",
    "tol": 1e-8,
    "constr_viol_tol": 1e-9,
    "max_iter": 3000,
}

#: The rate constraint is imposed at ``(1 - RATE_MARGIN) * rate_limit``.
RATE_MARGIN = 1e-6

#: IPOPT return statuses reported as infeasibility (:class:`~qpsteer.errors.InfeasibleProblemError`).
INFEASIBLE_STATUSES = frozenset(
    {"Infeasible_Problem_Detected", "Restoration_Failed", "Not_Enough_Degrees_Of_Freedom"}
)


@dataclass(frozen=True)
class OfflineResult:
    """An offline (IKP) gimbal-angle trajectory and how the solve went.

    Attributes:
        t: Sample times, s, shape (N,).
        theta: Gimbal angles, rad, shape (N, n).
        theta_dot: Forward-difference gimbal rates ``(theta_{k+1} - theta_k) / dt``, rad/s, shape
            (N, n), the last row repeated. With the gimbals moving linearly between samples these
            are the rates actually flown, and the rate constraint bounds them exactly.
        h: Momentum achieved ``f(theta_k)``, N m s, shape (N, 3).
        h_ref: Momentum requested ``h_k``, N m s, shape (N, 3).
        m: Singularity measure at each sample, shape (N,).
        constraint_violation: ``max_k |f(theta_k) - h_k|_inf``, N m s.
        status: IPOPT's return status (``"Solve_Succeeded"``), or a qpsteer status for a request
            rejected before solving (``"Outside_Envelope"``).
        success: IPOPT reported success.
        iterations: IPOPT iterations.
        solve_time: IPOPT wall time, s.
        objective: Final objective value.
        dt: Sample interval, s.
        rate_limit: The gimbal rate limit imposed, rad/s.
        build_time: Time to build the problem and the initial guess (including simulating a local
            law for the warm start), s.
        method: ``"ikp"`` (global) or ``"pointwise"``.
        maneuver: The maneuver name, if built from one.
        info: Other details (objective name, weights, initial guess used).
    """

    t: FloatArray
    theta: FloatArray
    theta_dot: FloatArray
    h: FloatArray
    h_ref: FloatArray
    m: FloatArray
    constraint_violation: float
    status: str
    success: bool
    iterations: int
    solve_time: float
    objective: float
    dt: float
    rate_limit: float
    build_time: float = 0.0
    method: str = "ikp"
    maneuver: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def min_m(self) -> float:
        """Smallest singularity measure along the path."""
        return float(np.min(self.m))

    @property
    def max_rate(self) -> float:
        """Largest gimbal rate magnitude, rad/s."""
        return float(np.max(np.abs(self.theta_dot)))

    @property
    def total_time(self) -> float:
        """Build (including warm start) plus solve time, s."""
        return self.build_time + self.solve_time

    def torque_error(self) -> FloatArray:
        r"""Torque error per sample interval, N m, shape (N, 3), the last row repeated.

        ``(h_ref[k+1] - h_ref[k]) / dt - (h[k+1] - h[k]) / dt``: the requested minus the delivered
        mean torque over each interval. It is of the order of ``constraint_violation / dt``: the
        momentum is exact at the samples, which is what attitude control integrates.
        """
        if self.t.size < 2:
            return np.zeros((self.t.size, 3))
        err = (np.diff(self.h_ref, axis=0) - np.diff(self.h, axis=0)) / self.dt
        return np.vstack([err, err[-1:]])

    def to_trajectory(self, array: CMGArray, hdot: ArrayLike | None = None, name: str = "ikp") -> Trajectory:
        """This result as a core :class:`~qpsteer.Trajectory` (for the plots and summary tables).

        Args:
            array: The CMG array it was solved for.
            hdot: Requested torque per sample, N m, shape (N, 3); default the forward differences of
                ``h_ref``. The trajectory's ``torque_error`` is ``hdot`` minus the delivered mean
                torque ``(h[k+1] - h[k]) / dt`` (see :meth:`torque_error`).
            name: The ``law`` label.

        The rates are split as a local law's would be: ``theta_dot_particular = J^+ J theta_dot``
        (row space of J) and ``theta_dot_null`` the rest.
        """
        from qpsteer.singularity import measure_gradient, null_projection, torque_projection

        N = self.t.size
        if hdot is None:
            ref = np.diff(self.h_ref, axis=0) / self.dt if N > 1 else np.zeros((0, 3))
            hd = np.vstack([ref, ref[-1:] if N > 1 else np.zeros((1, 3))])
        else:
            hd = np.asarray(hdot, dtype=float)
            if hd.shape != (N, 3):
                raise ShapeError(f"hdot must have shape ({N}, 3) N m, got {hd.shape}")
        delivered = np.diff(self.h, axis=0) / self.dt if N > 1 else np.zeros((0, 3))
        delivered = np.vstack([delivered, delivered[-1:] if N > 1 else np.zeros((1, 3))])
        J = array.jacobian(self.theta)
        particular = np.array([np.linalg.pinv(j) @ (j @ r) for j, r in zip(J, self.theta_dot, strict=True)])
        null = self.theta_dot - particular
        grads = np.array([measure_gradient(array, th) for th in self.theta])
        ok = self.success
        return Trajectory(
            t=self.t.copy(),
            theta=self.theta.copy(),
            theta_dot=self.theta_dot.copy(),
            theta_dot_particular=particular,
            theta_dot_null=null,
            h=self.h.copy(),
            hdot=hd,
            m=self.m.copy(),
            k=np.zeros(N),
            lam=np.zeros(N),
            torque_error=hd - delivered,
            null_projection=np.array([null_projection(g, j) for g, j in zip(grads, J, strict=True)]),
            torque_projection=np.array(
                [torque_projection(g, p) for g, p in zip(grads, particular, strict=True)]
            ),
            singular=self.m < 1e-9,
            fallback=np.zeros(N, dtype=bool),
            status="success" if ok else "failed",
            message=f"{name}: IPOPT {self.status} after {self.iterations} iterations, "
            f"constraint violation {self.constraint_violation:.2e} N m s",
            law=name,
            maneuver=self.maneuver,
            method="offline",
            t_end=float(self.t[-1]),
            wall_time=self.total_time,
            meta={"offline": self.method, "ipopt_status": self.status, "solve_time": self.solve_time},
        )


def _check_path(array: CMGArray, h_path: ArrayLike, dt: float) -> tuple[FloatArray, float]:
    h = np.asarray(h_path, dtype=float)
    if h.ndim != 2 or h.shape[1] != 3 or h.shape[0] < 2:
        raise ShapeError(f"h_path must have shape (N, 3) N m s with N >= 2, got {h.shape}")
    if not np.all(np.isfinite(h)):
        raise ParameterError("h_path must be finite (no NaN or inf)")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be a finite number > 0 s, got {dt!r}")
    return h, float(dt)


def _envelope_check(array: CMGArray, h: FloatArray, dt: float) -> None:
    """Raise :class:`InfeasibleProblemError` for a sample beyond the envelope's support function."""
    norms = np.linalg.norm(h, axis=1)
    for k in np.flatnonzero(norms > 0):
        radius = array.envelope_radius(h[k] / norms[k])
        if norms[k] > radius * (1 + 1e-12):
            raise InfeasibleProblemError(
                f"the momentum path leaves the envelope at sample {k} (t = {k * dt:.4g} s): "
                f"|h| = {norms[k]:.6g} N m s > {radius:.6g} N m s reachable along that direction",
                status="Outside_Envelope",
            )


def _times(N: int, dt: float) -> FloatArray:
    """Sample times ``k dt``, k = 0 ... N - 1, s."""
    return np.asarray(np.arange(N) * dt, dtype=np.float64)


def _resample(t_src: FloatArray, theta_src: FloatArray, t: FloatArray) -> FloatArray:
    """Linear interpolation per gimbal (held constant beyond the source's end)."""
    return np.column_stack([np.interp(t, t_src, theta_src[:, j]) for j in range(theta_src.shape[1])])


def warm_start_guess(
    array: CMGArray,
    h_path: FloatArray,
    dt: float,
    law: str,
    theta0: FloatArray | None = None,
    params: Mapping[str, Any] | None = None,
) -> tuple[FloatArray, Trajectory]:
    """Gimbal angles (N, n) from simulating local law ``law`` on the torque of ``h_path``.

    The torque is the piecewise-constant ``(h[k+1] - h[k]) / dt``; the run uses the continuous
    method with output every ``dt``. A run that ends early (``"mp"`` at a singular state) is held
    at its last angles for the remaining samples.
    """
    from qpsteer import laws
    from qpsteer.simulate import simulate

    N = h_path.shape[0]
    hdot = np.diff(h_path, axis=0) / dt
    t_end = (N - 1) * dt

    def request(t: float) -> FloatArray:
        return hdot[min(math.floor(t / dt + 1e-9), N - 2)]

    th0 = np.zeros(array.n) if theta0 is None else theta0
    traj = simulate(array, laws.get(law, **dict(params or {})), request, t_end=t_end, dt=dt, theta0=th0)
    return _resample(traj.t, traj.theta, _times(N, dt)), traj


def solve_ikp(
    array: CMGArray,
    h_path: ArrayLike,
    dt: float,
    theta0: ArrayLike | None = None,
    rate_limit: float = 2.0,
    objective: str = "maxmin",
    initial_guess: ArrayLike | Trajectory | str | None = "sr+null",
    solver_options: Mapping[str, Any] | None = None,
    *,
    rate_weight: float = 1e-3,
    barrier_weight: float = 1e-3,
    check_envelope: bool = True,
    warm_start_params: Mapping[str, Any] | None = None,
) -> OfflineResult:
    r"""Solve the global IKP for the momentum path ``h_path`` with IPOPT (CasADi ``Opti``).

    Args:
        array: The CMG array.
        h_path: Momentum samples ``h_k``, N m s, shape (N, 3), every ``dt``.
        dt: Sample interval, s.
        theta0: Initial gimbal angles, rad, shape (n,), fixed when given (then ``f(theta0)`` must
            equal ``h_path[0]``); free when None.
        rate_limit: Gimbal rate limit, rad/s: ``|theta_{k+1} - theta_k| <= rate_limit * dt``.
        objective: ``"maxmin"`` (maximise the smallest m^2, plus a small barrier) or ``"barrier"``
            (a log barrier on m^2 alone); both add ``rate_weight`` times the mean squared rate.
        initial_guess: A registered local-law name (default ``"sr+null"``: simulated on the path's
            torque, from ``theta0``), a core :class:`~qpsteer.Trajectory` (resampled), angles of
            shape (N, n) or (n,) (held), or ``"zeros"``.
        solver_options: IPOPT options overriding :data:`DEFAULT_IPOPT_OPTIONS` (``"tol"``,
            ``"max_iter"``, ``"print_level"`` ...; an ``"ipopt."`` prefix is accepted).
        rate_weight: Weight of the mean squared gimbal rate, s^2/rad^2 (times m^2 units).
        barrier_weight: Weight of the mean ``-log m^2`` barrier (for ``"barrier"``, 1000 times it
            is used, so the barrier dominates the rate penalty).
        check_envelope: Reject samples beyond the momentum envelope before solving.
        warm_start_params: Keyword parameters for the warm-start law.

    Returns:
        An :class:`OfflineResult` with ``success = True``.

    Raises:
        InfeasibleProblemError: The path leaves the envelope (``status = "Outside_Envelope"``, no
            solve), ``theta0`` does not give ``h_path[0]``, or IPOPT reports infeasibility
            (``status`` its return status, ``result`` the best iterate).
        SolverError: IPOPT failed otherwise (iteration limit, ...); ``result`` is the best iterate.
        ShapeError, ParameterError, UnknownNameError: Bad arguments.
    """
    wall = time.perf_counter()
    h, dt = _check_path(array, h_path, dt)
    N, n = h.shape[0], array.n
    if objective not in OBJECTIVES:
        raise UnknownNameError(f"unknown objective {objective!r}; valid: {', '.join(OBJECTIVES)}")
    for name, value in (
        ("rate_limit", rate_limit),
        ("rate_weight", rate_weight),
        ("barrier_weight", barrier_weight),
    ):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ParameterError(f"{name} must be a finite number >= 0, got {value!r}")
    if rate_limit <= 0:
        raise ParameterError(f"rate_limit must be > 0 rad/s, got {rate_limit!r}")
    th0 = None if theta0 is None else as_vector(theta0, n, "theta0", " rad")
    if check_envelope:
        _envelope_check(array, h, dt)
    kin = kinematics(array)
    if th0 is not None:
        gap = float(np.max(np.abs(kin.momentum_np(th0) - h[0])))
        if gap > 1e-9:
            raise InfeasibleProblemError(
                f"f(theta0) differs from h_path[0] by {gap:.3g} N m s: a fixed theta0 must give the "
                "path's first momentum sample",
                status="Inconsistent_Theta0",
            )
    guess, guess_label = _initial_guess(array, h, dt, th0, initial_guess, warm_start_params)

    opts = dict(DEFAULT_IPOPT_OPTIONS)
    for key, value in (solver_options or {}).items():
        opts[key.removeprefix("ipopt.")] = value
    t = _times(N, dt)

    opti = ca.Opti()
    free0 = th0 is None
    n_var = N if free0 else N - 1
    X = opti.variable(n, n_var)
    Theta = X if th0 is None else ca.horzcat(ca.DM(th0), X)
    Hv = kin.momentum.map(n_var)(X)
    opti.subject_to(ca.vec(Hv) == ca.vec(ca.DM((h if free0 else h[1:]).T)))
    step = Theta[:, 1:] - Theta[:, :-1]
    # A relative margin of RATE_MARGIN keeps IPOPT's constraint tolerance and bound relaxation
    # (about 1e-8 relative) from leaving flown rates a hair above the limit.
    lim = rate_limit * dt * (1.0 - RATE_MARGIN)
    opti.subject_to(opti.bounded(-lim, ca.vec(step), lim))
    m2v = kin.m2.map(n_var)(X)
    rate_cost = rate_weight * ca.sumsqr(step / dt) / (N - 1)
    barrier = -ca.sum2(ca.log(m2v)) / n_var
    guess_m2 = np.array([float(kin.m2(g)) for g in guess])
    s = None
    if objective == "maxmin":
        s = opti.variable()
        opti.subject_to(m2v >= s)
        if th0 is not None:
            opti.subject_to(s <= float(kin.m2(th0)))
        opti.minimize(-s + barrier_weight * barrier + rate_cost)
        opti.set_initial(s, 0.99 * float(np.min(guess_m2)))
    else:
        opti.minimize(1000.0 * barrier_weight * barrier + rate_cost)
    opti.set_initial(X, (guess if free0 else guess[1:]).T)
    opti.solver("ipopt", {"print_time": False, "error_on_fail": False}, opts)
    build_time = time.perf_counter() - wall
    t_solve = time.perf_counter()
    failed: Exception | None = None
    try:
        values = opti.solve_limited().value  # returns the last iterate on failure too
        stats = opti.stats()
    except RuntimeError as exc:  # Opti raises on an unsuccessful return status
        failed = exc
        values = opti.debug.value
        try:
            stats = opti.debug.stats()
        except RuntimeError:  # no iterate at all (an evaluation error before IPOPT could start)
            stats = {"return_status": "Solver_Exception", "success": False, "iter_count": 0}
    solve_time = time.perf_counter() - t_solve
    status = str(stats.get("return_status", "unknown"))
    theta_x = np.asarray(values(X), dtype=float).reshape(n, n_var).T
    theta = theta_x if th0 is None else np.vstack([th0, theta_x])
    result = _result(
        kin, t, theta, h, dt, rate_limit, status, failed is None and bool(stats.get("success", False)),
        int(stats.get("iter_count", 0)), solve_time,
        float(values(opti.f)), build_time,
        {"objective": objective, "rate_weight": rate_weight, "barrier_weight": barrier_weight,
         "initial_guess": guess_label, "ipopt_options": opts},
    )  # fmt: skip
    if failed is not None or not result.success:
        detail = f"({str(failed).splitlines()[-1]}) " if status == "Solver_Exception" and failed else ""
        msg = (
            f"IPOPT failed on the {N}-sample IKP: {status} after {result.iterations} iterations "
            f"{detail}"
            f"(constraint violation {result.constraint_violation:.3g} N m s); the best iterate is in .result"
        )
        cls = InfeasibleProblemError if status in INFEASIBLE_STATUSES else SolverError
        raise cls(msg, status=status, result=result)
    return result


def _result(
    kin: Any,
    t: FloatArray,
    theta: FloatArray,
    h_ref: FloatArray,
    dt: float,
    rate_limit: float,
    status: str,
    success: bool,
    iterations: int,
    solve_time: float,
    objective: float,
    build_time: float,
    info: dict[str, Any],
    method: str = "ikp",
) -> OfflineResult:
    N = theta.shape[0]
    h = np.asarray(kin.momentum.map(N)(theta.T)).T
    m = np.sqrt(np.maximum(np.asarray(kin.m2.map(N)(theta.T)).ravel(), 0.0))
    rates = np.diff(theta, axis=0) / dt
    rates = np.vstack([rates, rates[-1:]]) if N > 1 else np.zeros_like(theta)
    return OfflineResult(
        t=t,
        theta=theta,
        theta_dot=rates,
        h=h,
        h_ref=h_ref,
        m=m,
        constraint_violation=float(np.max(np.abs(h - h_ref))),
        status=status,
        success=success,
        iterations=iterations,
        solve_time=solve_time,
        objective=objective,
        dt=dt,
        rate_limit=rate_limit,
        build_time=build_time,
        method=method,
        info=info,
    )


def _initial_guess(
    array: CMGArray,
    h: FloatArray,
    dt: float,
    th0: FloatArray | None,
    guess: ArrayLike | Trajectory | str | None,
    params: Mapping[str, Any] | None,
) -> tuple[FloatArray, str]:
    N, n = h.shape[0], array.n
    if guess is None or (isinstance(guess, str) and guess == "zeros"):
        base = np.zeros((N, n)) if th0 is None else np.tile(th0, (N, 1))
        return base, "zeros" if th0 is None or not np.any(th0) else "theta0 held"
    if isinstance(guess, str):
        theta, _ = warm_start_guess(array, h, dt, guess, th0, params)
        return theta, f"law {guess}"
    if isinstance(guess, Trajectory):
        return _resample(guess.t, guess.theta, _times(N, dt)), f"trajectory {guess.law}"
    arr = np.asarray(guess, dtype=float)
    if arr.shape == (n,):
        return np.tile(arr, (N, 1)), "constant angles"
    if arr.shape != (N, n) or not np.all(np.isfinite(arr)):
        raise ShapeError(
            f"initial_guess angles must be finite with shape ({N}, {n}) or ({n},), got {arr.shape}"
        )
    return arr, "given angles"


def maneuver_path(maneuver: Maneuver, n_samples: int | None = None) -> tuple[FloatArray, FloatArray, float]:
    """Sample times (N,), momentum path (N, 3) and dt of a maneuver.

    ``h_k = f(theta0) + integral of hdot from 0 to t_k``, integrated exactly over the
    piecewise-constant segments, on the maneuver's ``dt`` grid or on ``n_samples`` equal intervals.
    """
    if n_samples is None:
        steps = round(maneuver.t_end / maneuver.dt)
    else:
        if not isinstance(n_samples, int) or n_samples < 2:
            raise ParameterError(f"n_samples must be an integer >= 2, got {n_samples!r}")
        steps = n_samples - 1
    dt = maneuver.t_end / steps
    t = _times(steps + 1, dt)
    h = np.tile(maneuver.array.momentum(maneuver.theta0), (t.size, 1))
    for seg in maneuver.segments:
        overlap = np.clip(t, seg.t_start, seg.t_end) - seg.t_start
        h += overlap[:, None] * np.asarray(seg.hdot)[None, :]
    return t, h, dt


#: Statuses of the checks made before solving: no initial guess can help with these.
_PRECHECK_STATUSES = ("Outside_Envelope", "Inconsistent_Theta0")

#: The local laws whose trajectories :func:`ikp_for_maneuver` tries as initial guesses, in order.
DEFAULT_WARM_STARTS = ("sr+null", "sr", "null")


def ikp_for_maneuver(
    maneuver: Maneuver,
    warm_start: str | Sequence[str] | None = DEFAULT_WARM_STARTS,
    n_samples: int | None = None,
    **kw: Any,
) -> OfflineResult:
    """Solve the global IKP for a maneuver's momentum path (see :func:`solve_ikp`).

    Args:
        maneuver: The maneuver; its array, ``theta0`` (fixed) and ``dt`` grid are used.
        warm_start: A registered local law simulated on the same path for the initial guess (its
            parameters from the problem file), a sequence of them tried in turn until IPOPT
            succeeds (default ``("sr+null", "sr", "null")``: from ``sr+null`` IPOPT reports local
            infeasibility on xy_axis and corner, from ``sr`` it solves), or None / ``"zeros"`` for
            zero angles. ``result.info["warm_start"]`` names the one that worked.
        n_samples: Number of samples (default ``t_end / dt + 1``, 301 for x_axis).
        **kw: Further :func:`solve_ikp` keywords (``rate_limit``, ``objective``, ...).

    Raises:
        SolverError: Every warm start failed; the error of the last one (``status``, ``result``).
    """
    _, h, dt = maneuver_path(maneuver, n_samples)
    kw.setdefault("theta0", maneuver.theta0)
    starts: list[str | None] = (
        [warm_start] if warm_start is None or isinstance(warm_start, str) else list(warm_start)
    )
    if not starts:
        raise ParameterError("warm_start must name at least one law")
    last: SolverError | None = None
    for start in starts:
        opts = dict(kw)
        if start is not None and start != "zeros":
            opts.setdefault("warm_start_params", maneuver.params_for(start))
        try:
            res = solve_ikp(maneuver.array, h, dt, initial_guess=start, **opts)
        except InfeasibleProblemError as exc:
            if exc.status in _PRECHECK_STATUSES:
                raise  # the path itself is infeasible: no initial guess helps
            last = exc
        except SolverError as exc:
            last = exc
        else:
            return replace(res, maneuver=maneuver.name, info={**res.info, "warm_start": start})
    if last is None:  # pragma: no cover - the loop runs at least once
        raise SolverError("no IKP solve was attempted")
    if isinstance(last.result, OfflineResult):
        last.result = _with_maneuver(last.result, maneuver.name)
    raise last


def _with_maneuver(res: OfflineResult, name: str) -> OfflineResult:
    from dataclasses import replace

    return replace(res, maneuver=name)
