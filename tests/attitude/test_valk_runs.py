"""The multibody spacecraft (gimbal and wheel inertia), the MRP PD, and Valk et al.'s runs.

The equations of motion are checked against their definitions, not against a second copy of them:
the total angular momentum H and each assembly's momentum h_A are written from the state
(``Spacecraft.body_momentum``, the assembly sum below), and the plant's ``dx/dt`` must make
``d/dt (R(q) H) = R(q) M_ext`` and, for a speed loop, ``g . d/dt (R(q) h_A) = I_g a`` (finite
differences along dx/dt). Valk et al.'s Figs. 4 and 5 are compared feature by feature
(:mod:`qpsteer.attitude.valk`).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import measures  # the measurements docs/attitude.md quotes
import numpy as np
import pytest

import qpsteer
from qpsteer.attitude import (
    CMGInertia,
    ComputedTorqueServo,
    GimbalServo,
    IdealServo,
    MomentReference,
    QuaternionPD,
    Spacecraft,
    simulate_attitude,
)
from qpsteer.attitude.plant import Plant
from qpsteer.attitude.problem import load_attitude_problem, loads_attitude_problem, run_problem
from qpsteer.attitude.quaternion import rotate
from qpsteer.attitude.valk import PUBLISHED, feature_rows, manipulability, measure, plot_published
from qpsteer.errors import ParameterError, ProblemFileError, ShapeError, UnknownNameError

BETA_VALK = measures.BETA_VALK
ARRAY = qpsteer.pyramid(beta_deg=BETA_VALK, h0=10.0)
INERTIA = CMGInertia(*measures.CMG_INERTIA)  # every term non-zero (Valk's gimbal is massless)


def _assembly_momenta(sc: Spacecraft, theta, omega, theta_dot) -> np.ndarray:
    """Each CMG assembly's angular momentum h_A,i (n, 3), body frame, from its definition."""
    c = sc.per_cmg_inertia
    arr = sc.array
    out = []
    for i in range(arr.n):
        ct, st = math.cos(theta[i]), math.sin(theta[i])
        r = arr.rotor_axes[i] * ct + arr.torque_axes[i] * st
        t = arr.torque_axes[i] * ct - arr.rotor_axes[i] * st
        g = arr.gimbal_axes[i]
        w = omega + theta_dot[i] * g
        inertia = (
            c["spin"][i] * np.outer(r, r)
            + c["transverse"][i] * np.outer(t, t)
            + c["gimbal"][i] * np.outer(g, g)
        )
        out.append(inertia @ w + arr.h0[i] * r)
    return np.array(out)


def _state(rng):
    q = rng.normal(size=4)
    return np.concatenate(
        [q / np.linalg.norm(q), rng.normal(0, 0.2, 3), rng.uniform(-3, 3, 4), rng.normal(0, 1.5, 4)]
    )


@pytest.mark.parametrize("servo_cls", [ComputedTorqueServo, GimbalServo])
def test_plant_derivative_conserves_the_momentum_and_obeys_the_gimbal_equation(servo_cls):
    rng = np.random.default_rng(7)
    sc = Spacecraft([214.0, 201.0, 500.0], ARRAY, cmg_inertia=INERTIA)
    external = np.array([0.3, -0.2, 0.5])
    servo = servo_cls(bandwidth=40.0, rate_limit=None)
    plant = Plant(sc, servo, lambda t: external)
    for _ in range(5):
        x = _state(rng)
        command = rng.normal(0, 1.0, 4)
        dx = np.array(plant.rhs(0.0, x.tolist(), command.tolist()))

        def total(y):
            q, w, th, td = y[:4] / np.linalg.norm(y[:4]), y[4:7], y[7:11], y[11:]
            return rotate(q, sc.body_momentum(w, th, td))

        eps = 1e-6
        dH = (total(x + eps * dx) - total(x - eps * dx)) / (2 * eps)
        np.testing.assert_allclose(dH, rotate(x[:4], external), atol=1e-6)
        # the gimbal's own equation: the motor torque about g is I_g times the servo's acceleration
        accel = np.array(servo.acceleration(command.tolist(), x[11:].tolist()))
        if servo_cls is GimbalServo:

            def assembly(y):
                q = y[:4] / np.linalg.norm(y[:4])
                return np.array([rotate(q, h) for h in _assembly_momenta(sc, y[7:11], y[4:7], y[11:])])

            dA = (assembly(x + eps * dx) - assembly(x - eps * dx)) / (2 * eps)
            g_inertial = np.array([rotate(x[:4], g) for g in ARRAY.gimbal_axes])
            np.testing.assert_allclose(
                np.sum(dA * g_inertial, axis=1), INERTIA.per_cmg(4)["gimbal"] * accel, atol=1e-5
            )
        else:
            np.testing.assert_array_equal(dx[11:], accel)  # computed torque: exactly the command


