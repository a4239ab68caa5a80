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

from dataclasses import replace

from Basilisk.architecture import messaging
from Basilisk.simulation import spacecraft, vscmgStateEffector
from Basilisk.utilities import SimulationBaseClass, macros
from basilisk_messages import subscribe_messages

from qpsteer.attitude.problem import load_attitude_problem
from qpsteer.attitude.problem import run_problem as qpsteer_run
from qpsteer.attitude.quaternion import error_angle, from_axis_angle
from qpsteer.attitude.spacecraft import CMGInertia
from qpsteer.attitude.summary import attitude_summary
from qpsteer.basilisk import (
    CMGSteering,
    add_vscmgs,
    array_config_message,
    array_from_vscmgs,
    hub_inertia,
    mrp_to_quaternion,
    quaternion_to_mrp,
    run_problem,
    vscmg_configs,
)
from qpsteer.errors import LockedGimbalError, ParameterError, UnknownNameError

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
    effector = vscmgStateEffector.VSCMGStateEffector()
    configs = add_vscmgs(effector, ARRAY, THETA, CMGInertia(0.001, 0.002, 0.003, 0.04, 0.01))
    assert [c.IG3 for c in configs] == [0.003] * 4 and [c.IW2 for c in configs] == [0.01] * 4
    np.testing.assert_allclose(array_from_vscmgs(effector).h0, ARRAY.h0, rtol=1e-14)
    with pytest.raises(ParameterError, match="no VSCMG"):
        array_from_vscmgs([])


def test_the_mrp_is_the_quaternion_s_and_the_sign_stays_continuous():
    q = from_axis_angle([1.0, -2.0, 0.5], 2.0)
    np.testing.assert_allclose(mrp_to_quaternion(quaternion_to_mrp(q)), q, atol=1e-15)
    np.testing.assert_allclose(quaternion_to_mrp(-q), quaternion_to_mrp(q), atol=1e-15)
    far = from_axis_angle([0.0, 0.0, 1.0], np.radians(190.0))  # past 180 deg: Basilisk's shadow set
    shadow = -far[1:] / (1.0 - far[0])
    assert np.linalg.norm(shadow) < 1.0
    np.testing.assert_allclose(mrp_to_quaternion(shadow, previous=far), far, atol=1e-15)
    np.testing.assert_allclose(mrp_to_quaternion(shadow), -far, atol=1e-15)


def _spin_up(omega0, seconds, theta=THETA, J_B=(214.0, 201.0, 50.0), inertia=0.02, array=ARRAY):
    """A free Basilisk spacecraft with the array, hub from hub_inertia: its attitude and momentum."""
    sim = SimulationBaseClass.SimBaseClass()
    sim.CreateNewProcess("p").addTask(sim.CreateNewTask("t", macros.sec2nano(0.001)))
    body = spacecraft.Spacecraft()
    body.hub.IHubPntBc_B = hub_inertia(array, np.diag(J_B), theta, inertia).tolist()
    body.hub.omega_BN_BInit = [[w] for w in omega0]
    effector = vscmgStateEffector.VSCMGStateEffector()
    add_vscmgs(effector, array, theta, inertia)
    body.addStateEffector(effector)
    torques = messaging.VSCMGArrayTorqueMsg().write(messaging.VSCMGArrayTorqueMsgPayload())
    effector.cmdsInMsg.subscribeTo(torques)
    sim.AddModelToTask("t", body)
    sim.AddModelToTask("t", effector)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(0)
    sim.ExecuteSimulation()  # the first call computes the momentum at t = 0
    H0 = np.ravel(body.totRotAngMomPntC_N).copy()
    sim.ConfigureStopTime(macros.sec2nano(seconds))
    sim.ExecuteSimulation()
    state = body.scStateOutMsg.read()
    return np.array(state.sigma_BN), np.array(state.omega_BN_B), H0


