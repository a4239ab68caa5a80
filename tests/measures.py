"""Quantities the documentation quotes and the tests bound, each measured by one function here.

``docs/_facts.py``'s ``measure`` fact prints them in a sentence
(``<!-- fact: measure NAME [ARG ...] FMT -->``, :data:`MEASURES`); the tests assert their bounds on
the same functions, so the number a page quotes is the number a test checks. Arguments are strings,
as a fact gives them. Runs are cached per process.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

import qpsteer
from qpsteer.attitude import (
    ComputedTorqueServo,
    GimbalServo,
    IdealServo,
    MomentReference,
    QuaternionPD,
    Spacecraft,
    quaternion,
    simulate_attitude,
)
from qpsteer.laws.protocol import SteeringLaw, Step

INERTIA = np.diag([214.0, 201.0, 50.0])  # Valk et al. 2018, Table 2, kg m^2
BETA_VALK = math.degrees(math.acos(0.6))
VALK_H0 = 10.0  # N m s, Valk et al. Table 2
ELLIPTIC_HX = 2.0 * 0.6 * VALK_H0  # 12 N m s: the elliptic singular state along X (2 cos(beta) h0)
#: Gimbal and wheel inertias with every term non-zero (Valk's gimbal is massless), kg m^2.
CMG_INERTIA = (0.003, 0.004, 0.005, 0.02, 0.01)


def valk_spacecraft() -> Spacecraft:
    """Valk et al.'s body (Table 2) on their 53.13 deg pyramid of 10 N m s rotors."""
    return Spacecraft(INERTIA, qpsteer.pyramid(beta_deg=BETA_VALK, h0=VALK_H0))


class Program(SteeringLaw):
    """A prescribed gimbal-rate program theta_dot(t) = a sin(w t + p), ignoring the request."""

    name = "program"
    timed = True

    def __init__(self, amplitude: Any, frequency: Any, phase: Any) -> None:
        self.a, self.w, self.p = (np.asarray(v, float) for v in (amplitude, frequency, phase))

    def _step(self, array: Any, theta: Any, hdot: Any) -> Step:
        return self._step_at(array, theta, hdot, 0.0)

    def _step_at(self, array: Any, theta: Any, hdot: Any, t: float) -> Step:
        rates = self.a * np.sin(self.w * t + self.p)
        return Step(
            theta_dot=rates, particular=rates, null=np.zeros_like(rates), m=0.0, k=0.0,
            torque_error=hdot - array.jacobian(theta) @ rates,
        )  # fmt: skip


#: The servos of the conservation runs, by the name a fact gives.
SERVOS: dict[str, Callable[[], Any]] = {
    "gimbal": lambda: GimbalServo(bandwidth=40.0, rate_limit=2.0),
    "ideal": IdealServo,
}


@functools.cache
def program_run(
    servo: str, t_end: float, control_dt: float, dt: float, method: str = "rk4"
) -> tuple[Any, Any]:
    """Valk's body under a sinusoidal gimbal program with no external moment: (spacecraft, trajectory)."""
    sc = valk_spacecraft()
    law = Program([0.8, -0.5, 0.6, 0.3], [0.7, 1.1, 0.4, 1.9], [0.0, 1.0, 2.0, 0.5])
    traj = simulate_attitude(
        sc, law, MomentReference([0.0, 0.0, 0.0]), t_end, control_dt=control_dt, dt=dt,
        servo=SERVOS[servo](), omega0=[0.02, -0.01, 0.03], theta0=[0.3, -0.2, 0.1, 0.4], method=method,
    )  # fmt: skip
    if traj.status != "success":
        raise AssertionError(traj.message)
    return sc, traj


def momentum_drift(servo: str = "gimbal", dt: str = "0.002") -> float:
    """The largest drift of the inertial angular momentum over 100 s of the program, relative to |H(0)|."""
    sc, traj = program_run(servo, 100.0, 0.01, float(dt))
    H = sc.inertial_momentum(traj.q, traj.omega, traj.theta)
    return float(np.max(np.linalg.norm(H - H[0], axis=1)) / np.linalg.norm(H[0]))


