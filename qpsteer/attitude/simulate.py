r"""The closed loop: :func:`simulate_attitude`, a steering law inside an attitude controller.

At every control instant :math:`t_k = k\,\Delta t_c` (``control_dt``), as on a flight computer:

1. the controller reads the state and asks for the internal moment :math:`\tau_{cmd}` (N m, body);
2. the steering law is asked for the momentum rate that delivers it,
   :math:`\dot h_{req} = -\tau_{cmd} - \omega \times h` (:meth:`Spacecraft.request`), and returns
   the gimbal-rate command ``law.rates(array, theta, hdot_req, t_k)``;
3. the servo clips the command to its rate limit and holds it (zero-order hold) until
   :math:`t_{k+1}`, while the plant (:mod:`qpsteer.attitude.plant`) is integrated: RK4 at ``dt``
   (``method="rk4"``, ``control_dt`` a multiple of ``dt``) or a scipy adaptive method over the
   interval.

A sample is recorded at every :math:`t_k` up to ``t_end`` (the controller and the law are evaluated
at ``t_end`` too, for the record). Numerical trouble does not raise after t = 0: a law or controller
that raises a qpsteer error, an ``ArithmeticError`` or a ``LinAlgError``, an integrator that fails,
or a state that becomes non-finite ends the run ``"failed"`` with the samples so far and the message;
a command beyond ``max_rate`` or an exact law blocked at a singular Jacobian ends it
``"singular"`` (:func:`qpsteer.sim.sampled.blocked`, the rule of :func:`qpsteer.simulate`). At t = 0
these exceptions raise.
"""

from __future__ import annotations

import inspect
import math
import time
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_vector, integrator_tolerances, positive_number
from qpsteer.attitude.controllers import Controller
from qpsteer.attitude.plant import ADAPTIVE_METHODS, ExternalMoment, Plant
from qpsteer.attitude.quaternion import IDENTITY, as_quaternion, error_angle
from qpsteer.attitude.servo import GimbalServo, Servo
from qpsteer.attitude.spacecraft import Spacecraft
from qpsteer.attitude.trajectory import AttitudeTrajectory
from qpsteer.errors import (
    InputTypeError,
    NonFiniteError,
    ParameterError,
    SignatureError,
    TorqueRequestError,
    UnknownNameError,
)
from qpsteer.laws import get as get_law
from qpsteer.laws.protocol import SteeringLaw, Step, previewing
from qpsteer.model.array import locked_meta
from qpsteer.sim.sampled import LAW_FAILURES, blocked

__all__ = ["MAX_STEPS", "METHODS", "simulate_attitude"]

#: The most integration steps (``t_end / dt``) one run may take (about 20 minutes of RK4).
MAX_STEPS = 10_000_000

#: Every ``method=`` accepted: fixed-step RK4 and the scipy adaptive integrators.
METHODS = ("rk4", *ADAPTIVE_METHODS)


def _multiple(big: float, small: float, big_name: str, small_name: str) -> int:
    """``big / small`` as an int, or ParameterError when it is not one (to 1e-9 relative)."""
    ratio = big / small
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise ParameterError(
            f"{big_name} / {small_name} = {big!r} / {small!r} is more than MAX_STEPS = {MAX_STEPS} steps"
        )
    count = round(ratio)
    if count < 1 or abs(ratio - count) > 1e-9 * max(1.0, ratio):
        raise ParameterError(f"{big_name} = {big!r} s must be a multiple of {small_name} = {small!r} s")
    return int(count)


def _external(value: Any) -> ExternalMoment | None:
    """The external moment as a checked function of t, or None.

    A callable is checked at t = 0 (a wrong signature: SignatureError); after that, its exception
    (other than a time limit's) becomes a TorqueRequestError, its value is checked as a (3,) vector.
    """
    if value is None:
        return None
    if not callable(value):
        constant = as_vector(value, 3, "external_moment", " N m")
        return lambda t: constant
    try:
        signature = inspect.signature(value)
    except (TypeError, ValueError):  # no signature to read (some builtins): the call at t = 0 tells
        signature = None
    if signature is not None:
        try:
            signature.bind(0.0)
        except TypeError as exc:
            raise SignatureError(f"external_moment must be callable as f(t) (t in s): {exc}") from None

    def moment(t: float) -> FloatArray:
        try:
            result = value(t)
        except TimeoutError:
            raise
        except Exception as exc:
            raise TorqueRequestError(f"external_moment({t:g}) raised {type(exc).__name__}: {exc}") from exc
        return as_vector(result, 3, f"external_moment({t:g})", " N m")

    moment(0.0)
    return moment