def test_body_momentum_is_the_sum_of_hub_and_assemblies():
    rng = np.random.default_rng(3)
    sc = Spacecraft([214.0, 201.0, 500.0], ARRAY, cmg_inertia=INERTIA)
    x = _state(rng)
    w, th, td = x[4:7], x[7:11], x[11:]
    expected = sc.inertia @ w + _assembly_momenta(sc, th, w, td).sum(axis=0)
    np.testing.assert_allclose(sc.body_momentum(w, th, td), expected, rtol=1e-13, atol=1e-12)
    with pytest.raises(ParameterError, match="theta_dot"):
        sc.body_momentum(w, th)


def test_negligible_inertias_give_the_rigid_model():
    rng = np.random.default_rng(5)
    rigid = Plant(Spacecraft([214.0, 201.0, 500.0], ARRAY), GimbalServo(rate_limit=None), None)
    tiny = Plant(
        Spacecraft([214.0, 201.0, 500.0], ARRAY, CMGInertia(0.0, 0.0, 0.0, 1e-12, 0.0)),
        ComputedTorqueServo(rate_limit=None),
        None,
    )
    for _ in range(5):
        x, u = _state(rng).tolist(), rng.normal(size=4).tolist()
        np.testing.assert_allclose(tiny.rhs(0.0, x, u), rigid.rhs(0.0, x, u), rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("servo_cls", [ComputedTorqueServo, GimbalServo])
def test_six_second_tumbling_run_conserves_the_inertial_momentum(servo_cls):
    """Issue 27: a 6 s run at 1 ms RK4 drifts by no more than 1e-9 of |H| (docs/valk.md quotes it)."""
    name = {ComputedTorqueServo: "computed", GimbalServo: "gimbal"}[servo_cls]
    traj = measures.tumbling_run(name)
    assert traj.status == "success"
    assert measures.tumbling_drift(name) <= 1e-9
    H = traj.inertial_momentum()
    # the rigid formula misses the gimbal momentum: it is not conserved
    rigid = rotate(traj.q, traj.omega @ traj.inertia + traj.h)
    assert np.max(np.linalg.norm(rigid - rigid[0], axis=1)) > 1e3 * np.max(np.linalg.norm(H - H[0], axis=1))


def test_ideal_servo_and_a_massless_gimbal_speed_loop_are_refused():
    sc = Spacecraft([214.0, 201.0, 500.0], ARRAY, cmg_inertia=CMGInertia.valk())
    with pytest.raises(ParameterError, match="ideal servo"):
        simulate_attitude(sc, "sr", MomentReference([1.0, 0, 0]), 0.1, servo=IdealServo())
    no_gimbal = Spacecraft([214.0, 201.0, 500.0], ARRAY, cmg_inertia=CMGInertia(0, 0, 0, 0.02, 0.0))
    with pytest.raises(ParameterError, match="ComputedTorqueServo"):
        simulate_attitude(no_gimbal, "sr", MomentReference([1.0, 0, 0]), 0.1, servo=GimbalServo())


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"wheel_spin": 0.0}, ParameterError),
        ({"gimbal_axis": -0.1}, ParameterError),
        ({"gimbal_spin": float("nan")}, ParameterError),
        ({"wheel_transverse": [0.01, 0.01]}, ShapeError),
    ],
)
def test_cmg_inertia_errors(kwargs, error):
    with pytest.raises(error):
        Spacecraft([1.0, 1.0, 1.0], ARRAY, cmg_inertia=CMGInertia(**kwargs))