def test_hub_inertia_makes_basilisk_s_body_weigh_j_b():
    """At rest on the gimbals, Basilisk's total momentum is J_B omega + h(theta) to 1e-12."""
    omega = np.array([0.01, -0.02, 0.03])
    _, _, H0 = _spin_up(omega, 0.0)
    np.testing.assert_allclose(H0, np.diag([214.0, 201.0, 50.0]) @ omega + ARRAY.momentum(THETA), atol=1e-12)
    with pytest.raises(ParameterError, match="exceed J_B"):
        hub_inertia(ARRAY, np.eye(3) * 0.01, THETA, 0.02)


def test_basilisk_s_attitude_is_qpsteer_s_quaternion():
    """A body spun about a principal axis turns by |omega| t about it, in qpsteer's sense of q.

    The rotors are nearly at rest (1e-9 N m s: the unpowered gimbals feel no gyroscopic moment) and
    massless but for a wheel of 1e-9 kg m^2, so the body is rigid.
    """
    still = qpsteer.pyramid(54.73, 1e-9)
    omega = np.array([0.0, 0.0, 0.05])
    sigma, w, _ = _spin_up(omega, 1.0, np.zeros(4), inertia=1e-9, array=still)
    expected = from_axis_angle([0.0, 0.0, 1.0], 0.05)
    assert float(error_angle(mrp_to_quaternion(sigma), expected)) < 1e-9
    assert float(error_angle(mrp_to_quaternion(sigma), from_axis_angle([0.0, 0.0, 1.0], -0.05))) > 0.09
    np.testing.assert_allclose(w, omega, atol=1e-12)


def test_the_servo_s_configuration_message_drives_basilisk_s_servo():
    """vscmgGimbalRateServo reading array_config_message computes its torque law on the array."""
    from Basilisk.fswAlgorithms import vscmgGimbalRateServo

    inertia = CMGInertia(0.001, 0.002, 0.003, 0.04, 0.01)
    servo = vscmgGimbalRateServo.VscmgGimbalRateServo()
    servo.setK_gammaDot(40.0)
    params = messaging.VSCMGArrayConfigMsg().write(array_config_message(ARRAY, THETA, inertia))
    omega, rates, ref = np.array([0.01, 0.02, -0.03]), np.array([0.1, -0.2, 0.3, 0.0]), np.full(4, 0.5)
    nav = messaging.NavAttMsgPayload()
    nav.omega_BN_B = list(omega)
    speeds = messaging.VSCMGSpeedMsgPayload()
    speeds.gimbalAngles = list(THETA) + [0.0] * 32
    speeds.gimbalRates = list(rates) + [0.0] * 32
    speeds.wheelSpeeds = [10.0 / 0.04] * 4 + [0.0] * 32
    states = messaging.VSCMGRefStatesMsgPayload()
    states.gimbalRates = list(ref) + [0.0] * 32
    keep = [params, messaging.NavAttMsg().write(nav), messaging.VSCMGSpeedMsg().write(speeds)]
    keep.append(messaging.VSCMGRefStatesMsg().write(states))
    servo.vsmcgParamsInMsg.subscribeTo(keep[0])
    servo.attInMsg.subscribeTo(keep[1])
    servo.speedsInMsg.subscribeTo(keep[2])
    servo.vscmgRefStatesInMsg.subscribeTo(keep[3])
    servo.SelfInit()  # a C++ module stepped by hand crashes without it
    servo.Reset(0)
    servo.UpdateState(0)
    got = np.array(servo.cmdsOutMsg.read().gimbalTorque[:4])
    c, s = np.cos(THETA)[:, None], np.sin(THETA)[:, None]
    spin = ARRAY.rotor_axes * c + ARRAY.torque_axes * s
    trans = ARRAY.torque_axes * c - ARRAY.rotor_axes * s
    ws, wt = spin @ omega, trans @ omega
    per = inertia.per_cmg(4)
    expected = per["gimbal"] * 40.0 * (ref - rates) - (per["spin"] - per["transverse"]) * ws * wt - 10.0 * wt
    np.testing.assert_allclose(got, expected, rtol=1e-12)


