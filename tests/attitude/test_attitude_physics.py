"""Physics of qpsteer.attitude: quaternions, the rigid body with its CMG array, the PD's linear response.

Every expected value here is computed independently of the package: rotation matrices from
Rodrigues' formula, the quaternion rate from the 4 x 4 Omega matrix, Euler's equations integrated by
scipy, the linear second-order response in closed form.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import qpsteer
from qpsteer.attitude import (
    EigenaxisSlew,
    GimbalServo,
    IdealServo,
    MomentReference,
    QuaternionPD,
    Spacecraft,
    quaternion,
    simulate_attitude,
)
from qpsteer.errors import NonFiniteError, ParameterError, ShapeError
from qpsteer.laws.protocol import SteeringLaw, Step

INERTIA = np.diag([214.0, 201.0, 50.0])  # Valk et al. 2018, Table 2, kg m^2
BETA_VALK = math.degrees(math.acos(0.6))


def rodrigues(axis, angle):
    """Rotation matrix of ``angle`` about the unit ``axis`` (active, right-handed)."""
    e = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def omega_matrix(w):
    """The 4 x 4 matrix with q_dot = 1/2 Omega(w) q for scalar-first q and body rates w."""
    w1, w2, w3 = w
    return np.array([[0, -w1, -w2, -w3], [w1, 0, w3, -w2], [w2, -w3, 0, w1], [w3, w2, -w1, 0]])


class Program(SteeringLaw):
    """A prescribed gimbal-rate program theta_dot(t) = a sin(w t + p), ignoring the request."""

    name = "program"
    timed = True

    def __init__(self, amplitude, frequency, phase):
        self.a, self.w, self.p = (np.asarray(v, float) for v in (amplitude, frequency, phase))

    def _step(self, array, theta, hdot):
        return self._step_at(array, theta, hdot, 0.0)

    def _step_at(self, array, theta, hdot, t):
        rates = self.a * np.sin(self.w * t + self.p)
        return Step(
            theta_dot=rates, particular=rates, null=np.zeros_like(rates), m=0.0, k=0.0,
            torque_error=hdot - array.jacobian(theta) @ rates,
        )  # fmt: skip


def valk_spacecraft():
    return Spacecraft(INERTIA, qpsteer.pyramid(beta_deg=BETA_VALK, h0=10.0))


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


def program_run(servo, t_end, control_dt, dt, method="rk4"):
    sc = valk_spacecraft()
    law = Program([0.8, -0.5, 0.6, 0.3], [0.7, 1.1, 0.4, 1.9], [0.0, 1.0, 2.0, 0.5])
    traj = simulate_attitude(
        sc, law, MomentReference([0.0, 0.0, 0.0]), t_end, control_dt=control_dt, dt=dt, servo=servo,
        omega0=[0.02, -0.01, 0.03], theta0=[0.3, -0.2, 0.1, 0.4], method=method,
    )  # fmt: skip
    assert traj.status == "success", traj.message
    return sc, traj


@pytest.mark.slow
@pytest.mark.parametrize(
    ("servo", "dt"), [(GimbalServo(bandwidth=40.0, rate_limit=2.0), 0.002), (IdealServo(), 0.01)]
)
def test_inertial_momentum_conserved_over_100_s(servo, dt):
    sc, traj = program_run(servo, 100.0, 0.01, dt)
    H = sc.inertial_momentum(traj.q, traj.omega, traj.theta)
    drift = np.max(np.linalg.norm(H - H[0], axis=1)) / np.linalg.norm(H[0])
    assert drift < 1e-9
    assert np.ptp(np.linalg.norm(traj.h, axis=1)) > 1.0  # the array momentum really moved
    np.testing.assert_allclose(np.linalg.norm(traj.q, axis=1), 1.0, atol=1e-14)
    assert traj.momentum_residual() < 1e-9


def test_kinetic_energy_changes_by_the_work_of_the_gimbal_torques():
    # d/dt (1/2 w.J_B w) = w.(-w x H - J(theta) theta_dot) = -w.(J(theta) theta_dot)
    # An ideal servo holds theta_dot = u_k over [t_k, t_k+1): the power is smooth inside each interval,
    # so the trapezoid rule per interval (both ends with u_k) integrates it to O(dt^2).
    sc, traj = program_run(IdealServo(), 10.0, 0.002, 0.001)
    J = sc.array.jacobian(traj.theta)  # (N, 3, n)
    u = traj.theta_dot[:-1]
    left = -np.einsum("ni,nij,nj->n", traj.omega[:-1], J[:-1], u)
    right = -np.einsum("ni,nij,nj->n", traj.omega[1:], J[1:], u)
    work = np.concatenate([[0.0], np.cumsum(0.5 * (left + right) * np.diff(traj.t))])
    energy = 0.5 * np.einsum("ni,ij,nj->n", traj.omega, INERTIA, traj.omega)
    change = energy - energy[0]
    assert np.max(np.abs(change)) > 1e-3  # the energy does change
    assert np.max(np.abs(change - work)) < 1e-6 * np.max(np.abs(change))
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


def linear_response(t, phi0, wn, zeta):
    """phi(t) of phi'' + 2 zeta wn phi' + wn^2 phi = 0 from (phi0, 0), underdamped."""
    wd = wn * math.sqrt(1 - zeta**2)
    return phi0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


def test_small_angle_step_matches_linear_second_order():
    # tau = -J_B (kp q_e + kv w) with q_e ~ phi / 2 gives phi'' + kv phi' + kp/2 phi = 0:
    # wn = sqrt(kp / 2), zeta = kv / (2 wn). Sampled at Valk's 100 Hz; the zero-order hold's
    # half-sample delay costs about 0.4 % of phi0 here.
    kp, kv, phi0 = 7.0, 3.0, 1e-3
    sc = valk_spacecraft()
    axis = np.array([1.0, 2.0, -3.0]) / math.sqrt(14.0)
    q0 = quaternion.from_axis_angle(axis, phi0)
    traj = simulate_attitude(
        sc, "mp", QuaternionPD(kp, kv), 6.0, control_dt=0.01, dt=0.001, servo=IdealServo(), q0=q0,
    )  # fmt: skip
    assert traj.status == "success"
    np.testing.assert_allclose(traj.torque, traj.torque_cmd, atol=1e-9)  # the ideal array delivers it
    wn = math.sqrt(kp / 2)
    expected = np.abs(linear_response(traj.t, phi0, wn, kv / (2 * wn)))
    assert np.max(np.abs(traj.error_angle - expected)) < 0.01 * phi0
    # the other reading of the gains (wn = sqrt(kp), zeta = kv / (2 sqrt(kp))) is far off
    wrong = np.abs(linear_response(traj.t, phi0, math.sqrt(kp), kv / (2 * math.sqrt(kp))))
    assert np.max(np.abs(traj.error_angle - wrong)) > 0.05 * phi0


def test_pd_torque_known_values():
    sc = valk_spacecraft()
    q = quaternion.from_axis_angle([0, 0, 1], 0.2)
    w = np.array([0.01, 0.0, -0.02])
    qe_vec = np.array([0, 0, math.sin(0.1)])
    valk = QuaternionPD(7.0, 3.0).torque(0.0, q, w, np.zeros(3), sc)
    np.testing.assert_allclose(valk, -INERTIA @ (7.0 * qe_vec + 3.0 * w), atol=1e-13)
    wie = QuaternionPD(50.0, 80.0, form="wie").torque(0.0, q, w, np.zeros(3), sc)
    np.testing.assert_allclose(wie, -(50.0 * qe_vec + 80.0 * w), atol=1e-13)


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