def _law(law: Any) -> SteeringLaw:
    if isinstance(law, str):
        return get_law(law)
    if not isinstance(law, SteeringLaw):
        raise InputTypeError(f"law must be a SteeringLaw or a registered law name, got {type(law).__name__}")
    return law


class _Record:
    """The samples of one run, appended per control step."""

    def __init__(self) -> None:
        self.rows: dict[str, Any] = {  # lists (simulate_attitude appends) or arrays (the batch)
            name: []
            for name in (
                "t", "q", "q_ref", "omega", "torque_cmd", "torque", "theta", "theta_dot_cmd", "theta_dot",
                "theta_dot_null", "h", "hdot", "m", "k", "lam", "torque_error", "singular", "fallback",
                "bound_active", "iterations", "step_status", "body_momentum",
            )
        }  # fmt: skip

    def add(self, **values: Any) -> None:
        for name, value in values.items():
            self.rows[name].append(value)

    def add_step(self, step: Step) -> None:
        self.add(
            theta_dot_cmd=step.theta_dot, theta_dot_null=step.null, m=step.m, k=step.k, lam=step.lam,
            torque_error=step.torque_error, singular=step.singular, fallback=step.fallback,
            bound_active=step.bound_active, iterations=step.iterations, step_status=step.status,
        )  # fmt: skip


def _checked(
    spacecraft: Any, law: Any, controller: Any, servo: Any, method: Any, t_end: Any, control_dt: Any, dt: Any
) -> tuple[SteeringLaw, Servo, tuple[float, float, float, int, int]]:
    """The checked law and servo, and the time grid ``(t_end, control_dt, dt, substeps, samples)``.

    Raises the input errors of :func:`simulate_attitude` (its Raises section).
    """
    if not isinstance(spacecraft, Spacecraft):
        raise InputTypeError(f"spacecraft must be a Spacecraft, got {type(spacecraft).__name__}")
    law = _law(law)
    if not isinstance(controller, Controller):
        raise InputTypeError(
            "controller must be a qpsteer.attitude.Controller (QuaternionPD, EigenaxisSlew, MomentReference "
            f"or a subclass), got {type(controller).__name__}"
        )
    servo = GimbalServo() if servo is None else servo
    if not isinstance(servo, Servo):
        raise InputTypeError(f"servo must be a GimbalServo or IdealServo, got {type(servo).__name__}")
    if not isinstance(method, str) or method not in METHODS:
        raise UnknownNameError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    t_end = positive_number(t_end, "t_end", "s")
    control_dt = positive_number(control_dt, "control_dt", "s")
    dt = positive_number(dt, "dt", "s")
    if dt > control_dt * (1.0 + 1e-12):
        raise ParameterError(f"dt = {dt!r} s must not exceed control_dt = {control_dt!r} s")
    substeps = _multiple(control_dt, dt, "control_dt", "dt") if method == "rk4" else 1
    samples = _multiple(t_end, control_dt, "t_end", "control_dt")
    if samples * substeps > MAX_STEPS:
        raise ParameterError(
            f"t_end / dt = {samples * substeps} integration steps exceed MAX_STEPS = {MAX_STEPS}"
        )
    return law, servo, (t_end, control_dt, dt, substeps, samples)


