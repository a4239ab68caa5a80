"""Closed-loop attitude problems as data: ``problems/attitude/*.toml`` loaded into :class:`AttitudeProblem`.

An attitude problem file is a maneuver file's array, gimbal and law part (:mod:`qpsteer.maneuvers`:
``[array]``, ``theta0``, ``rate_limit``, ``[laws.NAME]``, read by the same code, with the same
errors) plus the spacecraft, its servos, its controller and the loop's timing::

    name = "slew_60deg"
    description = "..."
    source = "where the numbers come from"
    t_end = 20.0            # s
    control_dt = 0.01       # s, controller and steering law (zero-order hold)
    dt = 0.001              # s, RK4 step of the plant
    theta0 = [0.0, 0.0, 0.0, 0.0]   # rad
    rate_limit = 2.0        # rad/s: the servo clips to it, figures draw it, the QP box is it

    [array]                 # as in a maneuver file
    type = "pyramid"
    beta_deg = 54.73
    h0 = 10.0

    [spacecraft]
    inertia = [214.0, 201.0, 50.0]   # kg m^2: principal moments, or [[...], [...], [...]]

    [servo]
    type = "first-order"    # GimbalServo(bandwidth, rate_limit, accel_limit), or "ideal"
    bandwidth = 40.0        # 1/s
    accel_limit = 50.0      # rad/s^2, optional

    [controller]
    type = "pd"             # or "moment-reference", "eigenaxis" (keys: CONTROLLER_KEYS)
    kp = 7.0
    kv = 3.0

    [initial]
    q0 = [1.0, 0.0, 0.0, 0.0]   # scalar first, body to inertial
    omega0 = [0.0, 0.0, 0.0]    # rad/s

The servo has no ``rate_limit`` key: the problem's ``rate_limit`` is its limit (one fact in one
place). A malformed file raises :class:`~qpsteer.errors.ProblemFileError` naming the file and the
key (``'controller.kp'``, ``'array.h0'``, ``'laws.qp_sr'``, ...).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from qpsteer import laws
from qpsteer._problem_reader import Reader, parse_toml, read_toml, shipped_files, shipped_path
from qpsteer._validate import FloatArray, check_request
from qpsteer.attitude.controllers import Controller, MomentReference, QuaternionPD
from qpsteer.attitude.eigenaxis import EigenaxisSlew
from qpsteer.attitude.servo import GimbalServo, IdealServo, Servo
from qpsteer.attitude.simulate import simulate_attitude
from qpsteer.attitude.spacecraft import Spacecraft
from qpsteer.attitude.trajectory import AttitudeTrajectory
from qpsteer.errors import ProblemFileError, QpsteerError
from qpsteer.maneuvers import MAX_SAMPLES, Maneuver, Segment, parse_maneuver
from qpsteer.model.array import CMGArray

__all__ = [
    "CONTROLLER_KEYS",
    "AttitudeProblem",
    "attitude_problem_path",
    "builtin_attitude_problems",
    "load_attitude_problem",
    "loads_attitude_problem",
    "run_problem",
]

_TOP_KEYS = {
    "name", "description", "source", "note", "t_end", "control_dt", "dt", "theta0", "rate_limit",
    "array", "laws", "spacecraft", "servo", "controller", "initial",
}  # fmt: skip

#: The keys each ``[controller]`` type takes besides ``type``, and how each is read. ``angle_deg``
#: (degrees) becomes the slew's ``angle`` (rad); an eigenaxis slew starts from ``[initial] q0``. The
#: eigenaxis ``rate_limit`` and ``accel_limit`` are the reference's body rate (rad/s) and angular
#: acceleration (rad/s^2), not the gimbals'.
CONTROLLER_KEYS: dict[str, dict[str, str]] = {
    "pd": {"kp": "gain", "kv": "gain", "q_ref": "quaternion", "form": "string"},
    "moment-reference": {"moment": "vector3", "t_end": "number"},
    "eigenaxis": {
        "axis": "vector3", "angle_deg": "number", "rate_limit": "number", "accel_limit": "number",
        "kp": "gain", "kv": "gain", "t_start": "number", "feedforward": "bool", "form": "string",
    },
}  # fmt: skip

#: The keys each ``[controller]`` type requires.
_REQUIRED = {
    "pd": (),
    "moment-reference": ("moment",),
    "eigenaxis": ("axis", "angle_deg", "rate_limit", "accel_limit"),
}

_CONTROLLERS: dict[str, Callable[..., Controller]] = {
    "pd": QuaternionPD,
    "moment-reference": MomentReference,
    "eigenaxis": EigenaxisSlew,
}

_SERVOS = {"first-order": {"bandwidth", "accel_limit"}, "ideal": set()}


@dataclass(frozen=True)
class AttitudeProblem:
    """A closed-loop attitude problem: spacecraft, array, servo, controller, timing, initial state.

    Attributes:
        name: Short identifier (the file stem for built-in problems).
        maneuver: The array, ``theta0`` (rad), ``rate_limit`` (rad/s) and law tables as a
            :class:`~qpsteer.maneuvers.Maneuver` (``dt`` = ``control_dt``), whose request is the
            law's closed-loop request at t = 0 (N m), held: for a moment reference from rest the
            open-loop counterpart ``hdot = -moment``; what a first-step check evaluates.
        spacecraft: The rigid body with the array (:class:`~qpsteer.attitude.Spacecraft`).
        controller_type: A key of :data:`CONTROLLER_KEYS`.
        controller_params: Its keyword parameters (angles converted: ``angle_deg`` -> ``angle``, rad).
        servo_type: ``"first-order"`` or ``"ideal"``.
        servo_params: Its keyword parameters besides the rate limit.
        t_end: Final time, s.
        control_dt: Controller and steering-law interval, s.
        dt: Plant integration step, s.
        q0: Initial attitude (4,), scalar first, body to inertial.
        omega0: Initial body rate, rad/s, (3,).
        description: What the problem tests.
        source_text: Where its numbers come from.
        path: The file it was loaded from, if any.
    """

    name: str
    maneuver: Maneuver
    spacecraft: Spacecraft
    controller_type: str
    controller_params: dict[str, Any]
    servo_type: str
    servo_params: dict[str, Any]
    t_end: float
    control_dt: float
    dt: float
    q0: FloatArray
    omega0: FloatArray
    description: str = ""
    source_text: str = ""
    path: Path | None = field(default=None)

    @property
    def array(self) -> CMGArray:
        """The CMG array (:class:`~qpsteer.CMGArray`)."""
        return self.maneuver.array

    @property
    def theta0(self) -> FloatArray:
        """Initial gimbal angles, rad, (n,)."""
        return self.maneuver.theta0

    @property
    def rate_limit(self) -> float:
        """The gimbal rate limit, rad/s."""
        return self.maneuver.rate_limit

    def with_array(self, array: CMGArray) -> AttitudeProblem:
        """The same problem flown with another CMG array (``--array``): its body, servo, controller.

        Raises:
            ParameterError: ``theta0`` is not zero and does not fit the new array
                (:meth:`~qpsteer.Maneuver.with_array`).
        """
        maneuver = self.maneuver.with_array(array)
        return replace(self, maneuver=maneuver, spacecraft=Spacecraft(self.spacecraft.inertia, array))

    def controller(self) -> Controller:
        """A new controller instance (controllers may keep state between steps)."""
        return _CONTROLLERS[self.controller_type](**self.controller_params)

    def servo(self) -> Servo:
        """A new servo with the problem's rate limit."""
        if self.servo_type == "ideal":
            return IdealServo(rate_limit=self.rate_limit)
        return GimbalServo(rate_limit=self.rate_limit, **self.servo_params)

    def law(self, name: str) -> laws.SteeringLaw:
        """The registered law ``name`` with this problem's ``[laws.NAME]`` parameters (and rate limit).

        Raises:
            UnknownNameError: ``name`` is not a registered law.
        """
        return laws.get(name, **self.maneuver.params_for(name))


