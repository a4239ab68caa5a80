"""qpsteer inside Basilisk (:mod:`qpsteer.basilisk`): conventions, one module step, errors.

Basilisk (``bsk``, the ``basilisk`` extra) pins older matplotlib, pillow and tqdm than qpsteer's
own environment uses, so CI runs this file in a second environment with the extra
(``.ci/run``); in the main one it skips, saying so (``test_basilisk_missing.py`` runs there).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import qpsteer
from qpsteer import laws
from qpsteer.errors import MagnitudeError

if os.environ.get("QPSTEER_REQUIRE_BASILISK") == "1":  # CI's Basilisk environment: a missing bsk fails
    import Basilisk  # noqa: F401
else:
    pytest.importorskip("Basilisk", reason="Basilisk (pip install 'qpsteer[basilisk]') is not installed")

from Basilisk.architecture import messaging
from Basilisk.simulation import spacecraft, vscmgStateEffector
from Basilisk.utilities import SimulationBaseClass, macros

from qpsteer.basilisk import CMGSteering, array_from_vscmgs, vscmg_configs

ARRAY = qpsteer.pyramid(54.73, 10.0)
THETA = np.array([0.1, 0.2, -0.3, 0.4])


def test_basilisk_s_effector_has_the_array_s_axes_and_momentum():
    """The conventions, in Basilisk's own state effector: spin and torque axes, h and J to 1e-12."""
    sim = SimulationBaseClass.SimBaseClass()
    sim.CreateNewProcess("p").addTask(sim.CreateNewTask("t", macros.sec2nano(0.001)))
    body = spacecraft.Spacecraft()
    body.hub.IHubPntBc_B = [[214.0, 0.0, 0.0], [0.0, 201.0, 0.0], [0.0, 0.0, 50.0]]
    effector = vscmgStateEffector.VSCMGStateEffector()
    for config in vscmg_configs(ARRAY, THETA):
        effector.AddVSCMG(config)
    body.addStateEffector(effector)
    torques = messaging.VSCMGArrayTorqueMsg().write(messaging.VSCMGArrayTorqueMsgPayload())
    effector.cmdsInMsg.subscribeTo(torques)
    sim.AddModelToTask("t", body)
    sim.AddModelToTask("t", effector)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(0.002))
    sim.ExecuteSimulation()
    data = [effector.VSCMGData[i] for i in range(ARRAY.n)]
    gamma = np.array([d.gamma for d in data])
    spin = np.array([np.ravel(d.gsHat_B) for d in data])
    torque = np.array([np.ravel(d.gtHat_B) for d in data])
    c, s = np.cos(gamma)[:, None], np.sin(gamma)[:, None]
    np.testing.assert_allclose(spin, ARRAY.rotor_axes * c + ARRAY.torque_axes * s, atol=1e-12)
    np.testing.assert_allclose(torque, ARRAY.torque_axes * c - ARRAY.rotor_axes * s, atol=1e-12)
    h = sum(d.IW1 * d.Omega * spin[i] for i, d in enumerate(data))
    np.testing.assert_allclose(h, ARRAY.momentum(gamma), atol=1e-12)
    np.testing.assert_allclose((10.0 * torque).T, ARRAY.jacobian(gamma), atol=1e-12)


def test_the_configurations_round_trip():
    back = array_from_vscmgs(vscmg_configs(ARRAY, THETA, rotor_inertia=0.05))
    np.testing.assert_allclose(back.gimbal_axes, ARRAY.gimbal_axes, atol=1e-15)
    np.testing.assert_allclose(back.rotor_axes, ARRAY.rotor_axes, atol=1e-15)
    np.testing.assert_allclose(back.h0, ARRAY.h0, rtol=1e-14)


def _messages(module, tau, omega, angles):
    t = messaging.CmdTorqueBodyMsgPayload()
    t.torqueRequestBody = list(tau)
    s = messaging.VSCMGSpeedMsgPayload()
    g = list(s.gimbalAngles)
    g[: len(angles)] = list(angles)
    s.gimbalAngles = g
    n = messaging.NavAttMsgPayload()
    n.omega_BN_B = list(omega)
    keep = [
        messaging.CmdTorqueBodyMsg().write(t),
        messaging.VSCMGSpeedMsg().write(s),
        messaging.NavAttMsg().write(n),
    ]
    module.vehControlInMsg.subscribeTo(keep[0])
    module.speedsInMsg.subscribeTo(keep[1])
    module.attNavInMsg.subscribeTo(keep[2])
    return keep  # the messages must outlive the step


@pytest.mark.parametrize("gyroscopic", ["cancel", "none"])
@pytest.mark.parametrize("scale", [1.0, 40.0])  # 40 N m: the commands are clipped to 2 rad/s
def test_one_step_is_the_law_s_rates(gyroscopic, scale):
    module = CMGSteering(ARRAY, "sr+null", gyroscopic=gyroscopic)
    tau, omega = scale * np.array([1.0, -0.5, 0.2]), np.array([0.01, 0.02, -0.03])
    keep = _messages(module, tau, omega, THETA)
    module.Reset(0)
    module.UpdateState(0)
    got = np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    hdot = -tau - (np.cross(omega, ARRAY.momentum(THETA)) if gyroscopic == "cancel" else 0.0)
    expected = np.clip(laws.get("sr+null").rates(ARRAY, THETA, hdot).theta_dot, -2.0, 2.0)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)
    assert (np.max(np.abs(got)) == 2.0) == (scale > 1.0)
    assert module.last_step is not None and keep


def test_a_failed_gimbal_is_steered_by_index():
    locked = ARRAY.with_locked([2], [0.5])
    module = CMGSteering(locked, "sr+lg")
    angles = np.array([0.1, 0.2, 0.5, 0.4])
    keep = _messages(module, [0.3, 0.1, -0.2], np.zeros(3), angles)
    module.Reset(0)
    module.UpdateState(0)
    got = np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    expected = laws.get("sr+lg").rates(locked, angles[[0, 1, 3]], -np.array([0.3, 0.1, -0.2])).theta_dot
    assert got[2] == 0.0 and keep
    np.testing.assert_allclose(got[[0, 1, 3]], expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("on_error", ["hold", "zero", "raise"])
def test_a_law_error_holds_zeros_or_raises(on_error):
    module = CMGSteering(ARRAY, "sr", on_error=on_error)
    keep = _messages(module, [1.0, 0.0, 0.0], np.zeros(3), THETA)
    module.Reset(0)
    module.UpdateState(0)
    first = np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    keep += _messages(module, [1e20, 0.0, 0.0], np.zeros(3), THETA)  # beyond any request: MagnitudeError
    if on_error == "raise":
        with pytest.raises(MagnitudeError):
            module.UpdateState(10_000_000)
        return
    module.UpdateState(10_000_000)
    got = np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    assert isinstance(module.last_error, MagnitudeError)
    np.testing.assert_array_equal(got, first if on_error == "hold" else np.zeros(4))