def simulate_attitude(
    spacecraft: Spacecraft,
    law: SteeringLaw | str,
    controller: Controller,
    t_end: float,
    control_dt: float = 0.01,
    dt: float = 0.001,
    servo: Servo | None = None,
    q0: Any = IDENTITY,
    omega0: Any = None,
    theta0: Any = None,
    theta_dot0: Any = None,
    method: str = "rk4",
    rtol: float = 1e-9,
    atol: float = 1e-12,
    external_moment: Any = None,
    max_rate: float = 100.0,
) -> AttitudeTrajectory:
    """Fly ``controller`` with the steering ``law`` on ``spacecraft`` from ``t = 0`` to ``t_end``.

    Args:
        spacecraft: The body and its CMG array.
        law: A steering law, or a registered name (``qpsteer.laws.get(name)``). A stateful law is
            reset before the run.
        controller: An attitude controller (:mod:`qpsteer.attitude.controllers`); reset before the run.
        t_end: Duration, s, a multiple of ``control_dt``.
        control_dt: Sample time of the controller and the law (zero-order hold), s.
        dt: RK4 step, s: ``dt <= control_dt``, ``control_dt`` a multiple of it (ignored by the
            adaptive methods, which choose their own steps inside each control interval).
        servo: The gimbal servo; default ``GimbalServo()`` (40 1/s, 2 rad/s).
        q0: Initial attitude (4,), unit, scalar first, body to inertial.
        omega0: Initial body rate (3,), rad/s; default zero.
        theta0: Initial gimbal angles (n,), rad; default zero.
        theta_dot0: Initial actual gimbal rates (n,), rad/s; default zero.
        method: ``"rk4"`` or a :func:`scipy.integrate.solve_ivp` method (:data:`METHODS`).
        rtol: The adaptive methods' relative tolerance.
        atol: The adaptive methods' absolute tolerance.
        external_moment: None, a constant (3,) or a callable ``t -> (3,)``, N m, body frame.
        max_rate: A commanded rate beyond this (rad/s) ends the run ``"singular"``.

    Returns:
        The :class:`AttitudeTrajectory`, one sample per control instant.

    Raises:
        InputTypeError: ``spacecraft`` is not a Spacecraft, ``law`` not a law or a name,
            ``controller`` not a Controller, ``servo`` not a servo.
        ParameterError: ``t_end``, ``control_dt``, ``dt``, ``rtol``, ``atol`` or ``max_rate`` not a
            finite number > 0; ``rtol`` below 2.2e-14 or ``atol`` below 1e-100
            (:func:`~qpsteer._validate.integrator_tolerances`); ``dt > control_dt``; ``control_dt``
            not a multiple of ``dt`` (rk4) or ``t_end`` not a multiple of ``control_dt``; more than
            ``MAX_STEPS`` steps; ``q0`` not a unit quaternion.
        ShapeError, NonFiniteError: A malformed or non-finite ``q0``, ``omega0``, ``theta0``,
            ``theta_dot0`` or ``external_moment`` (a callable's value at t = 0).
        SignatureError: ``external_moment`` is a callable that cannot be called as ``f(t)``.
        TorqueRequestError: ``external_moment(0)`` raised (its exception is the ``__cause__``).
        UnknownNameError: An unknown law name or ``method``; and the law's or the controller's own
            error at t = 0 is raised as it is.
    """
    law, servo, grid = _checked(spacecraft, law, controller, servo, method, t_end, control_dt, dt)
    t_end, control_dt, dt, substeps, samples = grid
    rtol, atol = integrator_tolerances(rtol, atol)
    max_rate = positive_number(max_rate, "max_rate", "rad/s")
    array = spacecraft.array
    n = array.n
    zeros3, zerosn = np.zeros(3), np.zeros(n)
    x = np.concatenate(
        [
            as_quaternion(q0, "q0"),
            zeros3 if omega0 is None else as_vector(omega0, 3, "omega0", " rad/s"),
            zerosn if theta0 is None else as_vector(theta0, n, "theta0", " rad"),
            zerosn if theta_dot0 is None else as_vector(theta_dot0, n, "theta_dot0", " rad/s"),
        ]
    )
    q_initial = x[:4].copy()
    plant = Plant(spacecraft, servo, _external(external_moment))
    law.reset()
    controller.reset()
    preview = None
    if controller.hdot_preview(0.0, spacecraft) is not None:
        preview = lambda s: controller.hdot_preview(s, spacecraft)  # noqa: E731 - one use
    rec = _Record()
    status, message, error = "success", "", None
    start = time.perf_counter()
    with np.errstate(over="ignore", invalid="ignore"), previewing(law, preview):
        for k in range(samples + 1):
            t = t_end if k == samples else k * control_dt
            q, omega, theta, theta_dot = (v.copy() for v in plant.split(x))
            h, J = array.momentum_and_jacobian(theta)
            try:
                tau = as_vector(controller.torque(t, q, omega, h, spacecraft), 3, "controller torque", " N m")
                hdot = spacecraft.request(tau, omega, h)
                step = law.rates(array, theta, hdot, t)
            except LAW_FAILURES as exc:
                if k == 0:
                    raise
                status, message, error = (
                    "failed",
                    f"failed at t = {t:.4f} s: {type(exc).__name__}: {exc}",
                    exc,
                )
                break
            why = blocked(step, law, max_rate)
            command = servo.saturate(step.theta_dot)
            if servo.ideal and why is None:
                theta_dot = command
                x[7 + n :] = command
            ref = controller.reference(t)
            if plant.multibody:  # the rigid model's H = J_B omega + h is the trajectory's own formula
                delivered = plant.hub_moment(t, x, command)
                rec.add(body_momentum=spacecraft.body_momentum(omega, theta, theta_dot))
            else:
                delivered = spacecraft.internal_moment(omega, h, J @ theta_dot)
            rec.add(
                t=t, q=q, q_ref=q_initial if ref is None else np.asarray(ref, dtype=float), omega=omega,
                torque_cmd=tau, torque=delivered, theta=theta, theta_dot=theta_dot, h=h, hdot=hdot,
            )  # fmt: skip
            rec.add_step(step)
            if why is not None:
                status, message = "singular", f"stopped at t = {t:.4f} s: {why}"
                break
            if k == samples:
                break
            try:
                if method == "rk4":
                    x = plant.rk4(t, x, command, dt, substeps)
                else:
                    x = plant.adaptive(t, t + control_dt, x, command, method, rtol, atol)
                if not math.isfinite(sum(x.tolist())):  # a NaN or inf anywhere (or a sum past 1e308)
                    raise NonFiniteError("the state became non-finite")
            except LAW_FAILURES as exc:
                status, error = "failed", exc
                message = f"integration failed after t = {t:.4f} s: {type(exc).__name__}: {exc}"
                break
    return _pack(
        rec, spacecraft, law, controller, servo, method, status, message, error, start, control_dt, dt
    )