def energy_work_residual() -> float:
    """How far the kinetic energy's change is from the gimbal torques' work, relative to the change.

    d/dt (1/2 w.J_B w) = -w.(J(theta) theta_dot). An ideal servo holds theta_dot = u_k over
    [t_k, t_k+1): the power is smooth inside each interval, so the trapezoid rule per interval (both
    ends with u_k) integrates it to O(dt^2).
    """
    sc, traj = program_run("ideal", 10.0, 0.002, 0.001)
    J = sc.array.jacobian(traj.theta)  # (N, 3, n)
    u = traj.theta_dot[:-1]
    left = -np.einsum("ni,nij,nj->n", traj.omega[:-1], J[:-1], u)
    right = -np.einsum("ni,nij,nj->n", traj.omega[1:], J[1:], u)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (left + right) * np.diff(traj.t))])
    change = energy_change(traj)
    return float(np.max(np.abs(change - work)) / np.max(np.abs(change)))


def energy_change(traj: Any) -> np.ndarray:
    """The body's kinetic energy at each sample less its first, J."""
    energy = 0.5 * np.einsum("ni,ij,nj->n", traj.omega, INERTIA, traj.omega)
    return np.asarray(energy - energy[0])


def linear_response(t: np.ndarray, phi0: float, wn: float, zeta: float) -> np.ndarray:
    """phi(t) of phi'' + 2 zeta wn phi' + wn^2 phi = 0 from (phi0, 0), underdamped."""
    wd = wn * math.sqrt(1 - zeta**2)
    return np.asarray(phi0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))


#: The 1 mrad step: gains, size and axis.
STEP_KP, STEP_KV, STEP_PHI0 = 7.0, 3.0, 1e-3


@functools.cache
def pd_step_run() -> Any:
    """A 1 mrad step under ``QuaternionPD(7, 3)`` on an ideal array (``mp`` at zero angles, 100 Hz)."""
    axis = np.array([1.0, 2.0, -3.0]) / math.sqrt(14.0)
    return simulate_attitude(
        valk_spacecraft(), "mp", QuaternionPD(STEP_KP, STEP_KV), 6.0, control_dt=0.01, dt=0.001,
        servo=IdealServo(), q0=quaternion.from_axis_angle(axis, STEP_PHI0),
    )  # fmt: skip


def pd_step_error(reading: str = "sqrt(kp/2)") -> float:
    """The step's largest distance from a linear response, per cent of the step.

    ``reading``: ``sqrt(kp/2)`` (wn = sqrt(kp/2), zeta = kv / (2 wn): the ``"inertia"`` form's
    linearisation) or ``sqrt(kp)`` (the other reading of the gains).
    """
    wn = {"sqrt(kp/2)": math.sqrt(STEP_KP / 2), "sqrt(kp)": math.sqrt(STEP_KP)}[reading]
    traj = pd_step_run()
    expected = np.abs(linear_response(traj.t, STEP_PHI0, wn, STEP_KV / (2 * wn)))
    return 100.0 * float(np.max(np.abs(traj.error_angle - expected))) / STEP_PHI0


@functools.cache
def offset_run(form: str) -> Any:
    """A 1 deg offset about X settling under ``QuaternionPD(7, 3, form=form)``, J_B = diag(214, 201, 500)."""
    array = qpsteer.pyramid(beta_deg=BETA_VALK, h0=VALK_H0)
    phi = math.radians(1.0)
    q0 = [math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0]
    sc = Spacecraft([214.0, 201.0, 500.0], array)
    pd_law = QuaternionPD(7.0, 3.0, form=form)
    return simulate_attitude(sc, "sr", pd_law, 8.0, q0=q0, servo=ComputedTorqueServo())


