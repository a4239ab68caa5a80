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

    compare = ["dsea", "o-dsr"]     # optional: the laws `qpsteer slew` flies by default
    external_moment = [0.5, 0.0, 0.0]   # optional: a constant external moment, N m, body frame

    [spacecraft]
    inertia = [214.0, 201.0, 50.0]   # kg m^2: principal moments, or [[...], [...], [...]]

    [spacecraft.cmg_inertia]         # optional: gimbal and wheel inertias (CMGInertia), kg m^2
    gimbal_spin = 0.0
    gimbal_transverse = 0.0
    gimbal_axis = 0.0
    wheel_spin = 0.02
    wheel_transverse = 0.01

    [servo]
    type = "first-order"    # GimbalServo(...), "computed-torque" (ComputedTorqueServo) or "ideal"
    bandwidth = 40.0        # 1/s
    accel_limit = 50.0      # rad/s^2, optional
    clip = true             # optional (default true): false, the servo does not clip to rate_limit

    [controller]
    type = "pd"             # or "moment-reference", "eigenaxis" (keys: CONTROLLER_KEYS)
    kp = 7.0
    kv = 3.0

    [initial]
    q0 = [1.0, 0.0, 0.0, 0.0]   # scalar first, body to inertial
    omega0 = [0.0, 0.0, 0.0]    # rad/s, or "zero-momentum": the rate that makes the total momentum 0