@pytest.mark.parametrize("gyroscopic", ["cancel", "none"])
@pytest.mark.parametrize("scale", [1.0, 40.0])  # 40 N m: the commands are clipped to 2 rad/s
def test_one_step_is_the_law_s_rates(gyroscopic, scale):
    module = CMGSteering(ARRAY, "sr+null", gyroscopic=gyroscopic)
    tau, omega = scale * np.array([1.0, -0.5, 0.2]), np.array([0.01, 0.02, -0.03])
    keep = subscribe_messages(module, tau, omega, THETA)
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
    keep = subscribe_messages(module, [0.3, 0.1, -0.2], np.zeros(3), angles)
    module.Reset(0)
    module.UpdateState(0)
    got = np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    expected = laws.get("sr+lg").rates(locked, angles[[0, 1, 3]], -np.array([0.3, 0.1, -0.2])).theta_dot
    assert got[2] == 0.0 and keep
    np.testing.assert_allclose(got[[0, 1, 3]], expected, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("on_error", ["hold", "zero", "raise"])
def test_a_law_error_holds_zeros_or_raises(on_error):
    module = CMGSteering(ARRAY, "sr", on_error=on_error)
    keep = subscribe_messages(module, [1.0, 0.0, 0.0], np.zeros(3), THETA)
    module.Reset(0)
    module.UpdateState(0)
    first = np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    # beyond any request: MagnitudeError
    keep += subscribe_messages(module, [1e20, 0.0, 0.0], np.zeros(3), THETA)
    if on_error == "raise":
        with pytest.raises(MagnitudeError):
            module.UpdateState(10_000_000)
        return
    module.UpdateState(10_000_000)
    got = np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    assert isinstance(module.last_error, MagnitudeError)
    np.testing.assert_array_equal(got, first if on_error == "hold" else np.zeros(4))


def test_lock_holds_a_gimbal_and_the_law_steers_the_others():
    module = CMGSteering(ARRAY, "sr", record=True, hold_gain=10.0)
    keep = subscribe_messages(module, [0.3, 0.1, -0.2], np.zeros(3), THETA)
    module.Reset(0)
    module.lock(1, angle=0.25)
    module.UpdateState(0)
    got = np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    locked = ARRAY.with_locked([1], [0.25])
    expected = laws.get("sr").rates(locked, THETA[[0, 2, 3]], -np.array([0.3, 0.1, -0.2])).theta_dot
    np.testing.assert_allclose(got[[0, 2, 3]], expected, rtol=1e-12, atol=1e-14)
    assert got[1] == pytest.approx(-10.0 * (THETA[1] - 0.25), rel=1e-14)
    module.unlock(1)
    module.lock(3)  # held where it is at the next step
    module.UpdateState(10_000_000)
    got = np.array(module.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    assert module.locked == {3: THETA[3]} and got[3] == 0.0 and keep
    history = module.history()
    assert history["locked"].tolist() == [1, 1] and history["t"].tolist() == [0.0, 0.01]
    assert np.all(history["m"] > 0.0) and not history["failed"].any()
    with pytest.raises(LockedGimbalError, match="not locked"):
        module.unlock(0)
    with pytest.raises(LockedGimbalError, match=r"\[0, 4\)"):
        module.lock(4)
    with pytest.raises(LockedGimbalError, match="at least 3"):
        module.lock(0)  # 3 is held: one more leaves two


def test_bad_module_arguments_are_named():
    with pytest.raises(UnknownNameError, match="cancel, none"):
        CMGSteering(ARRAY, "sr", gyroscopic="yes")
    with pytest.raises(UnknownNameError, match="hold, zero, raise"):
        CMGSteering(ARRAY, "sr", on_error="ignore")
    with pytest.raises(ParameterError, match="rate_limit"):
        CMGSteering(ARRAY, "sr", rate_limit=0.0)


def test_basilisk_s_velocity_steering_at_rest_is_qpsteer_s_mp():
    """vscmgVelocitySteering with the wheel weight 0 at rest: the Moore-Penrose rates of -tau."""
    from Basilisk.fswAlgorithms import vscmgVelocitySteering

    steer = vscmgVelocitySteering.VscmgVelocitySteering()
    steer.setW0_s([0.0] * 4)
    steer.setW_g([1.0] * 4)
    steer.setMu(0.0)
    tau = np.array([1.0, -0.5, 0.2])
    torque = messaging.CmdTorqueBodyMsgPayload()
    torque.torqueRequestBody = list(tau)
    speeds = messaging.VSCMGSpeedMsgPayload()
    speeds.gimbalAngles = list(THETA) + [0.0] * 32
    speeds.wheelSpeeds = [10.0 / 0.02] * 4 + [0.0] * 32
    keep = [
        messaging.VSCMGArrayConfigMsg().write(array_config_message(ARRAY, THETA, 0.02)),
        messaging.CmdTorqueBodyMsg().write(torque),
        messaging.NavAttMsg().write(messaging.NavAttMsgPayload()),
        messaging.AttGuidMsg().write(messaging.AttGuidMsgPayload()),
        messaging.VSCMGSpeedMsg().write(speeds),
    ]
    steer.vscmgParamsInMsg.subscribeTo(keep[0])
    steer.vehControlInMsg.subscribeTo(keep[1])
    steer.attNavInMsg.subscribeTo(keep[2])
    steer.attGuideInMsg.subscribeTo(keep[3])
    steer.speedsInMsg.subscribeTo(keep[4])
    steer.SelfInit()
    steer.Reset(0)
    steer.UpdateState(0)
    got = np.array(steer.vscmgRefStatesOutMsg.read().gimbalRates[:4])
    np.testing.assert_allclose(
        got, laws.get("mp").rates(ARRAY, THETA, -tau).theta_dot, rtol=1e-12, atol=1e-14
    )


SLEW = load_attitude_problem("slew_60deg")


@pytest.fixture(scope="module")
def slew_runs():
    """The first 2 s of the 60 deg slew under sr+null: qpsteer's plant and Basilisk's."""
    short = replace(SLEW, t_end=2.0)
    return qpsteer_run(short, "sr+null"), run_problem(SLEW, "sr+null", t_end=2.0)


def test_a_closed_loop_in_basilisk_is_simulate_attitude_s(slew_runs):
    """2 s of the slew: 0.03 deg and 0.01 rad of qpsteer's run; Basilisk's momentum kept to 1e-9."""
    ours, theirs = slew_runs
    assert theirs.success and theirs.t.tolist() == ours.t.tolist()
    assert float(np.max(error_angle(theirs.q, ours.q))) < np.radians(0.03)
    assert float(np.max(np.abs(theirs.theta - ours.theta))) < 0.01
    assert theirs.momentum_residual() < 1e-9
    assert float(np.max(np.abs(theirs.theta_dot))) <= 2.0
    assert theirs.meta["engine"] == "basilisk" and theirs.meta["rotors"] == "matched"
    row = attitude_summary(theirs, SLEW.rate_limit, problem=SLEW.name, h_ref=SLEW.array.h_ref)
    assert row["status"] == "success" and row["law"] == "sr+null"


def test_the_gyroscopic_choice_is_visible(slew_runs):
    """Basilisk's chain (no omega x h in the request) moves the attitude further from qpsteer's."""
    ours, cancelled = slew_runs
    plain = run_problem(SLEW, "sr+null", t_end=2.0, gyroscopic="none")
    near = float(np.max(error_angle(cancelled.q, ours.q)))
    assert float(np.max(error_angle(plain.q, ours.q))) > 2.0 * near


def test_a_failed_gimbal_problem_flies_in_basilisk():
    problem = load_attitude_problem("slew_cone6_failed")
    short = replace(problem, t_end=1.0)
    ours, theirs = qpsteer_run(short, "sr+lg"), run_problem(problem, "sr+lg", t_end=1.0)
    assert theirs.success and theirs.theta.shape == ours.theta.shape
    assert float(np.max(error_angle(theirs.q, ours.q))) < np.radians(0.03)
    assert float(np.max(np.abs(theirs.theta - ours.theta))) < 0.01


def test_run_problem_refuses_what_basilisk_cannot_fly():
    with pytest.raises(ParameterError, match="triangle inequality"):
        run_problem(load_attitude_problem("valk_fig4"), "dsea", t_end=0.1)  # J_B z = 500 > 214 + 201
    with pytest.raises(ParameterError, match="ideal servo"):
        run_problem(replace(SLEW, servo_type="ideal", servo_params={}), "sr", t_end=0.1)
    with pytest.raises(UnknownNameError, match="matched, realistic"):
        run_problem(SLEW, "sr", t_end=0.1, rotors="heavy")
    with pytest.raises(ParameterError, match="pair"):
        run_problem(SLEW, "sr", t_end=0.1, rotors=(1.0,))
    with pytest.raises(ParameterError, match="multiple"):
        run_problem(SLEW, "sr", t_end=0.1, step=0.003)


def test_a_singular_run_stops_as_qpsteer_s_does():
    problem = load_attitude_problem("valk_x_clipped")
    ours, theirs = qpsteer_run(problem, "mp"), run_problem(problem, "mp")
    assert ours.status == theirs.status == "singular"
    assert abs(float(theirs.t[-1]) - float(ours.t[-1])) <= 0.1  # the same approach to the singularity
    assert np.all(np.isfinite(theirs.theta_dot_cmd)) and "stopped at t" in theirs.message


def test_slew_flies_in_basilisk_from_the_command_line(tmp_path):
    from qpsteer.cli import main

    assert (
        main(["slew", "slew_60deg", "--law", "sr", "--engine", "basilisk", "--out", str(tmp_path), "-q"]) == 0
    )
    assert "flown in Basilisk" in (tmp_path / "slew_summary.md").read_text()
    assert (tmp_path / "slew_60deg_sr.png").stat().st_size > 0
    assert main(["slew", "valk_fig4", "--engine", "basilisk", "--out", str(tmp_path), "-q"]) == 2


def test_basilisk_s_own_module_flies_from_the_command_line(tmp_path):
    """``--law vscmgVelocitySteering``: Basilisk's module, in the summary; refused in qpsteer's plant."""
    from qpsteer.cli import main

    argv = ["slew", "slew_60deg", "--law", "vscmgVelocitySteering", "--out", str(tmp_path), "-q"]
    assert main([*argv, "--engine", "basilisk"]) == 0
    rows = (tmp_path / "slew_summary.csv").read_text().splitlines()
    assert len(rows) == 2 and ",vscmgVelocitySteering,success," in rows[1]
    assert (tmp_path / "slew_60deg_vscmgVelocitySteering.png").stat().st_size > 0
    assert main(argv) == 2  # qpsteer's own plant has no Basilisk module


@pytest.mark.slow
def test_the_basilisk_page_says_what_the_code_prints():
    """docs/basilisk.md's comparison tables and its cost tables' rows (python docs/_numbers.py there)."""
    from conftest import docs_numbers

    numbers = docs_numbers()
    diffs = numbers.check(only={"basilisk", "basilisk-bench"})
    hint = "run python docs/_numbers.py --only basilisk,basilisk-bench in Basilisk's environment:\n"
    assert not diffs, hint + "\n".join(diffs)