def offset_angle(traj: Any) -> np.ndarray:
    """The rotation about X at each sample, rad."""
    return np.asarray(2.0 * np.arctan2(traj.q[:, 1], traj.q[:, 0]))


def half_time(form: str) -> float:
    """When the 1 deg offset under ``form`` first reaches half of itself, s."""
    traj = offset_run(form)
    return float(traj.t[np.argmax(offset_angle(traj) <= math.radians(1.0) / 2)])


def overshoot(form: str) -> float:
    """The 1 deg offset's overshoot under ``form``, a fraction of the offset (0 without one)."""
    return max(0.0, -float(np.min(offset_angle(offset_run(form)))) / math.radians(1.0))


def pd(form: str, kp: str, kv: str, quantity: str) -> float:
    """A ``QuaternionPD`` form's linearised ``wn`` (rad/s) or ``zeta`` about X."""
    controller = QuaternionPD(float(kp), float(kv), form=form)
    value = {"wn": controller.natural_frequency, "zeta": controller.damping_ratio}[quantity]()
    return float(value[0])


@functools.cache
def _problem(name: str) -> Any:
    from qpsteer.attitude.problem import load_attitude_problem

    return load_attitude_problem(name)


@functools.cache
def closed_loop(problem: str, law: str, t_end: float | None = None, servo: str = "") -> Any:
    """An attitude problem flown by ``law`` (``t_end``: a shorter run; ``servo="ideal"``: no lag)."""
    from qpsteer.attitude.problem import run_problem

    p = _problem(problem)
    if t_end is not None:
        p = dataclasses.replace(p, t_end=t_end)
    if servo:
        p = dataclasses.replace(p, servo_type=servo, servo_params={})
    return run_problem(p, law)


@functools.cache
def open_loop(problem: str, law: str) -> Any:
    """The problem's array, law and first request open loop (``qpsteer.simulate``, at its control dt)."""
    p = _problem(problem)
    return qpsteer.simulate(
        p.array, p.law(law), p.maneuver.hdot(0.0), p.t_end, dt=p.control_dt, method="sampled"
    )


def open_loop_end(problem: str, law: str) -> float:
    """When the open-loop run of ``law`` ends, s."""
    return float(open_loop(problem, law).t[-1])


def servo_lag_ms(problem: str = "valk_x_clipped") -> float:
    """The area between the commanded and delivered moment over the first 0.2 s, over the step, ms.

    For a first-order servo's step response this is its time constant, 1 / bandwidth (the
    trapezoid rule on the control samples adds a little).
    """
    lagged = closed_loop(problem, "mp", 0.2)
    gap = lagged.torque_cmd[:, 0] - lagged.torque[:, 0]
    area = float(np.sum(0.5 * (gap[1:] + gap[:-1]) * np.diff(lagged.t)))
    return 1e3 * area / float(lagged.torque_cmd[0, 0])


def bandwidth_ms(problem: str = "valk_x_clipped") -> float:
    """1 / the problem's servo bandwidth, ms."""
    return 1e3 / float(_problem(problem).servo().bandwidth)


def reach_time(problem: str, law: str, share: str = "0.99") -> float:
    """When h_x first passes ``share`` of the elliptic singular state's 12 N m s, s (closed loop)."""
    traj = closed_loop(problem, law)
    return float(traj.t[np.argmax(traj.h[:, 0] >= float(share) * ELLIPTIC_HX)])


def first_clip(problem: str, law: str) -> float:
    """When the law's command first exceeds the problem's rate limit, s (closed loop)."""
    traj = closed_loop(problem, law)
    over = np.flatnonzero(np.max(np.abs(traj.theta_dot_cmd), axis=1) > _problem(problem).rate_limit)
    return float(traj.t[over[0]]) if over.size else math.nan


def final_moment(problem: str, law: str) -> float:
    """The delivered moment's magnitude at the run's last sample, N m (closed loop)."""
    return float(np.linalg.norm(closed_loop(problem, law).torque[-1]))