The servo has no ``rate_limit`` key: the problem's ``rate_limit`` is its limit (one fact in one
place); ``clip = false`` (Valk et al.'s runs: no limit in the servo) keeps it for the figures, the
summary's time above it and the QP laws' box. A malformed file raises
:class:`~qpsteer.errors.ProblemFileError` naming the file and the key (``'controller.kp'``,
``'array.h0'``, ``'laws.qp_sr'``, ...).
"""

from __future__ import annotations

import dataclasses
import warnings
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
from qpsteer.attitude.servo import ComputedTorqueServo, GimbalServo, IdealServo, Servo
from qpsteer.attitude.simulate import simulate_attitude
from qpsteer.attitude.spacecraft import CMGInertia, Spacecraft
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
    "array", "laws", "spacecraft", "servo", "controller", "initial", "compare", "external_moment",
}  # fmt: skip

#: Old names of built-in problems, and what they are called now (loaded with a DeprecationWarning).
RENAMED = {"valk_x": "valk_x_clipped", "valk_xy": "valk_xy_clipped"}

#: The keys each ``[controller]`` type takes besides ``type``, and how each is read. ``angle_deg``
#: (degrees) becomes the slew's ``angle`` (rad); an eigenaxis slew starts from ``[initial] q0``. The
#: eigenaxis ``rate_limit`` and ``accel_limit`` are the reference's body rate (rad/s) and angular
#: acceleration (rad/s^2), not the gimbals'.
CONTROLLER_KEYS: dict[str, dict[str, str]] = {
    "pd": {
        "kp": "gain", "kv": "gain", "q_ref": "quaternion", "form": "string", "max_moment": "number",
        "bias": "vector3",
    },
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

_SERVOS = {
    "first-order": {"bandwidth", "accel_limit", "clip"},
    "computed-torque": {"bandwidth", "accel_limit", "clip"},
    "ideal": {"clip"},
}
_SERVO_CLASSES: dict[str, type[Servo]] = {
    "first-order": GimbalServo, "computed-torque": ComputedTorqueServo, "ideal": IdealServo,
}  # fmt: skip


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
        servo_type: ``"first-order"``, ``"computed-torque"`` or ``"ideal"``.
        servo_params: Its keyword parameters besides the rate limit.
        servo_clips: Whether the servo clips its command to ``rate_limit`` (``[servo] clip``).
        compare: The laws ``qpsteer slew`` flies without ``--law``/``--laws`` (empty: every law).
        omega0_rule: ``"zero-momentum"`` when ``omega0`` was computed so, else ``""``.
        external_moment: A constant external moment (3,), N m, body frame, or None.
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
    servo_clips: bool = True
    compare: tuple[str, ...] = ()
    omega0_rule: str = ""
    external_moment: FloatArray | None = None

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
        spacecraft = self.spacecraft.with_array(array)
        omega0 = _zero_momentum(spacecraft, maneuver.theta0) if self.omega0_rule else self.omega0
        return replace(self, maneuver=maneuver, spacecraft=spacecraft, omega0=omega0)

    def without_cmg_inertia(self) -> AttitudeProblem:
        """The same problem with the gimbal and wheel inertias neglected (the default model).

        The hub's inertia, the servo (a computed-torque servo is then the first-order one), the
        controller and the initial rate stay.
        """
        return replace(self, spacecraft=Spacecraft(self.spacecraft.inertia, self.array))

    def controller(self) -> Controller:
        """A new controller instance (controllers may keep state between steps)."""
        return _CONTROLLERS[self.controller_type](**self.controller_params)

    def servo(self) -> Servo:
        """A new servo with the problem's rate limit (none with ``clip = false``)."""
        limit = self.rate_limit if self.servo_clips else None
        return _SERVO_CLASSES[self.servo_type](rate_limit=limit, **self.servo_params)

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
        external_moment=problem.external_moment,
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


def _servo(r: Reader, rate_limit: float) -> tuple[str, dict[str, Any], bool]:
    kind = r.string("type", "first-order")
    if kind not in _SERVOS:
        raise r.fail("type", f"one of {', '.join(map(repr, _SERVOS))}", kind)
    r.only(_SERVOS[kind] | {"type"})
    clip = r.data.get("clip", True)
    if not isinstance(clip, bool):
        raise r.fail("clip", "true or false", clip)
    params = {k: r.number(k, positive=True) for k in sorted(_SERVOS[kind] - {"clip"}) if k in r.data}
    _SERVO_CLASSES[kind](rate_limit=rate_limit if clip else None, **params)  # every value is checked
    return kind, params, clip


def _compare(top: Reader) -> list[str]:
    """The ``compare`` list: registered law names (empty without one)."""
    compare = top.data.get("compare", [])
    if not isinstance(compare, list) or not all(isinstance(x, str) for x in compare):
        raise top.fail("compare", "an array of law names", compare)
    for name in compare:
        try:
            laws.parameters(name)
        except QpsteerError as exc:
            raise top.fail("compare", f"registered law names ({exc})", name) from exc
    return compare


def _cmg_inertia(r: Reader) -> CMGInertia | None:
    """The ``[spacecraft.cmg_inertia]`` table as a CMGInertia, or None without one."""
    if "cmg_inertia" not in r.data:
        return None
    t = r.table("cmg_inertia")
    keys = {f.name for f in dataclasses.fields(CMGInertia)}
    t.only(keys)
    values = {k: t.scalar_or_vector(k, 0.0) for k in keys if k in t.data}
    try:
        return CMGInertia(**values)
    except QpsteerError as exc:
        raise ProblemFileError(f"{r.path}: table 'spacecraft.cmg_inertia': {exc}") from exc


def _spacecraft(sc_t: Reader, array: CMGArray) -> Spacecraft:
    """The ``[spacecraft]`` table: the inertia (3 numbers or rows) and the optional CMG inertias."""
    sc_t.only({"inertia", "cmg_inertia"})
    raw = sc_t.data.get("inertia")
    inertia = sc_t.matrix("inertia") if isinstance(raw, list) and raw and isinstance(raw[0], list) else None
    if inertia is None:
        inertia = sc_t.vector("inertia", 3)
    cmg_inertia = _cmg_inertia(sc_t)
    try:
        return Spacecraft(inertia, array, cmg_inertia)
    except QpsteerError as exc:
        raise sc_t.fail("inertia", f"a symmetric positive-definite inertia, kg m^2 ({exc})", raw) from exc


def _zero_momentum(spacecraft: Spacecraft, theta0: FloatArray) -> FloatArray:
    """The body rate that makes the total momentum zero at rest gimbals: ``-J_s(theta0)^-1 h(theta0)``."""
    h = spacecraft.array.momentum(theta0)
    omega = 0.0 - np.linalg.solve(spacecraft.total_inertia(theta0), h)  # 0.0 -: no negative zeros
    omega.setflags(write=False)
    return omega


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
    spacecraft = _spacecraft(top.table("spacecraft"), maneuver.array)
    cmg_inertia = spacecraft.cmg_inertia
    rule = ""
    if init.data.get("omega0") == "zero-momentum":
        rule = "zero-momentum"
        omega0 = _zero_momentum(spacecraft, maneuver.theta0)
    else:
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
    servo_kind, servo_params, clip = _servo(top.table("servo", required=False), maneuver.rate_limit)
    if cmg_inertia is not None and servo_kind == "ideal":
        raise top.fail(
            "servo.type", "'computed-torque' or 'first-order' with [spacecraft.cmg_inertia]", "ideal"
        )
    compare = _compare(top)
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
        servo_clips=clip,
        compare=tuple(compare),
        omega0_rule=rule,
        external_moment=top.vector("external_moment", 3) if "external_moment" in data else None,
    )


def load_attitude_problem(path: str | Path) -> AttitudeProblem:
    """Load an attitude problem file (TOML), or a built-in one by name (``"valk_fig5"``, ``"slew_60deg"``).

    The old names ``valk_x`` and ``valk_xy`` load ``valk_x_clipped`` and ``valk_xy_clipped`` with a
    DeprecationWarning.

    Raises:
        ProblemFileError: The file is missing, not UTF-8, not valid TOML, or a key is missing or
            malformed; the message names the file and the key.
        UnknownNameError: ``path`` is neither a file nor a built-in problem name.
        InputTypeError: ``path`` is neither a str nor a Path.
    """
    if isinstance(path, str) and path in RENAMED and not Path(path).exists():
        warnings.warn(
            f"the attitude problem {path!r} is now called {RENAMED[path]!r} (its servo clips at 2 rad/s; "
            f"Valk et al.'s own runs are valk_fig4 and valk_fig5)",
            DeprecationWarning,
            stacklevel=2,
        )
        path = RENAMED[path]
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