def _pack(
    rec: _Record,
    spacecraft: Spacecraft,
    law: SteeringLaw,
    controller: Controller,
    servo: Servo,
    method: str,
    status: str,
    message: str,
    error: BaseException | None,
    start: float,
    control_dt: float,
    dt: float,
) -> AttitudeTrajectory:
    rows = rec.rows
    arrays = {name: np.array(values, dtype=float) for name, values in rows.items() if name != "step_status"}
    if not rows["body_momentum"]:  # the rigid model: inertial_momentum() uses J_B omega + h
        del arrays["body_momentum"]
    if status == "success":
        message = f"reached t = {arrays['t'][-1]:.4f} s"
    return AttitudeTrajectory(
        error_angle=np.asarray(error_angle(arrays["q"], arrays["q_ref"]), dtype=float).reshape(-1),
        singular=arrays.pop("singular").astype(bool),
        fallback=arrays.pop("fallback").astype(bool),
        bound_active=arrays.pop("bound_active").astype(bool),
        iterations=arrays.pop("iterations").astype(np.int64),
        step_status=np.array(rows["step_status"], dtype=str),
        inertia=np.array(spacecraft.inertia),
        status=status,
        message=message,
        law=law.name,
        controller=repr(controller),
        method=method,
        error=error,
        wall_time=time.perf_counter() - start,
        meta={
            "control_dt": control_dt,
            "dt": dt,
            "servo": repr(servo),
            "law_params": law.params(),
            "cmg_inertia": None if spacecraft.cmg_inertia is None else spacecraft.cmg_inertia.params(),
            "has_reference": controller.reference(0.0) is not None,
            **locked_meta(spacecraft.array),
        },
        **arrays,
    )