def body_turn(problem: str, law: str) -> float:
    """How far the body has turned from its start at the run's end, deg (closed loop)."""
    q = closed_loop(problem, law).q
    return math.degrees(2.0 * math.acos(min(1.0, abs(float(np.dot(q[0], q[-1]))))))


def slew_sizing(problem: str = "slew_60deg", quantity: str = "share") -> float:
    """The eigenaxis slew's sizing (the problem file's header states it).

    From rest with zero array momentum the total momentum stays zero: h = -J_B omega, along J_B e
    (e the eigenaxis), largest at the profile's peak body rate. ``quantity``: ``duration`` (the
    profile's, s), ``peak_momentum`` (|J_B e| times the peak rate, N m s), ``envelope`` (the
    array's envelope along it, N m s), ``share`` (the first over the second, per cent),
    ``peak_moment`` (|J_B e| times the peak body acceleration, N m).
    """
    p = _problem(problem)
    ctrl = p.controller()
    body = np.asarray(p.spacecraft.inertia) @ np.asarray(ctrl.axis)
    peak_h = -body * ctrl.peak_rate
    envelope = float(p.array.envelope_radius(peak_h))
    values = {
        "duration": float(ctrl.duration),
        "peak_momentum": float(np.linalg.norm(peak_h)),
        "envelope": envelope,
        "share": 100.0 * float(np.linalg.norm(peak_h)) / envelope,
        "peak_moment": float(np.linalg.norm(body)) * float(ctrl.accel_limit),
    }
    return values[quantity]


@functools.cache
def _capped(problem: str, law: str, lam_max: float) -> Any:
    """``law`` on ``problem`` with the problem's parameters but the null gain capped at ``lam_max``."""
    from qpsteer.attitude.problem import run_problem
    from qpsteer.attitude.summary import attitude_summary

    p = _problem(problem)
    params = {**p.maneuver.params_for(law), "lam_max": lam_max}
    traj = run_problem(p, qpsteer.laws.get(law, **params))
    return attitude_summary(traj, p.rate_limit, problem=p.name, h_ref=p.array.h_ref)


def null_cap(problem: str, law: str, lam_max: str, field: str) -> float:
    """A ``slew_summary.md`` field of ``law`` on ``problem`` with the null gain capped at ``lam_max``."""
    return float(_capped(problem, law, float(lam_max))[field])


def _value(text: str) -> Any:
    """A ``KEY=VALUE`` argument's value: None, an int, a float, or the text."""
    if text == "None":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


@functools.cache
def _mpc_run(maneuver: str, settings: tuple[tuple[str, Any], ...]) -> Any:
    man = qpsteer.load_maneuver(maneuver)
    law = qpsteer.laws.get("qp-mpc", **{**man.params_for("qp-mpc"), **dict(settings)})
    return man, qpsteer.simulate(man.array, law, man, method="sampled")


def mpc(maneuver: str, quantity: str, *settings: str) -> float:
    """``qp-mpc`` on a maneuver, sampled at its dt, with the maneuver's parameters and ``KEY=VALUE`` ones.

    ``quantity``: ``min_m``; ``torque_error`` (the integral of |torque error| over the held steps,
    N m s, as the ``mpc`` block gives it); ``max_rate_change`` (the largest change of a gimbal's
    rate from one step to the next, rad/s); ``box_until`` (the end of the first stretch of steps
    whose largest rate is at the rate limit, to 0.1 %: OSQP's answers sit a little inside it, s).
    """
    pairs = tuple((key, _value(value)) for key, _, value in (item.partition("=") for item in settings))
    man, traj = _mpc_run(maneuver, pairs)
    held = traj.theta_dot[:-1]
    if quantity == "min_m":
        return float(np.min(traj.m))
    if quantity == "torque_error":
        return float(np.sum(np.linalg.norm(traj.torque_error[:-1], axis=1)) * man.dt)
    if quantity == "max_rate_change":
        return float(np.max(np.abs(np.diff(held, axis=0))))
    if quantity == "box_until":
        at_box = np.max(np.abs(held), axis=1) >= man.rate_limit * (1.0 - 1e-3)
        first = int(np.argmax(at_box))
        last = first + int(np.argmin(at_box[first:])) if not at_box[first:].all() else len(at_box)
        return float(traj.t[last])
    valid = "min_m, torque_error, max_rate_change, box_until"
    raise ValueError(f"mpc: unknown quantity {quantity!r}; valid: {valid}")