def test_mrp_pd_is_valk_s_law_and_its_linear_modes():
    sc = Spacecraft([214.0, 201.0, 500.0], ARRAY)
    phi = 1e-4
    q = np.array([math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0])
    mrp = QuaternionPD(7.0, 3.0, form="mrp").torque(0.0, q, np.zeros(3), np.zeros(3), sc)
    quat = QuaternionPD(7.0, 3.0, form="inertia").torque(0.0, q, np.zeros(3), np.zeros(3), sc)
    np.testing.assert_allclose(mrp, [-214.0 * 7.0 * math.tan(phi / 4), 0, 0], rtol=1e-12)
    np.testing.assert_allclose(quat, [-214.0 * 7.0 * math.sin(phi / 2), 0, 0], rtol=1e-12)
    pd = QuaternionPD(7.0, 3.0, form="mrp")
    np.testing.assert_allclose(pd.natural_frequency(), math.sqrt(7.0 / 4.0))
    np.testing.assert_allclose(pd.damping_ratio(), 3.0 / (2.0 * math.sqrt(7.0 / 4.0)))
    assert QuaternionPD(7.0, 3.0).natural_frequency()[0] == pytest.approx(math.sqrt(3.5))
    wie = QuaternionPD(50.0, 80.0, form="wie")
    assert wie.natural_frequency([214.0, 201.0, 500.0])[0] == pytest.approx(math.sqrt(50.0 / 428.0))
    # the shadow set: an error beyond 180 deg is taken the short way, |sigma| <= 1
    far = np.array([math.cos(3.0), math.sin(3.0), 0.0, 0.0])  # a 6 rad rotation about X = -0.28 rad
    assert QuaternionPD(7.0, 3.0, form="mrp").torque(0.0, far, np.zeros(3), np.zeros(3), sc)[0] > 0.0


# The quaternion form's linear mode (zeta = 0.80) overshoots by exp(-pi zeta / sqrt(1 - zeta^2)) = 1.5 %;
# issue 27 quoted 2.5 %, which this model does not give (1.3 % with the servo and the 100 Hz hold).
_ZETA = 3.0 / (2.0 * math.sqrt(3.5))


@pytest.mark.parametrize(
    ("form", "half_time", "overshoot"),
    [("mrp", 1.36, 0.0), ("inertia", 0.80, math.exp(-math.pi * _ZETA / math.sqrt(1.0 - _ZETA**2)))],
)
def test_one_degree_offset_settles_as_its_linear_mode(form, half_time, overshoot):
    """Issue 27's half-times (1.36 s for the MRP form, 0.80 s for the quaternion one) and the linear
    modes' overshoot (none: zeta = 1.13; 1.5 %: zeta = 0.80)."""
    assert measures.offset_run(form).status == "success"
    assert measures.half_time(form) == pytest.approx(half_time, abs=0.02)
    assert measures.overshoot(form) == pytest.approx(overshoot, abs=0.003)


def test_old_names_warn_and_mean_what_they_meant():
    with pytest.warns(DeprecationWarning, match="inertia"):
        old = QuaternionPD(7.0, 3.0, form="valk")
    assert old.form == "inertia"
    with pytest.warns(DeprecationWarning, match="valk_x_clipped"):
        problem = load_attitude_problem("valk_x")
    assert problem.name == "valk_x_clipped"


def test_valk_problem_files_are_their_code_s_runs():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fig4, fig5, fig6 = (load_attitude_problem(f"valk_fig{k}") for k in (4, 5, 6))
    for p in (fig4, fig5, fig6):
        np.testing.assert_array_equal(p.spacecraft.inertia, np.diag([214.0, 201.0, 500.0]))
        assert isinstance(p.servo(), ComputedTorqueServo) and p.servo().rate_limit is None
        assert p.spacecraft.cmg_inertia == CMGInertia.valk()
        assert (p.dt, p.control_dt) == (0.001, 0.01)
    assert (fig4.t_end, fig5.t_end) == (5.0, 6.0)
    assert fig5.compare == ("dsea", "o-dsr") and fig4.compare == ("dsea",)
    assert fig5.law("o-dsr").weights == (0.001, 0.1, 0.1, 0.1)
    np.testing.assert_allclose(fig4.maneuver.hdot(0.0), [50**0.5, 50**0.5, 0.0], atol=1e-12)
    # Fig. 6 starts in the external singular state with zero total momentum (their InitialAngularVelocity)
    H = fig6.spacecraft.body_momentum(fig6.omega0, fig6.theta0, np.zeros(4))
    assert np.linalg.norm(H) < 1e-12 and np.linalg.norm(fig6.omega0) > 0.1