def run_problem(problem: AttitudeProblem, law: str | laws.SteeringLaw) -> AttitudeTrajectory:
    """Simulate ``problem`` in closed loop under ``law`` (a name or an instance).

    A name gets the problem's law parameters (:meth:`AttitudeProblem.law`); the controller and the
    servo are new instances. ``traj.meta`` gets ``problem`` (the name) and ``has_reference``
    (whether the controller has a reference attitude to settle to).
    """
    steering = problem.law(law) if isinstance(law, str) else law
    controller = problem.controller()
    traj = simulate_attitude(
        problem.spacecraft,
        steering,
        controller,
        problem.t_end,
        control_dt=problem.control_dt,
        dt=problem.dt,
        servo=problem.servo(),
        q0=problem.q0,
        omega0=problem.omega0,
        theta0=problem.theta0,
    )
    traj.meta["problem"] = problem.name
    traj.meta["has_reference"] = controller.reference(0.0) is not None
    return traj


def _multiple(big: float, small: float) -> bool:
    """``big`` is a whole multiple of ``small`` to 1e-9 relative (what simulate_attitude requires)."""
    ratio = big / small
    return round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio)


def _gain(r: Reader, key: str) -> float | FloatArray:
    if isinstance(r.data.get(key), list):
        return r.matrix(key)
    return r.number(key, positive=True)