@functools.cache
def _ikp_run(maneuver: str, settings: tuple[tuple[str, Any], ...]) -> tuple[Any, Any]:
    """``ikp_for_maneuver`` with ``settings``: (its result, None), or (the best iterate, the error)."""
    from qpsteer.errors import SolverError
    from qpsteer.offline import ikp_for_maneuver

    try:
        return ikp_for_maneuver(qpsteer.load_maneuver(maneuver), **dict(settings)), None
    except SolverError as exc:
        return exc.result, exc


def ikp(maneuver: str, quantity: str, *settings: str) -> Any:
    """The offline IKP of a maneuver with ``KEY=VALUE`` settings (``warm_start=zeros``, ``rate_limit=2.4``).

    ``quantity``: ``min_m``, ``iterations``, ``constraint_violation`` (N m s) of the result (of the
    best iterate when the solve fails), or ``status`` (IPOPT's).
    """
    pairs = tuple((key, _value(value)) for key, _, value in (item.partition("=") for item in settings))
    result, error = _ikp_run(maneuver, pairs)
    if quantity == "status":
        return error.status if error is not None else result.status
    if result is None:
        raise ValueError(f"ikp {maneuver} {settings}: no iterate to measure ({error})")
    return float(getattr(result, quantity))


@functools.cache
def pointwise_run(maneuver: str) -> Any:
    """The pointwise IKP (``solve_pointwise_ikp``) along a maneuver's momentum path, from its theta0."""
    from qpsteer.offline import momentum_path, solve_pointwise_ikp

    man = qpsteer.load_maneuver(maneuver)
    _, h, dt = momentum_path(man)
    return solve_pointwise_ikp(man.array, h, dt, theta0=man.theta0)


def pointwise(maneuver: str, quantity: str) -> float:
    """The pointwise IKP along a maneuver.

    ``quantity``: ``jumps`` (how many), ``first_jump`` (when the first is, s), ``max_residual``
    (of the n + 3 equations), ``max_step`` (the largest branch jump, rad), ``max_rate`` (its implied
    rate, rad/s), ``branch_low`` (the smallest m just before a jump: where a branch of maxima ends).
    """
    r = pointwise_run(maneuver)
    values = {
        "jumps": lambda: float(len(r.jumps)),
        "first_jump": lambda: float(r.jumps[0]["t"]),
        "max_residual": lambda: float(np.max(r.residual)),
        "max_step": lambda: max(j["step"] for j in r.jumps),
        "max_rate": lambda: max(j["rate"] for j in r.jumps),
        "branch_low": lambda: min(j["m_before"] for j in r.jumps),
    }
    return values[quantity]()


@functools.cache
def _law_run(maneuver: str, law: str) -> Any:
    """``law`` on a maneuver with its parameters, ``qpsteer.simulate``'s default (continuous) method."""
    man = qpsteer.load_maneuver(maneuver)
    return qpsteer.simulate(man.array, qpsteer.laws.get(law, **man.params_for(law)), man)


def path_gap(maneuver: str, law: str, other: str) -> float:
    """The largest gimbal-angle difference between two laws' runs at the sample times both have, rad.

    (A run that stops early ends with a sample at its stop, off the output grid.)
    """
    a, b = _law_run(maneuver, law), _law_run(maneuver, other)
    common, ia, ib = np.intersect1d(a.t, b.t, return_indices=True)
    if common.size < 2:
        raise ValueError(f"{law} and {other} on {maneuver} share fewer than two sample times")
    return float(np.max(np.abs(a.theta[ia] - b.theta[ib])))


