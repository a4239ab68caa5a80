"""``fly_chain``: a steering module in Basilisk's own message chain, as a Basilisk user wires it.

One task at ``step`` runs, in this order: ``simpleNav`` (the body rate, ``NavAttMsg``), the
steering module (a :class:`~qpsteer.basilisk.CMGSteering`, a native module from
:func:`~qpsteer.basilisk.native.load_steering`, or Basilisk's ``vscmgVelocitySteering``), Basilisk's
``vscmgGimbalRateServo`` (configured by :func:`~qpsteer.basilisk.array_config_message`), and the
spacecraft with its ``VSCMGStateEffector``. The torque request is a constant ``CmdTorqueBodyMsg``
(the internal moment wanted), so the run is the open-loop maneuver of the paper flown on a free body.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_vector, positive_number
from qpsteer.attitude.spacecraft import CMGInertia
from qpsteer.basilisk.config import add_vscmgs, array_config_message, hub_inertia
from qpsteer.model.array import CMGArray

from Basilisk.architecture import messaging  # isort: skip
from Basilisk.fswAlgorithms import vscmgGimbalRateServo  # isort: skip
from Basilisk.simulation import simpleNav, spacecraft, vscmgStateEffector  # isort: skip
from Basilisk.utilities import SimulationBaseClass, macros  # isort: skip

__all__ = ["fly_chain"]


def fly_chain(
    array: CMGArray,
    steering: Any,
    torque: Any,
    t_end: float,
    theta0: Any = None,
    step: float = 0.01,
    inertia: CMGInertia | None = None,
    body_inertia: Any = ((214.0, 0.0, 0.0), (0.0, 201.0, 0.0), (0.0, 0.0, 200.0)),
    servo_gain: float = 40.0,
) -> dict[str, FloatArray]:
    """Fly ``steering`` for ``t_end`` s on a free body under a constant request (see the module).

    Args:
        array: The array (Basilisk's order; a ``with_locked`` array's whole array is flown).
        steering: A Basilisk steering module with ``vehControlInMsg``, ``attNavInMsg``,
            ``speedsInMsg`` and ``vscmgRefStatesOutMsg`` (its settings are the caller's).
        torque: The internal moment requested, N m, shape (3,).
        t_end: Duration, s.
        theta0: Start angles of the whole array, rad (default zeros).
        step: The task's (and dynamics') step, s.
        inertia: The VSCMGs' inertias (default :meth:`~qpsteer.attitude.CMGInertia.valk`).
        body_inertia: The whole body's inertia, kg m^2 (the hub is the rest, :func:`hub_inertia`).
        servo_gain: ``vscmgGimbalRateServo``'s rate gain, 1/s.

    Returns:
        ``t`` (s), ``sigma`` (MRPs, (T, 3)), ``omega`` (rad/s, (T, 3)), ``gamma`` and
        ``gamma_dot`` (rad, rad/s, (T, n)): the state after each step, and ``command`` (rad/s,
        (T, n)): the steering module's output.
    """
    whole = array.parent if array.parent is not None else array
    n = whole.n
    theta0 = np.zeros(n) if theta0 is None else as_vector(theta0, n, "theta0", " rad")
    step = positive_number(step, "step", "s")
    inertia = CMGInertia.valk() if inertia is None else inertia
    sim = SimulationBaseClass.SimBaseClass()
    sim.SetProgressBar(False)
    sim.CreateNewProcess("chain").addTask(sim.CreateNewTask("task", macros.sec2nano(step)))
    body = spacecraft.Spacecraft()
    body.ModelTag = "spacecraft"
    body.hub.mHub = 100.0
    body.hub.IHubPntBc_B = hub_inertia(whole, np.asarray(body_inertia, dtype=float), theta0, inertia).tolist()
    effector = vscmgStateEffector.VSCMGStateEffector()
    effector.ModelTag = "vscmgs"
    add_vscmgs(effector, whole, theta0, inertia)
    body.addStateEffector(effector)
    nav = simpleNav.SimpleNav()
    nav.ModelTag = "nav"
    nav.scStateInMsg.subscribeTo(body.scStateOutMsg)
    request = messaging.CmdTorqueBodyMsgPayload()
    request.torqueRequestBody = [float(v) for v in as_vector(torque, 3, "torque", " N m")]
    request_msg = messaging.CmdTorqueBodyMsg().write(request)
    config_msg = messaging.VSCMGArrayConfigMsg().write(array_config_message(whole, theta0, inertia))
    steering.vehControlInMsg.subscribeTo(request_msg)
    steering.attNavInMsg.subscribeTo(nav.attOutMsg)
    steering.speedsInMsg.subscribeTo(effector.speedOutMsg)
    servo = vscmgGimbalRateServo.VscmgGimbalRateServo()
    servo.ModelTag = "servo"
    servo.setK_gammaDot(positive_number(servo_gain, "servo_gain", "1/s"))
    servo.vsmcgParamsInMsg.subscribeTo(config_msg)  # Basilisk's spelling
    servo.attInMsg.subscribeTo(nav.attOutMsg)
    servo.speedsInMsg.subscribeTo(effector.speedOutMsg)
    servo.vscmgRefStatesInMsg.subscribeTo(steering.vscmgRefStatesOutMsg)
    effector.cmdsInMsg.subscribeTo(servo.cmdsOutMsg)
    for module, priority in ((nav, 500), (steering, 400), (servo, 300), (body, 200), (effector, 100)):
        sim.AddModelToTask("task", module, priority)
    state, speeds = body.scStateOutMsg.recorder(), effector.speedOutMsg.recorder()
    commands = steering.vscmgRefStatesOutMsg.recorder()
    for recorder in (state, speeds, commands):
        sim.AddModelToTask("task", recorder)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(positive_number(t_end, "t_end", "s")))
    sim.ExecuteSimulation()
    del request_msg, config_msg  # the messages outlived the run
    return {
        "t": np.asarray(state.times(), dtype=float) * 1e-9,
        "sigma": np.array(state.sigma_BN),
        "omega": np.array(state.omega_BN_B),
        "gamma": np.array(speeds.gimbalAngles)[:, :n],
        "gamma_dot": np.array(speeds.gimbalRates)[:, :n],
        "command": np.array(commands.gimbalRates)[:, :n],
    }