def _controller(r: Reader, q0: FloatArray) -> tuple[str, dict[str, Any]]:
    kind = r.string("type")
    if kind not in CONTROLLER_KEYS:
        raise r.fail("type", f"one of {', '.join(map(repr, CONTROLLER_KEYS))}", kind)
    keys = CONTROLLER_KEYS[kind]
    r.only(set(keys) | {"type"})
    for key in _REQUIRED[kind]:
        if key not in r.data:
            raise r.fail(key, f"a value (missing; type {kind!r} requires {', '.join(_REQUIRED[kind])})")
    params: dict[str, Any] = {}
    for key, how in keys.items():
        if key not in r.data:
            continue
        if how == "gain":
            params[key] = _gain(r, key)
        elif how == "vector3":
            params[key] = r.vector(key, 3)
        elif how == "quaternion":
            params[key] = r.vector(key, 4)
        elif how == "string":
            params[key] = r.string(key)
        elif how == "bool":
            if not isinstance(r.data[key], bool):
                raise r.fail(key, "true or false", r.data[key])
            params[key] = r.data[key]
        else:
            params[key] = r.number(key)
    if "angle_deg" in params:
        params["angle"] = float(np.radians(params.pop("angle_deg")))
    if kind == "eigenaxis":
        params["q_start"] = q0
    try:
        _CONTROLLERS[kind](**params)
    except QpsteerError as exc:
        raise ProblemFileError(f"{r.path}: table 'controller' (type {kind!r}): {exc}") from exc
    return kind, params


def _servo(r: Reader, rate_limit: float) -> tuple[str, dict[str, Any]]:
    kind = r.string("type", "first-order")
    if kind not in _SERVOS:
        raise r.fail("type", "'first-order' or 'ideal'", kind)
    r.only(_SERVOS[kind] | {"type"})
    params = {k: r.number(k, positive=True) for k in sorted(_SERVOS[kind]) if k in r.data}
    if kind == "first-order":
        GimbalServo(rate_limit=rate_limit, **params)  # the reader has checked every value
    return kind, params