@functools.cache
def _batch_x(law: str) -> Any:
    """``simulate_batch`` of ``law`` on the unit pyramid under 1 N m along X for 3 s (dt = 0.01 s)."""
    return qpsteer.simulate_batch(qpsteer.pyramid(), law, [[1.0, 0.0, 0.0]], 3.0)


def batch_reach(law: str, quantity: str) -> float:
    """A batched run along X on the unit pyramid: ``reach_singular``, ``reach_rate`` (fractions of the
    envelope), ``t_final`` (s), or ``t_rate`` (when the rates first pass 2 rad/s, s: the sampled run)."""
    if quantity == "t_rate":
        traj = qpsteer.simulate(qpsteer.pyramid(), law, [1.0, 0.0, 0.0], 3.0, 0.01, method="sampled")
        return float(traj.t[np.argmax(traj.max_rate > 2.0)])
    return float(getattr(_batch_x(law), quantity)[0])


def valk_escape(problem: str, law: str, below: str = "9") -> float:
    """How long ``law``'s moment on Valk's run ``problem`` stays below ``below`` N m between its burst
    and saturation, s (:func:`qpsteer.attitude.valk.escape_time`)."""
    from qpsteer.attitude.valk import escape_time

    return escape_time(closed_loop(problem, law), VALK_H0, float(below))


@functools.cache
def tumbling_run(servo: str) -> Any:
    """A 6 s tumbling run at 1 ms RK4 with every CMG inertia non-zero (``computed`` or ``gimbal`` servo)."""
    from qpsteer.attitude import CMGInertia

    array = qpsteer.pyramid(beta_deg=BETA_VALK, h0=VALK_H0)
    sc = Spacecraft([214.0, 201.0, 500.0], array, cmg_inertia=CMGInertia(*CMG_INERTIA))
    servo_cls = {"computed": ComputedTorqueServo, "gimbal": GimbalServo}[servo]
    return simulate_attitude(
        sc, "sr+null", MomentReference([-6.0, 3.0, 2.0]), 6.0, servo=servo_cls(rate_limit=None),
        omega0=[0.1, -0.05, 0.2], theta0=[0.3, -0.2, 1.0, 0.5],
    )  # fmt: skip


def tumbling_drift(servo: str = "computed") -> float:
    """The tumbling run's largest inertial-momentum drift, relative to |H(0)|."""
    H = tumbling_run(servo).inertial_momentum()
    return float(np.max(np.linalg.norm(H - H[0], axis=1)) / np.linalg.norm(H[0]))


def dsea_alpha(sigma_m: str) -> float:
    """DSEA's damping alpha at the smallest singular value ``sigma_m`` of A = J / h_ref (default law)."""
    return float(qpsteer.laws.get("dsea").alpha(float(sigma_m)))


class LateChatter(SteeringLaw):
    """Rate -1 on gimbal 1 until theta_1 = 0 (t = theta0_1), then bang-bang about it: a sliding mode."""

    name = "late-chatter"

    def _step(self, array: Any, theta: Any, hdot: Any) -> Step:
        x = np.zeros(array.n)
        x[0] = -1.0 if theta[0] > 0 else 1.0
        return Step(x, x, np.zeros(array.n), 1.0, 0.0, np.zeros(3))


#: The stall cases of docs/reliability.md: (law, request N m, t_end s, theta0 rad) on the unit pyramid.
STALL_CASES: dict[str, tuple[Any, list[float], float, list[float]]] = {
    "random1": ("qp-sr+null", [2.33, 0.52, 0.91], 6.0, [0.0] * 4),
    "random2": ("qp-sr+null", [1.55, 0.10, 1.96], 6.0, [0.0] * 4),
    "chatter": (LateChatter, [0.0, 0.0, 0.0], 100.0, [0.3, 0.0, 0.0, 0.0]),
}


