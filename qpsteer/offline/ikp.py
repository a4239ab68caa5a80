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
trajectory of a local law (``"sr+null"``) simulated on the same path
(:mod:`qpsteer.offline.warm_start`); the solution is an :class:`OfflineResult`
(:mod:`qpsteer.offline.result`).
"""

from __future__ import annotations

import numbers
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector, real_array, real_number, reject_unknown, unit_vector
from qpsteer.errors import (
    InfeasibleProblemError,
    InputTypeError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    SolverError,
    UnknownNameError,
)
from qpsteer.maneuvers import MAX_IKP_SAMPLES, Maneuver
from qpsteer.model.array import CMGArray, check_array
from qpsteer.model.symbolic import SymbolicKinematics, kinematics
from qpsteer.offline.ikp_problem import ikp_opti
from qpsteer.offline.ipopt_options import DEFAULT_IPOPT_OPTIONS, ipopt_options
from qpsteer.offline.result import OfflineResult
from qpsteer.offline.warm_start import (
    DEFAULT_WARM_STARTS,
    applicable_starts,
    resolve_initial_guess,
    sample_times,
    solve_in_turn,
    warm_start_guess,
)
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT
from qpsteer.sim.simulator import Trajectory

__all__ = [
    "DEFAULT_IPOPT_OPTIONS",
    "DEFAULT_WARM_STARTS",
    "HESSIANS",
    "INFEASIBLE_STATUSES",
    "OBJECTIVES",
    "OfflineResult",
    "ikp_for_maneuver",
    "momentum_path",
    "solve_ikp",
    "warm_start_guess",
]

#: Objective names of :func:`solve_ikp`.
OBJECTIVES = ("maxmin", "barrier")
#: ``solve_ikp(hessian=...)``: the block Hessian of the Lagrangian, or CasADi's own (the reference).
HESSIANS = ("blocks", "casadi")


#: IPOPT return statuses reported as infeasibility (:class:`~qpsteer.errors.InfeasibleProblemError`).
INFEASIBLE_STATUSES = frozenset(
    {"Infeasible_Problem_Detected", "Restoration_Failed", "Not_Enough_Degrees_Of_Freedom"}
)


def check_path(h_path: ArrayLike, dt: Any, min_samples: int = 2) -> tuple[FloatArray, float]:
    """The momentum path as a finite (N, 3) float array and ``dt`` as a float > 0, or a named error.

    Raises:
        InputTypeError: ``h_path`` is not real numbers (strings, bools, complex, objects).
        ShapeError: ``h_path`` is ragged or not (N, 3) with N >= ``min_samples``.
        ParameterError: ``h_path`` has more than :data:`~qpsteer.maneuvers.MAX_IKP_SAMPLES` samples.
        NonFiniteError: ``h_path`` has NaN or inf.
        ParameterError: ``dt`` is not a finite real number > 0 (a bool or a string included).
    """
    h = real_array(h_path, "h_path", "shape (N, 3) N m s")
    if h.ndim != 2 or h.shape[1] != 3 or h.shape[0] < min_samples:
        raise ShapeError(f"h_path must have shape (N, 3) N m s with N >= {min_samples}, got {h.shape}")
    if h.shape[0] > MAX_IKP_SAMPLES:
        raise ParameterError(
            f"h_path has {h.shape[0]:,} samples; at most MAX_IKP_SAMPLES = {MAX_IKP_SAMPLES:,} (about 30 kB "
            "each at IPOPT's peak)"
        )
    if not np.all(np.isfinite(h)):
        raise NonFiniteError("h_path must be finite (no NaN or inf)")
    step = real_number(dt, "dt", unit=" s")
    if step <= 0 or not np.isfinite(step * (h.shape[0] - 1)):
        raise ParameterError(f"dt must be a finite number > 0 s (with a finite duration N dt), got {dt!r}")
    return h, step


def _envelope_check(array: CMGArray, h: FloatArray, dt: float) -> None:
    """Raise :class:`InfeasibleProblemError` for a sample beyond the envelope's support function."""
    for k in np.flatnonzero(np.any(h != 0.0, axis=1)):
        norm = unit_vector(h[k])[1]  # no overflow for |h| near the float maximum
        radius = array.envelope_radius(h[k])
        if norm > radius * (1 + 1e-12):
            raise InfeasibleProblemError(
                f"the momentum path leaves the envelope at sample {k} (t = {k * dt:.4g} s): "
                f"|h| = {norm:.6g} N m s > {radius:.6g} N m s reachable along that direction",
                status="Outside_Envelope",
            )


