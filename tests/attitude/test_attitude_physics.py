"""Physics of qpsteer.attitude: quaternions, the rigid body with its CMG array, the PD's linear response.

Every expected value here is computed independently of the package: rotation matrices from
Rodrigues' formula, the quaternion rate from the 4 x 4 Omega matrix, Euler's equations integrated by
scipy, the linear second-order response in closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from measures import (  # the measurements docs/attitude.md quotes
    INERTIA,
    Program,
    energy_change,
    energy_work_residual,
    linear_response,
    momentum_drift,
    pd_step_error,
    pd_step_run,
    program_run,
    valk_spacecraft,
)
from scipy.integrate import solve_ivp

import qpsteer
from qpsteer.attitude import (
    EigenaxisSlew,
    IdealServo,
    MomentReference,
    QuaternionPD,
    Spacecraft,
    quaternion,
    simulate_attitude,
)
from qpsteer.errors import NonFiniteError, ParameterError, ShapeError


def rodrigues(axis, angle):
    """Rotation matrix of ``angle`` about the unit ``axis`` (active, right-handed)."""
    e = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def omega_matrix(w):
    """The 4 x 4 matrix with q_dot = 1/2 Omega(w) q for scalar-first q and body rates w."""
    w1, w2, w3 = w
    return np.array([[0, -w1, -w2, -w3], [w1, 0, w3, -w2], [w2, -w3, 0, w1], [w3, w2, -w1, 0]])


# ---- quaternions ---------------------------------------------------------------------------------


def test_quaternion_rotation_matches_rodrigues(rng):
    for _ in range(20):
        axis, angle, v = rng.normal(size=3), rng.uniform(-3, 3), rng.normal(size=3)
        q = quaternion.from_axis_angle(axis, angle)
        R = rodrigues(axis, angle)
        np.testing.assert_allclose(quaternion.to_matrix(q), R, atol=1e-14)
        np.testing.assert_allclose(quaternion.rotate(q, v), R @ v, atol=1e-13)


def test_quaternion_product_composes_rotations(rng):
    for _ in range(20):
        a1, a2 = rng.normal(size=3), rng.normal(size=3)
        p, q = quaternion.from_axis_angle(a1, 1.1), quaternion.from_axis_angle(a2, -0.7)
        pq = quaternion.multiply(p, q)
        np.testing.assert_allclose(
            quaternion.to_matrix(pq), rodrigues(a1, 1.1) @ rodrigues(a2, -0.7), atol=1e-14
        )
        np.testing.assert_allclose(quaternion.multiply(p, quaternion.conjugate(p)), [1, 0, 0, 0], atol=1e-15)


def test_quaternion_derivative_is_omega_matrix_and_finite_difference(rng):
    q = quaternion.from_axis_angle([1, 2, -1], 0.9)
    w = np.array([0.3, -0.2, 0.5])
    np.testing.assert_allclose(quaternion.derivative(q, w), 0.5 * omega_matrix(w) @ q, atol=1e-15)
    # constant body rate: q(t) = q0 (x) exp(w t / 2), differentiated numerically
    eps = 1e-6
    qp = quaternion.multiply(q, quaternion.from_axis_angle(w, np.linalg.norm(w) * eps))
    qm = quaternion.multiply(q, quaternion.from_axis_angle(w, -np.linalg.norm(w) * eps))
    np.testing.assert_allclose((qp - qm) / (2 * eps), quaternion.derivative(q, w), atol=1e-9)


def test_error_quaternion_sign_and_angle():
    q_ref = quaternion.from_axis_angle([0, 0, 1], 0.3)
    q = quaternion.multiply(q_ref, quaternion.from_axis_angle([1, 0, 0], 0.5))
    qe = quaternion.error(q, q_ref)
    np.testing.assert_allclose(qe, [math.cos(0.25), math.sin(0.25), 0, 0], atol=1e-15)
    np.testing.assert_allclose(quaternion.error(-q, q_ref), qe, atol=1e-15)  # q and -q: one attitude
    assert quaternion.error_angle(-q, q_ref) == pytest.approx(0.5, abs=1e-14)
    # 350 deg one way is 10 deg the other: the shortest rotation
    q350 = quaternion.from_axis_angle([0, 1, 0], math.radians(350))
    assert quaternion.error_angle(q350, quaternion.IDENTITY) == pytest.approx(math.radians(10), abs=1e-13)
    assert quaternion.error(q350, quaternion.IDENTITY)[0] > 0
    assert quaternion.error(q350, quaternion.IDENTITY)[2] < 0  # about -y by 10 deg


def test_as_quaternion_rejects_bad_input():
    with pytest.raises(ParameterError):
        quaternion.as_quaternion([2.0, 0, 0, 0])
    with pytest.raises(NonFiniteError):
        quaternion.as_quaternion([np.nan, 0, 0, 0])
    with pytest.raises(ShapeError):
        quaternion.as_quaternion([1.0, 0, 0])


# ---- the spacecraft ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("inertia", "error"),
    [
        (np.diag([1.0, -1.0, 1.0]), ParameterError),
        ([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]], ParameterError),
        (np.zeros((3, 3)), ParameterError),
        (np.eye(2), ShapeError),
        ([1.0, np.inf, 1.0], NonFiniteError),
        ("diag", ShapeError),
    ],
)
def test_spacecraft_rejects_bad_inertia(inertia, error):
    with pytest.raises(error):
        Spacecraft(inertia, qpsteer.pyramid())


def test_spacecraft_request_and_internal_moment_are_inverse():
    sc = valk_spacecraft()
    tau, w, h = np.array([1.0, -2.0, 0.5]), np.array([0.01, 0.02, -0.03]), np.array([3.0, 1.0, -2.0])
    hdot = sc.request(tau, w, h)
    np.testing.assert_allclose(hdot, -tau - np.cross(w, h), atol=1e-15)
    np.testing.assert_allclose(sc.internal_moment(w, h, hdot), tau, atol=1e-15)


# ---- conservation and Euler's equations ----------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(("servo", "dt"), [("gimbal", 0.002), ("ideal", 0.01)])
def test_inertial_momentum_conserved_over_100_s(servo, dt):
    _, traj = program_run(servo, 100.0, 0.01, dt)
    assert momentum_drift(servo, str(dt)) < 1e-9
    assert np.ptp(np.linalg.norm(traj.h, axis=1)) > 1.0  # the array momentum really moved
    np.testing.assert_allclose(np.linalg.norm(traj.q, axis=1), 1.0, atol=1e-14)
    assert traj.momentum_residual() < 1e-9


def test_kinetic_energy_changes_by_the_work_of_the_gimbal_torques():
    # d/dt (1/2 w.J_B w) = w.(-w x H - J(theta) theta_dot) = -w.(J(theta) theta_dot)
    _, traj = program_run("ideal", 10.0, 0.002, 0.001)
    change = energy_change(traj)
    assert np.max(np.abs(change)) > 1e-3  # the energy does change
    assert energy_work_residual() < 1e-6
    energy = 0.5 * np.einsum("ni,ij,nj->n", traj.omega, INERTIA, traj.omega)
    np.testing.assert_allclose(traj.kinetic_energy(), energy, rtol=1e-14)


def test_locked_gimbals_obey_euler_and_conserve_energy():
    sc = valk_spacecraft()
    theta0 = np.array([0.3, -0.2, 0.1, 0.4])
    h = sc.array.momentum(theta0)
    w0 = np.array([0.05, -0.08, 0.12])
    locked = Program([0.0] * 4, [1.0] * 4, [0.0] * 4)
    traj = simulate_attitude(
        sc, locked, MomentReference([0.0, 0.0, 0.0]), 20.0, control_dt=0.01, dt=0.002, servo=IdealServo(),
        omega0=w0, theta0=theta0,
    )  # fmt: skip

    def euler(t, y):
        w, q = y[:3], y[3:]
        wdot = np.linalg.solve(INERTIA, -np.cross(w, INERTIA @ w + h))
        return np.concatenate([wdot, 0.5 * omega_matrix(w) @ q])

    ref = solve_ivp(
        euler, (0, 20.0), np.r_[w0, 1, 0, 0, 0], t_eval=traj.t, rtol=1e-12, atol=1e-14, method="DOP853"
    )
    np.testing.assert_allclose(traj.omega, ref.y[:3].T, atol=1e-10)
    np.testing.assert_allclose(traj.q, ref.y[3:].T / np.linalg.norm(ref.y[3:], axis=0)[:, None], atol=1e-9)
    energy = 0.5 * np.einsum("ni,ij,nj->n", traj.omega, INERTIA, traj.omega)
    assert np.max(np.abs(energy - energy[0])) < 1e-12 * energy[0]
    np.testing.assert_allclose(traj.theta, np.tile(theta0, (len(traj.t), 1)), atol=0)


# ---- the PD's linear response --------------------------------------------------------------------


def test_small_angle_step_matches_linear_second_order():
    # tau = -J_B (kp q_e + kv w) with q_e ~ phi / 2 gives phi'' + kv phi' + kp/2 phi = 0:
    # wn = sqrt(kp / 2), zeta = kv / (2 wn). Sampled at Valk's 100 Hz; the zero-order hold's
    # half-sample delay costs about 0.4 % of phi0 here.
    traj = pd_step_run()
    assert traj.status == "success"
    np.testing.assert_allclose(traj.torque, traj.torque_cmd, atol=1e-9)  # the ideal array delivers it
    assert np.max(traj.error_angle) == pytest.approx(1e-3, rel=1e-6)  # a 1 mrad step
    assert pd_step_error("sqrt(kp/2)") < 1.0  # per cent of the step
    # the other reading of the gains (wn = sqrt(kp), zeta = kv / (2 sqrt(kp))) is far off
    assert pd_step_error("sqrt(kp)") > 5.0


def test_linear_response_is_the_second_order_solution():
    t = np.linspace(0.0, 5.0, 2001)
    phi = linear_response(t, 1e-3, 1.87, 0.8)
    assert phi[0] == 1e-3
    dphi, ddphi = np.gradient(phi, t), np.gradient(np.gradient(phi, t), t)
    residual = ddphi + 2 * 0.8 * 1.87 * dphi + 1.87**2 * phi
    assert np.max(np.abs(residual[5:-5])) < 1e-3 * np.max(np.abs(ddphi))


def test_pd_torque_known_values():
    sc = valk_spacecraft()
    q = quaternion.from_axis_angle([0, 0, 1], 0.2)
    w = np.array([0.01, 0.0, -0.02])
    qe_vec = np.array([0, 0, math.sin(0.1)])
    valk = QuaternionPD(7.0, 3.0).torque(0.0, q, w, np.zeros(3), sc)
    np.testing.assert_allclose(valk, -INERTIA @ (7.0 * qe_vec + 3.0 * w), atol=1e-13)
    wie = QuaternionPD(50.0, 80.0, form="wie").torque(0.0, q, w, np.zeros(3), sc)
    np.testing.assert_allclose(wie, -(50.0 * qe_vec + 80.0 * w), atol=1e-13)


def _left(p: np.ndarray) -> np.ndarray:
    """The 4 x 4 matrix of ``q -> p (x) q`` (Hamilton, scalar first): an independent product."""
    p0, p1, p2, p3 = p
    return np.array([[p0, -p1, -p2, -p3], [p1, p0, -p3, p2], [p2, p3, p0, -p1], [p3, -p2, p1, p0]])


def _pd_reference(kp, kv, form, q, omega, q_ref, omega_ref, inertia):  # type: ignore[no-untyped-def]
    """The PD's moment from matrices: q_e = L(q_ref*) q, omega_e = omega - R(q_e)^T omega_ref."""
    qe = _left(q_ref * np.array([1.0, -1.0, -1.0, -1.0])) @ q
    qe = -qe if qe[0] < 0 else qe
    omega_e = omega - quaternion.to_matrix(qe).T @ omega_ref
    e = qe[1:] / (1.0 + qe[0]) if form == "mrp" else qe[1:]
    u = -(kp @ e + kv @ omega_e)
    return u if form == "wie" else inertia @ u