@functools.cache
def stall_run(case: str) -> Any:
    """A continuous run of :data:`STALL_CASES` ``case`` that stalls (the stall budget ends it)."""
    law, hdot, t_end, theta0 = STALL_CASES[case]
    steer = law() if isinstance(law, type) else law
    return qpsteer.simulate(qpsteer.pyramid(), steer, hdot, t_end, theta0=theta0)


def stall(case: str, quantity: str) -> float:
    """A stall case's ``stalled_at`` (s) or ``thousand_evaluations`` (every law evaluation of the run,
    in thousands: the count before the stall moves with the integrator's step choices)."""
    meta = stall_run(case).meta
    if quantity == "thousand_evaluations":
        return float(meta["integrator_evaluations"]) / 1000.0
    return float(meta[quantity])


def busiest_interval() -> float:
    """The most law evaluations inside one output interval over the comparison laws on the three
    paper maneuvers (continuous method): how far the paper runs are from the stall budget."""
    most = 0.0
    for maneuver in ("x_axis", "xy_axis", "corner"):
        man = qpsteer.load_maneuver(maneuver)
        for law in qpsteer.laws.comparison_laws(man.array):
            if getattr(qpsteer.laws.get(law), "stateful", False):
                continue  # the continuous method refuses stateful laws
            most = max(most, float(_law_run(maneuver, law).meta["max_interval_evaluations"]))
    return most


@functools.cache
def batch_peak_mb(law: str = "sr+null", runs: str = "10000") -> float:
    """tracemalloc's peak, MB, of ``simulate_batch`` over ``runs`` runs of 3 s (301 samples) of
    ``law`` on the pyramid, without ``keep_steps``: requests of 1 N m along a fixed set of directions."""
    import tracemalloc

    n = int(runs)
    rng = np.random.default_rng(7)
    hdots = rng.normal(size=(n, 3))
    hdots /= np.linalg.norm(hdots, axis=1, keepdims=True)
    array = qpsteer.pyramid()
    tracemalloc.start()
    try:
        batch = qpsteer.simulate_batch(array, law, hdots, 3.0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    if int(batch.n_samples.min()) != 301:
        raise AssertionError("a run ended early: the peak would not be that of full runs")
    return peak / 1e6


@functools.cache
def pow_differs(low: str = "0.001", high: str = "1.2", count: str = "100001") -> float:
    """Per cent of ``count`` measures evenly spaced in [low, high] where libm's ``pow(m, 6)`` and
    the three products of :func:`qpsteer.laws.schedules.sixth_power` differ (by an ulp or so)."""
    from qpsteer.laws.schedules import sixth_power

    m = np.linspace(float(low), float(high), int(count))
    differ = sum(math.pow(x, 6.0) != sixth_power(x) for x in m.tolist())
    return 100.0 * differ / m.size


#: Measure name -> function of the fact's arguments (strings), returning what the fact formats
#: (a number, or a status).
MEASURES: dict[str, Callable[..., Any]] = {
    "momentum_drift": momentum_drift,
    "energy_work_residual": energy_work_residual,
    "pd_step_error": pd_step_error,
    "half_time": half_time,
    "overshoot": overshoot,
    "pd": pd,
    "open_loop_end": open_loop_end,
    "servo_lag_ms": servo_lag_ms,
    "bandwidth_ms": bandwidth_ms,
    "reach_time": reach_time,
    "first_clip": first_clip,
    "final_moment": final_moment,
    "body_turn": body_turn,
    "slew_sizing": slew_sizing,
    "null_cap": null_cap,
    "mpc": mpc,
    "ikp": ikp,
    "pointwise": pointwise,
    "path_gap": path_gap,
    "batch_reach": batch_reach,
    "valk_escape": valk_escape,
    "tumbling_drift": tumbling_drift,
    "dsea_alpha": dsea_alpha,
    "stall": stall,
    "busiest_interval": busiest_interval,
    "pow_differs": pow_differs,
    "batch_peak_mb": batch_peak_mb,
}