def _parse_problem(path: str, data: dict[str, Any], default_name: str) -> AttitudeProblem:
    top = Reader(path, data)
    top.only(_TOP_KEYS)
    t_end = top.number("t_end", positive=True)
    control_dt = top.number("control_dt", 0.01, positive=True)
    dt = top.number("dt", 0.001, positive=True)
    if control_dt > t_end:
        raise top.fail("control_dt", f"a number <= t_end = {t_end}", control_dt)
    if dt > control_dt:
        raise top.fail("dt", f"a number <= control_dt = {control_dt}", dt)
    if t_end / dt > MAX_SAMPLES:
        raise top.fail("dt", f"t_end / dt <= MAX_SAMPLES = {MAX_SAMPLES:,} steps (t_end = {t_end})", dt)
    if not _multiple(t_end, control_dt):
        raise top.fail("t_end", f"a multiple of control_dt = {control_dt}", t_end)
    if not _multiple(control_dt, dt):
        raise top.fail("dt", f"a divisor of control_dt = {control_dt} (RK4 steps per control step)", dt)
    init = top.table("initial", required=False)
    init.only({"q0", "omega0"})
    q0 = init.vector("q0", 4, default=[1.0, 0.0, 0.0, 0.0])
    if not np.linalg.norm(q0) > 0.0:
        raise init.fail("q0", "a non-zero quaternion (scalar first)", q0.tolist())
    q0 = q0 / np.linalg.norm(q0)
    kind, params = _controller(top.table("controller"), q0)
    keys = ("name", "description", "theta0", "rate_limit", "array", "laws")
    shared: dict[str, Any] = {k: data[k] for k in keys if k in data}
    zero = [{"t_start": 0.0, "t_end": t_end, "hdot": [0.0, 0.0, 0.0]}]
    maneuver = parse_maneuver(
        path, {**shared, "t_end": t_end, "dt": control_dt, "segments": zero}, default_name
    )
    sc_t = top.table("spacecraft")
    sc_t.only({"inertia"})
    raw = sc_t.data.get("inertia")
    inertia = sc_t.matrix("inertia") if isinstance(raw, list) and raw and isinstance(raw[0], list) else None
    if inertia is None:
        inertia = sc_t.vector("inertia", 3)
    try:
        spacecraft = Spacecraft(inertia, maneuver.array)
    except QpsteerError as exc:
        raise sc_t.fail("inertia", f"a symmetric positive-definite inertia, kg m^2 ({exc})", raw) from exc
    omega0 = init.vector("omega0", 3, default=[0.0, 0.0, 0.0])
    h = maneuver.array.momentum(maneuver.theta0)
    try:
        tau = _CONTROLLERS[kind](**params).torque(0.0, q0, omega0, h, spacecraft)
        hdot0 = spacecraft.request(np.asarray(tau, dtype=float), omega0, h)
        check_request(hdot0.tolist(), maneuver.array.h_ref)
    except QpsteerError as exc:
        raise ProblemFileError(f"{path}: table 'controller' (type {kind!r}) at t = 0: {exc}") from exc
    hdot0.setflags(write=False)
    maneuver = dataclasses.replace(maneuver, segments=(Segment(0.0, t_end, hdot0),))
    servo_kind, servo_params = _servo(top.table("servo", required=False), maneuver.rate_limit)
    return AttitudeProblem(
        name=maneuver.name,
        maneuver=maneuver,
        spacecraft=spacecraft,
        controller_type=kind,
        controller_params=params,
        servo_type=servo_kind,
        servo_params=servo_params,
        t_end=t_end,
        control_dt=control_dt,
        dt=dt,
        q0=q0,
        omega0=omega0,
        description=maneuver.description,
        source_text=top.string("source", ""),
        path=Path(path) if Path(path).exists() else None,
    )


def load_attitude_problem(path: str | Path) -> AttitudeProblem:
    """Load an attitude problem file (TOML), or a built-in one by name (``"valk_x"``, ``"slew_60deg"``).

    Raises:
        ProblemFileError: The file is missing, not UTF-8, not valid TOML, or a key is missing or
            malformed; the message names the file and the key.
        UnknownNameError: ``path`` is neither a file nor a built-in problem name.
        InputTypeError: ``path`` is neither a str nor a Path.
    """
    data, p = read_toml(path, attitude_problem_path)
    return _parse_problem(str(p), data, p.stem)


def loads_attitude_problem(text: str, path: str = "<string>", name: str = "problem") -> AttitudeProblem:
    """Parse attitude problem ``text`` (TOML); ``path`` names it in messages.

    Raises:
        ProblemFileError: Not valid TOML, or a key is missing or malformed.
    """
    return _parse_problem(path, parse_toml(text, path), name)


def attitude_problem_path(name: str) -> Path:
    """Path of the built-in attitude problem ``name`` (``problems/attitude/NAME.toml``).

    Raises:
        UnknownNameError: No such file; the message lists the built-in names.
    """
    return shipped_path(name, "attitude", "attitude problem")


def builtin_attitude_problems() -> dict[str, AttitudeProblem]:
    """Every shipped attitude problem, by name."""
    return {p.stem: load_attitude_problem(p) for p in shipped_files("attitude")}
