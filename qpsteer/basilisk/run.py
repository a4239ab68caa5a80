"""``run_problem``: a qpsteer attitude problem flown in Basilisk, Basilisk's spacecraft the truth model.

One Basilisk task at the dynamics step holds, in this order (zero-delay wiring):

1. Basilisk's ``Spacecraft`` with a ``VSCMGStateEffector``: it integrates the hub and the VSCMGs
   (RK4) to this step;
2. qpsteer's loop (:class:`BasiliskLoop`): at every control instant the problem's controller and a
   :class:`~qpsteer.basilisk.CMGSteering` evaluated on the state Basilisk just wrote, and at every
   dynamics step the problem's servo as gimbal and wheel motor torques;
3. the effector reads those torques now, for the next step (wired the usual way, after the
   effector, they would act one dynamics step late).

The servo's acceleration ``a`` (qpsteer's :class:`~qpsteer.attitude.servo.GimbalServo`) becomes
Basilisk's gimbal torque by the VSCMG's own gimbal equation, ``I_V3 (g . omega_dot + gamma_ddot) =
u_g + (I_V1 - I_V2) w_s w_t + I_W1 Omega w_t``: ``u_g = I_V3 (a + g . omega_dot) - (I_V1 - I_V2)
w_s w_t - I_W1 Omega w_t``, with ``omega_dot`` from the last step (a computed-torque motor; for a
problem with CMG inertias and a first-order servo, qpsteer's torque loop ``u_g = I_V3 a``). The
wheel motor holds the wheel's speed relative to its gimbal: ``u_s = I_W1 (g_s . omega_dot + w_t
gamma_dot)``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from qpsteer import laws as _laws
from qpsteer._validate import FloatArray, as_vector, positive_number
from qpsteer.attitude.controllers import Controller
from qpsteer.attitude.problem import AttitudeProblem
from qpsteer.attitude.quaternion import conjugate, rotate
from qpsteer.attitude.servo import Servo
from qpsteer.attitude.simulate import _multiple, _pack, _Record
from qpsteer.attitude.spacecraft import CMGInertia, Spacecraft
from qpsteer.attitude.trajectory import AttitudeTrajectory
from qpsteer.basilisk.config import add_vscmgs, cmg_inertia, hub_inertia, mrp_to_quaternion, quaternion_to_mrp
from qpsteer.basilisk.steering import CMGSteering
from qpsteer.basilisk.velocity import VELOCITY_STEERING, VelocitySteering
from qpsteer.errors import InputTypeError, NonFiniteError, ParameterError, UnknownNameError
from qpsteer.laws.protocol import previewing
from qpsteer.sim.sampled import LAW_FAILURES, blocked

from Basilisk.architecture import messaging, sysModel  # isort: skip
from Basilisk.simulation import extForceTorque, spacecraft, vscmgStateEffector  # isort: skip
from Basilisk.utilities import SimulationBaseClass, macros  # isort: skip

__all__ = ["MATCHED_TURN", "ROTORS", "BasiliskLoop", "check_hub", "rotor_model", "run_problem"]

#: ``run_problem(rotors=...)``: the named rotor models (or a pair ``(IW1, IG)``, kg m^2).
ROTORS = ("matched", "realistic")
#: ``rotors="matched"`` on a problem without CMG inertias: the wheel turns this far per dynamics
#: step, rad (its spin inertia is ``h0 step / MATCHED_TURN``; Basilisk cannot model a massless rotor).
MATCHED_TURN = 2.0
#: The simulation is advanced in chunks of this many seconds (a run that stops early ends there).
_CHUNK = 1.0


def rotor_model(
    problem: AttitudeProblem, rotors: Any = "matched", step: float = 0.001
) -> tuple[CMGInertia, FloatArray]:
    """The VSCMGs' inertias and the hub inertia (3, 3), kg m^2, for ``problem`` flown in Basilisk.

    A problem with CMG inertias (``[spacecraft.cmg_inertia]``) has its hub's inertia as ``J_B``:
    ``"matched"`` and ``"realistic"`` both fly its own inertias on that hub. Without them ``J_B`` is
    the whole body's, and the hub is ``J_B`` less the CMGs' at ``theta0`` (:func:`hub_inertia`):

    - ``"matched"``: as near qpsteer's massless CMGs as Basilisk steps well: a wheel of
      ``h0 step / MATCHED_TURN`` about its spin axis (half that transverse), a massless gimbal;
    - ``"realistic"``: Valk et al.'s wheels (:meth:`~qpsteer.attitude.CMGInertia.valk`: 0.02 and
      0.01 kg m^2);
    - ``(IW1, IG)``: a wheel of IW1 (IW2 = IW3 = IW1 / 2) and a gimbal frame of IG about each axis.

    Raises:
        UnknownNameError: An unknown ``rotors`` name.
        ParameterError: A bad pair, or CMGs heavier than ``J_B``.
    """
    step = positive_number(step, "step", "s")
    own = problem.spacecraft.cmg_inertia
    if isinstance(rotors, str):
        if rotors not in ROTORS:
            raise UnknownNameError(f"rotors must be one of {', '.join(ROTORS)} or (IW1, IG), got {rotors!r}")
        if own is not None:
            return own, np.array(problem.spacecraft.inertia)
        whole = problem.array.parent if problem.array.parent is not None else problem.array
        wheel = float(np.max(whole.h0)) * step / MATCHED_TURN
        model = cmg_inertia(wheel, 0.0) if rotors == "matched" else CMGInertia.valk()
    else:
        try:
            iw, ig = rotors
        except (TypeError, ValueError):
            raise ParameterError(
                f"rotors must be one of {', '.join(ROTORS)} or a pair (IW1, IG) in kg m^2, got {rotors!r}"
            ) from None
        model = cmg_inertia(iw, ig)
        if own is not None:
            return model, np.array(problem.spacecraft.inertia)
    return model, hub_inertia(problem.array, problem.spacecraft.inertia, problem.theta0, model)


def check_hub(hub: FloatArray, name: str = "the problem") -> None:
    """Refuse what Basilisk's hub refuses (at initialisation, a BasiliskError): an unphysical inertia.

    Basilisk's hub needs principal moments that obey the triangle inequality (each at most the
    sum of the other two), as every rigid body's do.

    Raises:
        ParameterError: The moments do not.
    """
    moments = np.linalg.eigvalsh(hub)
    slack = float(np.sum(moments) - 2.0 * np.max(moments))
    if slack < -1e-9 * float(np.max(moments)):
        raise ParameterError(
            f"Basilisk refuses the hub inertia of {name}: its principal moments "
            f"{np.round(moments, 6).tolist()} kg m^2 break the triangle inequality (each must be at most "
            "the sum of the other two), as no rigid body's do"
        )


class BasiliskLoop(sysModel.SysModel):  # type: ignore[misc]
    """qpsteer's controller, steering and servo as one Basilisk module (the module docstring's step 2).

    Run it between the spacecraft (before) and the VSCMG effector (after) in the dynamics task.
    It reads ``stateInMsg`` (the spacecraft's SCStatesMsg) and the VSCMG states, and writes
    ``cmdsOutMsg`` (VSCMGArrayTorqueMsg) for the effector. :func:`run_problem` builds and reads it.
    """

    def __init__(
        self,
        body: Any,
        effector: Any,
        problem_spacecraft: Spacecraft,
        steering: CMGSteering | VelocitySteering,
        controller: Controller,
        servo: Servo,
        inertia: CMGInertia,
        control_every: int,
        step: float,
        gyroscopic: str,
        torque_loop: bool,
        max_rate: float = 100.0,
        q0: Any = (1.0, 0.0, 0.0, 0.0),
        t_end: float = math.inf,
    ) -> None:
        super().__init__()
        self.ModelTag = "qpsteerLoop"
        self.body, self.effector = body, effector
        self.spacecraft, self.steering, self.controller, self.servo = (
            problem_spacecraft,
            steering,
            controller,
            servo,
        )
        self.control_every, self.step = control_every, step
        self.gyroscopic, self.torque_loop, self.max_rate = gyroscopic, torque_loop, max_rate
        whole = steering.whole
        self.n = whole.n
        self._axes = list(
            zip(whole.rotor_axes.tolist(), whole.torque_axes.tolist(), whole.gimbal_axes.tolist())
        )
        per = inertia.per_cmg(whole.n)
        self._iv = list(
            zip(
                per["spin"].tolist(),
                per["transverse"].tolist(),
                per["gimbal"].tolist(),
                per["wheel"].tolist(),
            )
        )
        self.stateInMsg = messaging.SCStatesMsgReader()
        self.cmdsOutMsg = messaging.VSCMGArrayTorqueMsg()
        self.rec = _Record()
        self.status, self.message = "success", ""
        self.error: BaseException | None = None
        self.stopped = False
        # the control instants t_k = k control_dt, the last one t_end, as simulate_attitude has them
        self.control_dt, self.t_end = step * control_every, t_end
        self.samples = round(t_end / self.control_dt) if math.isfinite(t_end) else -1
        self._q0 = np.asarray(q0, dtype=float)
        self._calls = 0
        self._command = [0.0] * whole.n
        self._q: FloatArray | None = None
        self._omega_prev: list[float] | None = None

    def Reset(self, CurrentSimNanos: int) -> None:
        """Find the VSCMG states (Basilisk calls it at initialisation)."""
        manager = self.body.dynManager
        self._gammas = manager.getStateObject(self.effector.nameOfVSCMGGammasState)
        self._rates = manager.getStateObject(self.effector.nameOfVSCMGGammaDotsState)
        self._speeds = manager.getStateObject(self.effector.nameOfVSCMGOmegasState)
        self._calls = 0

    def UpdateState(self, CurrentSimNanos: int) -> None:
        """Read the state; at a control instant, the controller and the law; always, the motor torques."""
        t = CurrentSimNanos * 1e-9
        state = self.stateInMsg()
        omega = [float(x) for x in state.omega_BN_B]
        gamma = [row[0] for row in self._gammas.getState()]
        rate = [row[0] for row in self._rates.getState()]
        speed = [row[0] for row in self._speeds.getState()]
        prev = self._omega_prev
        wdot = [0.0, 0.0, 0.0] if prev is None else [(a - b) / self.step for a, b in zip(omega, prev)]
        self._omega_prev = omega
        if self._calls % self.control_every == 0 and not self.stopped:
            k = self._calls // self.control_every  # t_k as simulate_attitude has it, not nanoseconds
            t = self.t_end if k == self.samples else k * self.control_dt
            try:
                self._control(t, state, omega, gamma, rate)
            except Exception as exc:  # a SWIG director would abort the run: stop, and say why
                self._stop("failed", f"failed at t = {t:.4f} s: {type(exc).__name__}: {exc}", exc)
        self._calls += 1
        self._drive(CurrentSimNanos, omega, wdot, gamma, rate, speed)

    def _stop(self, status: str, message: str, error: BaseException | None = None) -> None:
        self.status, self.message, self.error, self.stopped = status, message, error, True
        self._command = [0.0] * self.n

    def _control(
        self, t: float, state: Any, omega: list[float], gamma: list[float], rate: list[float]
    ) -> None:
        q = mrp_to_quaternion(list(state.sigma_BN), self._q)
        self._q = q
        w = np.array(omega)
        steering = self.steering
        arr = steering.steered
        theta = np.array([gamma[i] for i in steering.free])
        h, J = arr.momentum_and_jacobian(theta)
        tau = as_vector(self.controller.torque(t, q, w, h, self.spacecraft), 3, "controller torque", " N m")
        hdot = self.spacecraft.request(tau, w, h) if self.gyroscopic == "cancel" else -tau
        command = steering.command(tau, omega, gamma, t)  # CMGSteering's or Basilisk's own
        step = steering.last_step
        assert step is not None
        why = blocked(step, steering.law, self.max_rate)
        theta_dot = np.array([rate[i] for i in steering.free])
        ref = self.controller.reference(t)
        H = rotate(conjugate(q), np.ravel(self.body.totRotAngMomPntC_N))
        self.rec.add(
            t=t, q=q, q_ref=self._q0 if ref is None else np.asarray(ref, dtype=float), omega=w,
            torque_cmd=tau, torque=self.spacecraft.internal_moment(w, h, J @ theta_dot), theta=theta,
            theta_dot=theta_dot, h=h, hdot=hdot, body_momentum=H,
        )  # fmt: skip
        self.rec.add_step(step)
        if why is not None:
            self._stop("singular", f"stopped at t = {t:.4f} s: {why}")
            return
        if not math.isfinite(sum(omega) + sum(gamma) + sum(rate)):
            self._stop(
                "failed",
                f"failed at t = {t:.4f} s: the state became non-finite",
                NonFiniteError("non-finite state"),
            )
            return
        self._command = command

    def _drive(
        self,
        nanos: int,
        omega: list[float],
        wdot: list[float],
        gamma: list[float],
        rate: list[float],
        speed: list[float],
    ) -> None:
        accel = self.servo.acceleration(self._command, rate)  # the command is clipped (CMGSteering)
        w1, w2, w3 = omega
        d1, d2, d3 = wdot
        gimbal, wheel = [], []
        for ((r1, r2, r3), (p1, p2, p3), (g1, g2, g3)), (i1, i2, i3, iw), th, gd, om, a in zip(
            self._axes, self._iv, gamma, rate, speed, accel
        ):
            c, s = math.cos(th), math.sin(th)
            s1, s2, s3 = r1 * c + p1 * s, r2 * c + p2 * s, r3 * c + p3 * s
            t1, t2, t3 = p1 * c - r1 * s, p2 * c - r2 * s, p3 * c - r3 * s
            ws = s1 * w1 + s2 * w2 + s3 * w3
            wt = t1 * w1 + t2 * w2 + t3 * w3
            if self.torque_loop:
                gimbal.append(i3 * a)
            else:
                gimbal.append(i3 * (a + g1 * d1 + g2 * d2 + g3 * d3) - (i1 - i2) * ws * wt - iw * om * wt)
            wheel.append(iw * (s1 * d1 + s2 * d2 + s3 * d3 + wt * gd))
        payload = messaging.VSCMGArrayTorqueMsgPayload()
        pad = [0.0] * (len(payload.gimbalTorque) - self.n)
        payload.gimbalTorque = gimbal + pad
        payload.wheelTorque = wheel + pad
        self.cmdsOutMsg.write(payload, nanos, self.moduleID)


def run_problem(
    problem: AttitudeProblem,
    law: str | _laws.SteeringLaw,
    t_end: float | None = None,
    rotors: Any = "matched",
    step: float | None = 0.001,
    gyroscopic: str = "cancel",
    max_rate: float = 100.0,
) -> AttitudeTrajectory:
    """Fly ``problem`` in Basilisk under ``law``: the trajectory qpsteer's own run_problem gives.

    The same :class:`~qpsteer.attitude.AttitudeTrajectory` as
    :func:`qpsteer.attitude.problem.run_problem`, so every summary, figure and report works on it.

    Basilisk's spacecraft and VSCMG effector are the truth model (the module docstring); qpsteer's
    controller, law (in a :class:`CMGSteering`) and servo fly it. The trajectory's ``torque`` is
    ``-J theta_dot - omega x h`` at Basilisk's state, its ``body_momentum`` Basilisk's total angular
    momentum (``totRotAngMomPntC_N``) in the body frame, so ``momentum_residual()`` is Basilisk's own.
    ``meta`` gets ``engine = "basilisk"``, the rotor model and the hub inertia.

    Args:
        problem: An attitude problem (:func:`qpsteer.attitude.load_attitude_problem`).
        law: A law name (with the problem's parameters, :meth:`AttitudeProblem.law`) or instance;
            ``"vscmgVelocitySteering"`` flies Basilisk's own steering module instead
            (:class:`~qpsteer.basilisk.velocity.VelocitySteering`: gimbal-only, its own request,
            clipped to the servo's limit).
        t_end: Duration, s, a multiple of ``control_dt``; default the problem's.
        rotors: ``"matched"`` (default), ``"realistic"`` or ``(IW1, IG)`` (:func:`rotor_model`).
        step: Basilisk's dynamics step, s (``control_dt`` a multiple of it); None: the problem's ``dt``.
        gyroscopic: ``"cancel"`` (qpsteer's request, the default) or ``"none"`` (Basilisk's chain).
        max_rate: A commanded rate beyond this (rad/s) ends the run ``"singular"``.

    Raises:
        InputTypeError: ``problem`` is not an AttitudeProblem.
        ParameterError: A bad ``t_end``, ``step``, ``rotors``; an ideal servo (rates that jump need
            an infinite gimbal torque).
        UnknownNameError: An unknown law, ``rotors`` or ``gyroscopic``; and the law's or the
            controller's own error at t = 0 is raised as it is.
    """
    if not isinstance(problem, AttitudeProblem):
        raise InputTypeError(f"problem must be an AttitudeProblem, got {type(problem).__name__}")
    basilisk_own = law == VELOCITY_STEERING
    steering_law = problem.law("mp" if basilisk_own else law) if isinstance(law, str) else law
    t_end = problem.t_end if t_end is None else positive_number(t_end, "t_end", "s")
    step = problem.dt if step is None else positive_number(step, "step", "s")
    every = _multiple(problem.control_dt, step, "control_dt", "step")
    _multiple(t_end, problem.control_dt, "t_end", "control_dt")
    servo = problem.servo()
    if servo.ideal:
        raise ParameterError(
            "an ideal servo (rates that jump) has no gimbal torque in Basilisk: use a first-order servo"
        )
    inertia, hub = rotor_model(problem, rotors, step)
    check_hub(hub, repr(problem.name))
    controller = problem.controller()
    steering: Any
    if basilisk_own:
        steering = VelocitySteering(problem.array, inertia, problem.theta0, servo.rate_limit)
    else:
        steering = CMGSteering(
            problem.array, steering_law, rate_limit=servo.rate_limit, gyroscopic=gyroscopic
        )
    sim, loop, configs = _build(
        problem, steering, controller, servo, inertia, hub, every, step, max_rate, t_end
    )
    steering_law.reset()
    controller.reset()
    preview = None
    if controller.hdot_preview(0.0, problem.spacecraft) is not None:
        preview = lambda s: controller.hdot_preview(s, problem.spacecraft)  # noqa: E731 - one use
    start = time.perf_counter()
    with previewing(steering_law, preview):
        sim.InitializeSimulation()
        chunk_end = 0.0
        while chunk_end < t_end and not loop.stopped:
            chunk_end = min(t_end, chunk_end + _CHUNK)
            sim.ConfigureStopTime(macros.sec2nano(chunk_end))
            sim.ExecuteSimulation()
    if loop.error is not None and not isinstance(loop.error, LAW_FAILURES):
        raise loop.error  # not numerical trouble: a bug, not a status
    if loop.error is not None and len(loop.rec.rows["t"]) == 0:
        raise loop.error  # as simulate_attitude: the law's or the controller's error at t = 0
    traj = _pack(
        loop.rec, problem.spacecraft, steering_law, controller, servo, "basilisk", loop.status, loop.message,
        loop.error, start, problem.control_dt, step,
    )  # fmt: skip
    if basilisk_own:
        traj.law = VELOCITY_STEERING
        traj.meta["law_params"] = {"W0_s": 0.0, "W_g": 1.0, "mu": 0.0}
    traj.meta.update(
        problem=problem.name,
        engine="basilisk",
        rotors=rotors if isinstance(rotors, str) else [float(v) for v in rotors],
        cmg_inertia_basilisk=inertia.params(),
        hub_inertia=hub.tolist(),
        gyroscopic=steering.gyroscopic,
        vscmgs=len(configs),
    )
    return traj


def _build(
    problem: AttitudeProblem,
    steering: CMGSteering | VelocitySteering,
    controller: Controller,
    servo: Servo,
    inertia: CMGInertia,
    hub: FloatArray,
    every: int,
    step: float,
    max_rate: float,
    t_end: float,
) -> tuple[Any, BasiliskLoop, list[Any]]:
    """The Basilisk simulation of ``problem``: spacecraft, VSCMGs, qpsteer's loop, in zero-delay order."""
    sim = SimulationBaseClass.SimBaseClass()
    sim.SetProgressBar(False)
    process = sim.CreateNewProcess("qpsteer")
    process.addTask(sim.CreateNewTask("dynamics", macros.sec2nano(step)))
    body = spacecraft.Spacecraft()
    body.ModelTag = "spacecraft"
    body.hub.mHub = 100.0  # kg: the attitude does not depend on it
    body.hub.IHubPntBc_B = hub.tolist()
    body.hub.sigma_BNInit = [[float(v)] for v in quaternion_to_mrp(problem.q0)]
    body.hub.omega_BN_BInit = [[float(v)] for v in problem.omega0]
    effector = vscmgStateEffector.VSCMGStateEffector()
    effector.ModelTag = "vscmgs"
    configs = add_vscmgs(effector, problem.array, problem.theta0, inertia)
    body.addStateEffector(effector)
    if problem.external_moment is not None:
        external = extForceTorque.ExtForceTorque()
        external.ModelTag = "externalMoment"
        external.extTorquePntB_B = [[float(v)] for v in problem.external_moment]
        body.addDynamicEffector(external)
        sim.AddModelToTask("dynamics", external, 400)
    torque_loop = problem.spacecraft.cmg_inertia is not None and bool(getattr(servo, "torque_loop", False))
    loop = BasiliskLoop(
        body, effector, problem.spacecraft, steering, controller, servo, inertia, every, step,
        steering.gyroscopic, torque_loop, max_rate, problem.q0, t_end,
    )  # fmt: skip
    loop.stateInMsg.subscribeTo(body.scStateOutMsg)
    effector.cmdsInMsg.subscribeTo(loop.cmdsOutMsg)
    sim.AddModelToTask("dynamics", body, 300)
    sim.AddModelToTask("dynamics", loop, 200)
    sim.AddModelToTask("dynamics", effector, 100)
    loop._keep = (sim, body, effector, steering)  # Basilisk holds raw pointers: keep the owners alive
    return sim, loop, configs