@pytest.mark.parametrize("form", ["inertia", "mrp", "wie"])
def test_pd_moment_with_full_gains_is_the_matrix_formula(form) -> None:
    """The scalar PD (every control step) against its matrix form: full gains, a full inertia, a
    moving reference, errors beyond 90 degrees (the sign of q_e flipped)."""
    from qpsteer.attitude.controllers import pd_moment, pd_torque

    rng = np.random.default_rng(5)
    flipped = 0
    for _ in range(200):
        a, b, c = (rng.normal(size=(3, 3)) for _ in range(3))
        kp, kv, inertia = a @ a.T + np.eye(3), b @ b.T + np.eye(3), 100.0 * (c @ c.T + np.eye(3))
        q, q_ref = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 4)))
        omega, omega_ref = rng.normal(0.0, 0.1, (2, 3))
        want = _pd_reference(kp, kv, form, q, omega, q_ref, omega_ref, inertia)
        got = pd_torque(kp, kv, form, q, omega, q_ref, omega_ref, inertia)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))
        lists = pd_moment(kp.tolist(), kv.tolist(), form, q.tolist(), omega.tolist(), q_ref.tolist(),
                          omega_ref.tolist(), inertia.tolist())  # fmt: skip
        assert lists == got.tolist()
        flipped += float(q_ref @ q) < 0.0
    assert 50 < flipped < 150