def _checked_options(
    objective: Any,
    rate_limit: Any,
    rate_weight: Any,
    barrier_weight: Any,
    check_envelope: Any,
    warm_start_params: Any,
) -> tuple[float, float, float]:
    """``(rate_limit, rate_weight, barrier_weight)`` of :func:`solve_ikp`, checked with its options."""
    if not isinstance(objective, str) or objective not in OBJECTIVES:
        raise UnknownNameError(f"unknown objective {objective!r}; valid: {', '.join(OBJECTIVES)}")
    limit = real_number(rate_limit, "rate_limit", unit=" rad/s")
    weights = real_number(rate_weight, "rate_weight"), real_number(barrier_weight, "barrier_weight")
    for name, value in zip(("rate_weight", "barrier_weight"), weights):
        if value < 0:
            raise ParameterError(f"{name} must be a finite number >= 0, got {value!r}")
    if limit <= 0:
        raise ParameterError(f"rate_limit must be > 0 rad/s, got {rate_limit!r}")
    if not isinstance(check_envelope, (bool, np.bool_)):
        raise ParameterError(f"check_envelope must be True or False, got {check_envelope!r}")
    if warm_start_params is not None and not isinstance(warm_start_params, Mapping):
        raise InputTypeError(
            f"warm_start_params must be a mapping or None, got {type(warm_start_params).__name__}"
        )
    return limit, weights[0], weights[1]


def _check_theta0(kin: SymbolicKinematics, th0: FloatArray, h: FloatArray) -> None:
    """Raise InfeasibleProblemError unless the fixed ``theta0`` gives the path's first momentum."""
    gap = float(np.max(np.abs(kin.momentum_np(th0) - h[0])))
    if gap > 1e-9:
        raise InfeasibleProblemError(
            f"f(theta0) differs from h_path[0] by {gap:.3g} N m s: a fixed theta0 must give the "
            "path's first momentum sample",
            status="Inconsistent_Theta0",
        )