@pytest.mark.parametrize(
    ("change", "key"),
    [
        (("wheel_spin = 0.02", "wheel_spin = -0.02"), "cmg_inertia"),
        (("clip = false", "clip = 0"), "servo.clip"),
        (('type = "computed-torque"', 'type = "ideal"\n#'), "servo"),
        (('compare = ["dsea", "o-dsr"]', 'compare = ["dsea", "o-dsx"]'), "compare"),
        (("wheel_spin = 0.02", "wheel_spn = 0.02"), "wheel_spin"),
    ],
)
def test_problem_file_errors_name_the_key(change, key):
    text = load_attitude_problem("valk_fig5").path.read_text(encoding="utf-8").replace(*change)
    with pytest.raises(ProblemFileError, match=key):
        loads_attitude_problem(text, path="fig5.toml")


@pytest.fixture(scope="module")
def published_runs():
    runs = {}
    for problem_name, laws in PUBLISHED.items():
        problem = load_attitude_problem(problem_name)
        for law in laws:
            runs[problem_name, law] = (problem, run_problem(problem, law))
    return runs


def test_every_published_feature_is_within_its_reading(published_runs):
    for (problem_name, law), (_, traj) in published_runs.items():
        assert traj.status == "success"
        assert traj.momentum_residual() < 1e-9
        for feature, value in measure(problem_name, law, traj, 10.0):
            assert abs(value - feature.paper) <= feature.reading, (problem_name, law, feature.name, value)
        assert all(row.endswith("| yes |") for row in feature_rows(problem_name, law, traj, 10.0))


def test_mirror_start_keeps_the_robust_features():
    """The Fig. 5 DSEA run is on a knife edge: a 1e-9 rad start of gimbal 1 may take the mirror escape;
    the features compared (|theta_2|, delta_man, the moment) hold either way."""
    problem = load_attitude_problem("valk_fig5")
    moved = dataclasses.replace(
        problem, maneuver=dataclasses.replace(problem.maneuver, theta0=np.array([1e-9, 0, 0, 0]))
    )
    traj = run_problem(moved, "dsea")
    for feature, value in measure("valk_fig5", "dsea", traj, 10.0):
        assert abs(value - feature.paper) <= feature.reading, (feature.name, value)


def test_without_the_inertias_only_the_transients_move(published_runs):
    problem, on = published_runs["valk_fig5", "o-dsr"]
    off = run_problem(problem.without_cmg_inertia(), "o-dsr")
    assert np.max(np.abs(on.theta - off.theta)) < 1e-2
    assert abs(on.torque[0] @ [1, 0, 0]) > 0.1 and np.linalg.norm(off.torque[0]) < 1e-12
    assert np.max(np.abs(manipulability(on, 10.0) - manipulability(off, 10.0))) < 1e-2


def test_published_panels_are_drawn(published_runs):
    _, traj = published_runs["valk_fig5", "dsea"]
    fig = plot_published("valk_fig5", {"dsea": traj}, 10.0)
    assert len(fig.axes) == 4 and fig.axes[1].get_ylabel() == "δ_man (-)"
    with pytest.raises(UnknownNameError, match="valk_fig5"):
        plot_published("valk_fig9", {"dsea": traj}, 10.0)


@pytest.mark.slow
def test_published_panels_are_legible(published_runs):
    from legibility import overlaps

    for problem_name, laws in PUBLISHED.items():
        runs = {law: published_runs[problem_name, law][1] for law in laws}
        assert overlaps(plot_published(problem_name, runs, 10.0)) == [], problem_name


@pytest.mark.slow
@pytest.mark.parametrize("name", ["valk_fig6", "valk_fig7"])
def test_figs_6_and_7_fly_and_keep_their_momentum(name):
    problem = load_attitude_problem(name)
    for law in problem.compare:
        traj = run_problem(problem, law)
        assert traj.status == "success", traj.message
        H = traj.inertial_momentum()
        external = problem.external_moment if problem.external_moment is not None else np.zeros(3)
        # H_I(t) - H_I(0) = the integral of R(q) M_ext (the trapezoid rule on the samples)
        torque = rotate(traj.q, np.broadcast_to(external, traj.omega.shape))
        integral = np.concatenate(
            [[np.zeros(3)], np.cumsum(0.5 * (torque[1:] + torque[:-1]) * np.diff(traj.t)[:, None], axis=0)]
        )
        assert np.max(np.linalg.norm(H - H[0] - integral, axis=1)) < 1e-3 * max(
            1.0, np.linalg.norm(integral[-1])
        )
    if name == "valk_fig7":
        assert np.degrees(traj.error_angle[-1]) < 0.5  # the disturbance is rejected, fed forward