def test_the_quaternion_lists_are_the_arrays_bits() -> None:
    rng = np.random.default_rng(8)
    for _ in range(100):
        p, q = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 4)))
        v = rng.normal(size=3)
        np.testing.assert_allclose(quaternion.multiply_list(p.tolist(), q.tolist()), _left(p) @ q, atol=1e-15)
        assert quaternion.multiply(p, q).tolist() == quaternion.multiply_list(p.tolist(), q.tolist())
        assert quaternion.error(q, p).tolist() == quaternion.error_list(q.tolist(), p.tolist())
        assert quaternion.rotate(q, v).tolist() == quaternion.rotate_list(q.tolist(), v.tolist())
        np.testing.assert_allclose(quaternion.rotate(q, v), quaternion.to_matrix(q) @ v, atol=1e-14)
        np.testing.assert_array_equal(qpsteer.attitude.spacecraft.cross(q[1:], v), np.cross(q[1:], v))
    axis = np.array([1.0, -2.0, 0.5])
    norm = float(np.linalg.norm(axis))
    want = np.r_[math.cos(0.35), math.sin(0.35) * axis / norm]
    np.testing.assert_array_equal(quaternion.axis_angle(axis, norm, 0.7), want)


def test_the_rate_limit_clips_as_np_clip() -> None:
    """The servo's clip (scalar, every step): np.clip's values, NaN and -0.0 included."""
    from qpsteer.attitude import GimbalServo

    servo = GimbalServo()
    command = np.array([-5.0, -2.0, -0.0, 0.0, 1.999, 2.0, 7.0, np.nan])
    got = servo.saturate(command)
    want = np.clip(command, -servo.rate_limit, servo.rate_limit)
    np.testing.assert_array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(want))


