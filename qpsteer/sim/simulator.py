r"""Integrate the gimbal kinematics :math:`\dot\theta = \mathrm{law}(\theta, \dot h(t))` under a law.

Two methods (``method=``):

``"continuous"`` (alias ``"dop853"``)
    The paper's set-up: the law is evaluated continuously inside an adaptive high-order
    Runge-Kutta integrator (scipy's DOP853 standing in for IMSL's Runge-Kutta-Verner 5(6) DIVPRK).
    A step ends at every output time (every ``dt``), so no step is longer than ``dt`` and each
    output sample is a step's end, where the integrator has already evaluated the law (its last
    stage): the recorded rates are that evaluation, not a second one at an interpolated state.
    Each constant-torque segment of a :class:`~qpsteer.maneuvers.Maneuver` is integrated
    separately, however short (shorter than ``dt`` too), so the switch is exact. A law whose rates
    depend on the previous step (``law.stateful``, e.g. an acceleration limit) is refused: inside
    Runge-Kutta stages its "previous step" would be another stage. (See :mod:`qpsteer.sim.continuous`.)
``"sampled"`` (alias ``"zoh"``)
    A flight computer's set-up: the law is evaluated once per ``dt`` and its rates are held
    (zero-order hold), so :math:`\theta_{k+1} = \theta_k + \Delta t\, \dot\theta_k` exactly. The
    request is sampled at the sample times, so a torque pulse between two samples is not seen.

**The time grid.** Samples are at ``0, dt, 2 dt, ...`` and at ``t_end``: when ``t_end`` is not a
multiple of ``dt`` the last step is shorter and ends exactly at ``t_end``. ``t_end`` and ``dt`` are
checked once (real numbers, not bools; finite, > 0; ``dt <= t_end``; at most
:data:`~qpsteer.maneuvers.MAX_SAMPLES` samples), before anything is allocated.

**Outcomes.** Like ``scipy.integrate.solve_ivp``, numerical trouble does not raise: the
:class:`Trajectory` ends early with ``status`` and ``message`` and keeps every sample computed
before. A run ends with ``status = "singular"`` when the law reaches a state it cannot leave: the
rates exceed ``max_rate`` (the pseudoinverse approaching a singular state whose singular direction
is along the request) or an exact law meets an exactly singular Jacobian that blocks the request.
It ends ``"failed"`` when the integrator stalls (chattering rates), or after ``t = 0`` the law fails
(an ``ArithmeticError``, ``LinAlgError`` or qpsteer error, such as ``MagnitudeError`` for a request
beyond the closed-form laws' range) or the request callable fails; ``Trajectory.error`` then holds
the exception. At ``t = 0`` the same failures raise. A ``TimeoutError`` (a time limit's alarm)
always passes through. Only a run whose last sample is at ``t_end`` is
``"success"``. No NaN or inf is ever stored in a Trajectory.

The inputs (``theta0``, the request) are checked once per call, and the law is called on its
validated path (its ``_step``, what :meth:`~qpsteer.laws.SteeringLaw.rates` calls after checking
its inputs). The diagnostics (:math:`\nabla m`, the null and torque projections) are computed for
all samples at once, after the run.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer import laws as _laws
from qpsteer._validate import FloatArray, as_vector, integrator_tolerances, positive_number, reject_unknown
from qpsteer.errors import MethodError, ParameterError, ShapeError, UnknownNameError
from qpsteer.laws.protocol import SteeringLaw, check_step, previewing
from qpsteer.maneuvers import MAX_SAMPLES, Maneuver, check_grid
from qpsteer.model.array import CMGArray
from qpsteer.sim.continuous import EVALUATIONS_PER_DT, STALL_EVALUATIONS, Evaluate, run_continuous
from qpsteer.sim.request import Request, RequestFailed, resolve_request
from qpsteer.sim.sampled import LAW_FAILURES, ProgressFn, Run, assemble, blocked, law_failed
from qpsteer.sim.trajectory import Trajectory

__all__ = [
    "EVALUATIONS_PER_DT", "MAX_SAMPLES", "METHODS", "STALL_EVALUATIONS", "TIME_TOL", "Trajectory",
    "law_evaluator", "resolve_law", "simulate",
]  # fmt: skip

#: Method names and their aliases.
METHODS = {"continuous": "continuous", "dop853": "continuous", "sampled": "sampled", "zoh": "sampled"}

#: Output times closer than this fraction of ``dt`` to a segment's ends count as those ends.
TIME_TOL = 1e-9
_EPS = float(np.finfo(float).eps)


def resolve_law(law: SteeringLaw | str) -> SteeringLaw:
    """``law``, or the registered law of that name (:func:`qpsteer.laws.get`)."""
    if isinstance(law, SteeringLaw):
        return law
    if isinstance(law, str):
        return _laws.get(law)
    raise ParameterError(f"law must be a SteeringLaw or a registered name, got {law!r}")


def law_evaluator(law: SteeringLaw, array: CMGArray) -> Evaluate:
    """The law as ``(theta, hdot, t) -> Step`` for inputs the simulator has checked.

    A law defined outside qpsteer has every Step checked (:func:`~qpsteer.laws.protocol.check_step`):
    what it returns is stored, and no NaN or inf may be.

    :meth:`SteeringLaw.rates` checks shapes and finiteness on every call; the simulator checks
    ``theta0`` and the request once, and its gimbal angles stay finite (finite rates, finite steps),
    so it calls the law's validated internal path ``_step_at`` directly, with the sample's or the
    Runge-Kutta stage's time t (s). A law that overrides ``rates`` itself is called through it,
    with t when its ``rates`` takes a ``t`` parameter (the protocol's), without it otherwise.
    """
    if type(law).rates is SteeringLaw.rates:
        evaluate: Evaluate = partial(law._step_at, array)
    elif "t" in inspect.signature(law.rates).parameters:
        evaluate = partial(law.rates, array)
    else:
        rates = law.rates
        evaluate = lambda theta, hdot, t: rates(array, theta, hdot)  # noqa: E731
    if type(law).__module__.split(".")[0] == "qpsteer":
        return evaluate  # qpsteer's laws: their Steps are held to the protocol by the tests
    name = getattr(law, "name", "") or type(law).__name__
    return lambda theta, hdot, t: check_step(evaluate(theta, hdot, t), array.n, name)


#: The largest gimbal turn of one sampled step, rad: beyond it (a dt of 1e300 s) the angles would
#: leave the float range and the kinematics fail; the run ends ``"failed"`` instead.
_ANGLE_STEP_MAX = 1e15


def time_grid(t_end: float, dt: float) -> tuple[list[float], float]:
    """The sample times ``0, dt, 2 dt, ..., t_end`` (s) and the time tolerance, s.

    The last time is ``t_end`` exactly: when ``t_end`` is not a multiple of ``dt`` (to within the
    tolerance, ``max(1e-9 dt, 16 eps t_end)``) it follows the last multiple, a shorter step later.
    """
    tol = max(TIME_TOL * dt, 16.0 * _EPS * t_end)
    n = math.floor(t_end / dt + 1e-9)
    grid = [i * dt for i in range(n + 1)]
    if t_end - grid[-1] > tol:
        grid.append(t_end)
    else:
        grid[-1] = t_end
    return grid, tol


def simulate(
    array: CMGArray,
    law: SteeringLaw | str,
    hdot: ArrayLike | Callable[[float], ArrayLike] | Maneuver,
    t_end: float | None = None,
    dt: float | None = None,
    theta0: ArrayLike | None = None,
    method: str = "continuous",
    *,
    max_rate: float = 100.0,
    rtol: float = 1e-9,
    atol: float = 1e-10,
    progress: ProgressFn | None = None,
    **unknown: Any,
) -> Trajectory:
    r"""Simulate the gimbal angles under ``law`` for a torque request ``hdot``.

    A stateful law (``law.stateful`` is True: its rates depend on the previous step's, as with
    the QP law's ``accel_limit``) runs only under ``method="sampled"``, where one evaluation is one
    control step; under ``"continuous"`` it raises :class:`~qpsteer.errors.MethodError`.

    **A callable request** is called once before the run, at ``t = 0``: a wrong signature raises
    :class:`~qpsteer.errors.SignatureError` (a ``TypeError``), an exception raised by the call
    :class:`~qpsteer.errors.TorqueRequestError` (a ``RuntimeError``, the callable's exception as
    ``__cause__``), a value that is not a finite (3,) vector ``ShapeError`` / ``NonFiniteError``.
    During the run, under both methods alike, the same failures do not raise: the run ends
    ``"failed"`` at that time, keeps its samples, says what happened in ``message``, and stores the
    named error (``TorqueRequestError`` with the callable's exception as ``__cause__``, or
    ``ShapeError`` / ``NonFiniteError``) as ``Trajectory.error``. The law's own failures after
    ``t = 0`` (``ArithmeticError``, ``LinAlgError``, a qpsteer error) end the run the same way. A
    ``TimeoutError`` (a time limit's alarm) passes through.

    Args:
        array: The CMG array.
        law: A :class:`~qpsteer.laws.SteeringLaw` or a registered name (``"sr+null"``).
        hdot: The request, N m: a constant of shape (3,), a callable ``t -> (3,)``, or a
            :class:`~qpsteer.maneuvers.Maneuver` (which also supplies ``t_end``, ``dt`` and
            ``theta0`` unless given here).
        t_end: Final time, s; the last sample is at ``t_end`` exactly (see the module).
        dt: Output interval (continuous) or control interval (sampled), s; default 0.01.
        theta0: Initial gimbal angles, rad, shape (n,); default zeros.
        method: ``"continuous"`` (the paper's adaptive DOP853) or ``"sampled"`` (zero-order hold).
        max_rate: Rates above this (rad/s) end the run as ``"singular"``: an unbounded
            pseudoinverse solution; 50 times the 2 rad/s hardware limit by default.
        rtol: Relative tolerance of the integrator (continuous method).
        atol: Absolute tolerance of the integrator, rad (continuous method).
        progress: Called as ``progress(t, t_end)`` as the run advances.
        **unknown: Rejected with :class:`~qpsteer.errors.UnknownKeywordError` (misspelled keywords).

    Returns:
        A :class:`Trajectory`; check ``status`` (it never raises for numerical trouble). For a
        continuous run ``meta`` holds ``integrator_evaluations``, ``integrator_steps`` and
        ``max_interval_evaluations`` (the most law evaluations inside one output interval), and a
        stalled one ``stalled_at`` (s).

    Raises:
        ShapeError, InputTypeError, NonFiniteError: Bad ``theta0`` or ``hdot`` (a callable's value
            at ``t = 0``, a maneuver segment's request).
        SignatureError: A callable ``hdot`` that cannot be called as ``hdot(t)``.
        TorqueRequestError: A callable ``hdot`` that raises at ``t = 0``.
        MagnitudeError: A maneuver segment's request beyond the physical range, or the law's
            check of the request at ``t = 0``.
        ParameterError: ``t_end``, ``dt``, ``max_rate``, ``rtol`` or ``atol`` not a finite number
            > 0 (bools are refused, numpy scalars accepted), ``rtol`` below
            :data:`~qpsteer._validate.RTOL_MIN` (2.2e-14), ``atol`` below
            :data:`~qpsteer._validate.ATOL_MIN` (1e-100 rad), ``dt > t_end``, more than
            :data:`~qpsteer.maneuvers.MAX_SAMPLES` samples, a bad ``array``, ``law`` or
            ``progress``.
        UnknownNameError: Unknown ``method`` or law name.
        MethodError: A stateful law under ``method="continuous"`` (use ``method="sampled"``).
        UnknownKeywordError: A misspelled keyword.
    """
    reject_unknown(unknown, ["max_rate", "rtol", "atol", "progress"], "simulate()")
    if not isinstance(array, CMGArray):
        raise ParameterError(f"array must be a CMGArray, got {type(array).__name__}")
    if not isinstance(method, str) or method not in METHODS:
        raise UnknownNameError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    kind = METHODS[method]
    steer = resolve_law(law)
    if kind == "continuous" and getattr(steer, "stateful", False):
        raise MethodError(
            f"law {steer.name!r} is stateful (its rates depend on the previous step, e.g. an "
            "acceleration limit), so the continuous method would apply that to Runge-Kutta stages; "
            'use method="sampled"'
        )
    man = hdot if isinstance(hdot, Maneuver) else None
    t_end, dt, theta0 = _maneuver_defaults(man, array, t_end, dt, theta0)
    if t_end is None:
        raise ParameterError("t_end is required unless hdot is a Maneuver")
    t_end, dt = check_grid(t_end, 0.01 if dt is None else dt)
    max_rate = positive_number(max_rate, "max_rate", "rad/s")
    rtol, atol = integrator_tolerances(rtol, atol, "rad")
    if progress is not None and not callable(progress):
        raise ParameterError(f"progress must be callable as progress(t, t_end) or None, got {progress!r}")
    th0 = np.zeros(array.n) if theta0 is None else as_vector(theta0, array.n, "theta0", " rad")
    request = resolve_request(hdot, t_end)
    grid, tol = time_grid(t_end, dt)
    evaluate = law_evaluator(steer, array)
    steer.reset()
    none = np.zeros(3)
    wall = time.perf_counter()
    # A law that plans ahead (qp-mpc) is given the request to come (none after t_end: the run ends).
    try:
        with previewing(steer, lambda s: request.at(s) if s <= t_end else none):
            if kind == "continuous":
                run = run_continuous(evaluate, steer, request, grid, tol, th0, max_rate, rtol, atol, progress)
            else:
                run = _run_sampled(evaluate, steer, request, grid, dt, th0, max_rate, progress)
    finally:
        steer.reset()
    traj = assemble(array, steer.name, run, t_end)
    traj.law = steer.name
    traj.maneuver = man.name if man is not None else ""
    traj.method = kind
    traj.t_end = t_end
    traj.wall_time = time.perf_counter() - wall
    if progress is not None:
        progress(float(traj.t[-1]), t_end)
    return traj


def _maneuver_defaults(
    man: Maneuver | None, array: CMGArray, t_end: Any, dt: Any, theta0: Any
) -> tuple[Any, Any, Any]:
    """``t_end``, ``dt`` and ``theta0``, each the maneuver's where not given (unchanged without one).

    Raises:
        ShapeError: The maneuver is for another number of CMGs.
    """
    if man is None:
        return t_end, dt, theta0
    if man.array.n != array.n:
        raise ShapeError(f"maneuver {man.name!r} is for {man.array.n} CMGs, the array has {array.n}")
    return (
        man.t_end if t_end is None else t_end,
        man.dt if dt is None else dt,
        man.theta0 if theta0 is None else theta0,
    )


def _run_sampled(
    evaluate: Evaluate,
    law: SteeringLaw,
    request: Request,
    grid: list[float],
    dt: float,
    theta0: FloatArray,
    max_rate: float,
    progress: ProgressFn | None,
) -> Run:
    """Zero-order hold: one law evaluation per sample, the Step applied until the next sample.

    Every step is ``dt`` long but the last, which ends at ``grid[-1] = t_end``. The last sample's
    Step is the law at the final state (the command the next step would apply).
    """
    run = Run()
    last = len(grid) - 1
    every = max(1, last // 20)
    t_end = grid[-1]
    # The last step: t_end - grid[-2] when t_end is not a multiple of dt, else exactly dt.
    final = t_end - grid[-2]
    final = dt if abs(final - dt) <= TIME_TOL * dt else final
    # The first evaluation is outside the error handling: a law that fails at t = 0 raises.
    th, hd = theta0, request.first
    step = evaluate(th, hd, 0.0)
    try:
        for i, t in enumerate(grid):
            if i > 0:
                hd = request.at(t)
                step = evaluate(th, hd, t)
            run.add(t, th, hd, step)
            reason = blocked(step, law, max_rate)
            if reason is not None:
                return run.end("singular", f"{law.name}: stopped at t = {t:.4f} s: {reason}")
            if i == last:
                break
            h = dt if i + 1 < last else final
            if h > _ANGLE_STEP_MAX:  # only absurd grids: rate x dt could leave the float range
                peak = max(map(abs, step.theta_dot.tolist()))
                if h * peak > _ANGLE_STEP_MAX:
                    return run.end(
                        "failed",
                        f"{law.name}: stopped at t = {t:.4g} s: a step of {peak:.3g} rad/s held for "
                        f"dt = {h:.3g} s turns a gimbal by more than {_ANGLE_STEP_MAX:g} rad",
                    )
            th = th + h * step.theta_dot
            if progress is not None and i % every == 0:
                progress(t, t_end)
    except RequestFailed as exc:
        return run.end("failed", f"{law.name}: {exc.error}", exc.error)
    except TimeoutError:  # a time limit's alarm (qpsteer's RunTimeoutError too) is the caller's
        raise
    except LAW_FAILURES as exc:
        return law_failed(run, law.name, exc)
    return run.end("success", f"{law.name}: reached t_end = {t_end:g} s")