def solve_ikp(
    array: CMGArray,
    h_path: ArrayLike,
    dt: float,
    theta0: ArrayLike | None = None,
    rate_limit: float = DEFAULT_RATE_LIMIT,
    objective: str = "maxmin",
    initial_guess: ArrayLike | Trajectory | str | None = "sr+null",
    solver_options: Mapping[str, Any] | None = None,
    *,
    rate_weight: float = 1e-3,
    barrier_weight: float = 1e-3,
    check_envelope: bool = True,
    warm_start_params: Mapping[str, Any] | None = None,
    hessian: str = "blocks",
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
        hessian: The Hessian of the Lagrangian IPOPT gets (:data:`HESSIANS`): ``"blocks"`` (the
            default: one sample's block mapped over the samples plus the rate cost's constant band;
            ``benchmarks/bench_ikp.py`` measures the gain) or ``"casadi"`` (CasADi's AD of the whole
            problem, the reference). Both are exact: IPOPT takes the same iterates to rounding.

    Returns:
        An :class:`OfflineResult` with ``success = True``.

    Raises:
        InfeasibleProblemError: The path leaves the envelope (``status = "Outside_Envelope"``, no
            solve), ``theta0`` does not give ``h_path[0]``, or IPOPT reports infeasibility
            (``status`` its return status, ``result`` the best iterate).
        SolverError: IPOPT failed otherwise (iteration limit, ...); ``result`` is the best iterate.
        InputTypeError: ``array`` is not a CMGArray, ``h_path`` (or an angle argument) is not real
            numbers, or ``solver_options`` / ``warm_start_params`` is not a mapping.
        ShapeError, NonFiniteError, ParameterError, UnknownNameError: Bad arguments: a ragged or
            non-finite path, ``dt`` not a finite number > 0 (numpy scalars are accepted, bools
            are not), a weight < 0, an unknown objective, or ``solver_options`` IPOPT rejects
            (unknown option, value out of range or of the wrong type: checked before the solve).

    Every argument is checked before CasADi sees it: no CasADi or numpy error escapes. A failed
    solve is a :class:`~qpsteer.errors.SolverError` whose ``status`` is IPOPT's return status and
    whose ``result`` is the best iterate as an :class:`OfflineResult` with ``success = False``.
    """
    wall = time.perf_counter()
    check_array(array)
    h, dt = check_path(h_path, dt)
    N, n = h.shape[0], array.n
    rate_limit, rate_weight, barrier_weight = _checked_options(
        objective, rate_limit, rate_weight, barrier_weight, check_envelope, warm_start_params
    )
    opts = ipopt_options(solver_options, DEFAULT_IPOPT_OPTIONS)
    if not isinstance(hessian, str) or hessian not in HESSIANS:
        raise UnknownNameError(f"hessian must be one of {', '.join(HESSIANS)}, got {hessian!r}")
    th0 = None if theta0 is None else as_vector(theta0, n, "theta0", " rad")
    if check_envelope:
        _envelope_check(array, h, dt)
    kin = kinematics(array)
    if th0 is not None:
        _check_theta0(kin, th0, h)
    guess, guess_label = resolve_initial_guess(array, h, dt, th0, initial_guess, warm_start_params)

    t = sample_times(N, dt)

    opti, X, hess = ikp_opti(kin, h, dt, th0, guess, rate_limit, rate_weight, barrier_weight, objective)
    n_var = X.shape[1]
    plugin = {
        "print_time": False,
        "error_on_fail": False,
        **({"hess_lag": hess} if hessian == "blocks" else {}),
    }
    opti.solver("ipopt", plugin, opts)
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


def momentum_path(maneuver: Maneuver, n_samples: int | None = None) -> tuple[FloatArray, FloatArray, float]:
    """Sample times (N,), momentum path (N, 3) and dt of a maneuver.

    ``h_k = f(theta0) + integral of hdot from 0 to t_k``, integrated exactly over the
    piecewise-constant segments, on the maneuver's ``dt`` grid or on ``n_samples`` equal intervals.

    Raises:
        InputTypeError: ``maneuver`` is not a :class:`~qpsteer.Maneuver`.
        ParameterError: ``n_samples`` is not an integer from 2 to
            :data:`~qpsteer.maneuvers.MAX_IKP_SAMPLES` (a bool included), or the maneuver's own grid
            has more samples than that.
    """
    check_maneuver(maneuver)
    if n_samples is None:
        steps = round(maneuver.t_end / maneuver.dt)
        if steps + 1 > MAX_IKP_SAMPLES:
            raise ParameterError(
                f"{maneuver.name}'s grid has {steps + 1:,} samples, more than MAX_IKP_SAMPLES = "
                f"{MAX_IKP_SAMPLES:,}: give n_samples"
            )
    else:
        if (
            isinstance(n_samples, (bool, np.bool_))
            or not isinstance(n_samples, numbers.Integral)
            or not 2 <= n_samples <= MAX_IKP_SAMPLES
        ):
            raise ParameterError(
                f"n_samples must be an integer from 2 to MAX_IKP_SAMPLES = {MAX_IKP_SAMPLES:,}, "
                f"got {n_samples!r}"
            )
        steps = int(n_samples) - 1
    dt = maneuver.t_end / steps
    t = sample_times(steps + 1, dt)
    h = np.tile(maneuver.array.momentum(maneuver.theta0), (t.size, 1))
    for seg in maneuver.segments:
        overlap = np.clip(t, seg.t_start, seg.t_end) - seg.t_start
        h += overlap[:, None] * np.asarray(seg.hdot)[None, :]
    return t, h, dt


#: The :func:`solve_ikp` keywords that :func:`ikp_for_maneuver` passes on.
_IKP_KEYWORDS = frozenset(
    {"theta0", "rate_limit", "objective", "solver_options", "rate_weight", "barrier_weight", "check_envelope",
     "warm_start_params", "hessian"}
)  # fmt: skip


def check_maneuver(maneuver: Any) -> Maneuver:
    """Return ``maneuver`` or raise :class:`~qpsteer.errors.InputTypeError` if it is not a Maneuver."""
    if not isinstance(maneuver, Maneuver):
        raise InputTypeError(
            f"maneuver must be a qpsteer.Maneuver (load_maneuver(...) or Maneuver.constant(...)), "
            f"got {type(maneuver).__name__}"
        )
    return maneuver


def ikp_for_maneuver(
    maneuver: Maneuver,
    warm_start: str | Sequence[str] | None = DEFAULT_WARM_STARTS,
    n_samples: int | None = None,
    **kw: Any,
) -> OfflineResult:
    """Solve the global IKP for a maneuver's momentum path (see :func:`solve_ikp`).

    Args:
        maneuver: The maneuver; its array, ``theta0`` (fixed), ``dt`` grid and ``rate_limit``
            (unless ``rate_limit=`` is given) are used.
        warm_start: A registered local law simulated on the same path for the initial guess (its
            parameters from the problem file), a sequence of them tried in turn until IPOPT
            succeeds (default :data:`~qpsteer.offline.warm_start.DEFAULT_WARM_STARTS`, ``("sr+null",
            "sr+lg", "sr", "null")``, less those that do not apply to the array), or None /
            ``"zeros"`` for zero angles. ``result.info["warm_start"]`` names the one that worked.
        n_samples: Number of samples (default ``t_end / dt + 1``, 301 for x_axis).
        **kw: Further :func:`solve_ikp` keywords (``rate_limit``, ``objective``, ...).

    Returns:
        The first successful result, with ``maneuver`` set.

    Raises:
        InputTypeError: ``maneuver`` is not a Maneuver.
        UnknownKeywordError: A keyword in ``kw`` that :func:`solve_ikp` does not take.
        InfeasibleProblemError: The path leaves the envelope (not retried with other warm starts).
        SolverError: Every warm start failed; the error of the last one (``status``, ``result``).
    """
    _, h, dt = momentum_path(maneuver, n_samples)
    reject_unknown(
        {k: v for k, v in kw.items() if k not in _IKP_KEYWORDS}, sorted(_IKP_KEYWORDS), "ikp_for_maneuver"
    )
    kw.setdefault("theta0", maneuver.theta0)
    kw.setdefault("rate_limit", maneuver.rate_limit)

    starts = applicable_starts(warm_start, maneuver.array, explicit=warm_start is not DEFAULT_WARM_STARTS)

    def solve(start: str | None) -> OfflineResult:
        opts = dict(kw)
        if start is not None and start != "zeros":
            opts.setdefault("warm_start_params", maneuver.params_for(start))
        return solve_ikp(maneuver.array, h, dt, initial_guess=start, **opts)

    try:
        res, start = solve_in_turn(starts, solve)
    except SolverError as exc:
        if isinstance(exc.result, OfflineResult):
            exc.result = replace(exc.result, maneuver=maneuver.name)
        raise
    return replace(res, maneuver=maneuver.name, info={**res.info, "warm_start": start})