def test_eigenaxis_profile_known_values():
    slew = EigenaxisSlew([1, 1, 1], math.radians(60), rate_limit=0.05, accel_limit=0.01)
    # ramps of 0.05 / 0.01 = 5 s, coast (pi/3 - 0.25) / 0.05 s
    assert slew.duration == pytest.approx(10 + (math.pi / 3 - 0.25) / 0.05, abs=1e-12)
    assert slew.profile(5.0) == pytest.approx((0.125, 0.05, 0.0))
    assert slew.profile(slew.duration + 1)[0] == pytest.approx(math.pi / 3, abs=1e-15)
    t = np.linspace(0, slew.duration, 20001)
    rates = np.array([slew.profile(s)[1] for s in t])
    assert np.trapezoid(rates, t) == pytest.approx(math.pi / 3, rel=1e-7)
    short = EigenaxisSlew([0, 0, 1], 0.01, rate_limit=0.05, accel_limit=0.01)  # triangle
    assert short.peak_rate == pytest.approx(math.sqrt(0.01 * 0.01))
    q_end = slew.reference(100.0)
    np.testing.assert_allclose(quaternion.to_matrix(q_end), rodrigues([1, 1, 1], math.pi / 3), atol=1e-14)


def test_rotating_one_vector_is_the_batched_rotation_bit_for_bit() -> None:
    """The one-vector path (every control step) does the batched form's operations, in its order."""
    from qpsteer.attitude import quaternion

    rng = np.random.default_rng(11)
    q = rng.standard_normal((500, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    v = rng.standard_normal((500, 3)) * 10.0 ** rng.uniform(-3, 3, (500, 1))
    batched = quaternion.rotate(q, v)
    one = np.array([quaternion.rotate(q[i], v[i]) for i in range(500)])
    assert np.array_equal(one, batched)
