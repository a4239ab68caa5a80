"""The closed loop of qpsteer.attitude: integrators, servos, sampling, outcomes, bad input, output files."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from measures import valk_spacecraft  # Valk's body on their pyramid

import qpsteer
from qpsteer.attitude import (
    EigenaxisSlew,
    GimbalServo,
    IdealServo,
    MomentReference,
    QuaternionPD,
    quaternion,
    simulate_attitude,
)
from qpsteer.errors import (
    InputTypeError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    SignatureError,
    TorqueRequestError,
    UnknownNameError,
)
from qpsteer.laws.protocol import SteeringLaw, Step

ZERO = MomentReference([0.0, 0.0, 0.0])


class Constant(SteeringLaw):
    """Constant commanded rates; records the times it was called at; optionally fails from ``fail_at``."""

    name = "constant"
    timed = True

    def __init__(self, rates, fail_at=None):
        self.value = np.asarray(rates, float)
        self.fail_at = fail_at
        self.times: list[float] = []

    def _step(self, array, theta, hdot):
        return self._step_at(array, theta, hdot, 0.0)

    def _step_at(self, array, theta, hdot, t):
        self.times.append(t)
        if self.fail_at is not None and t >= self.fail_at:
            raise ZeroDivisionError("division by zero in the test law")
        return Step(
            theta_dot=self.value.copy(), particular=self.value.copy(), null=np.zeros(4), m=1.0, k=0.0,
            torque_error=np.zeros(3),
        )  # fmt: skip


class Counting(Constant):
    """A stateful law: its rates grow with the number of calls since the last reset."""

    stateful = True

    def __init__(self):
        super().__init__([0.0] * 4)
        self.calls = 0
        self.resets = 0

    def _step_at(self, array, theta, hdot, t):
        self.calls += 1
        self.value = np.full(4, 0.01 * self.calls)
        return super()._step_at(array, theta, hdot, t)

    def reset(self):
        self.calls = 0
        self.resets += 1


# ---- integrators ---------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["DOP853", "RK45"])
def test_rk4_and_adaptive_agree(method):
    sc = valk_spacecraft()
    kw = {"control_dt": 0.01, "servo": GimbalServo(), "omega0": [0.01, 0.0, -0.02]}
    ref = simulate_attitude(sc, "sr+null", MomentReference([-10.0, 0.0, 0.0]), 1.0, dt=0.0005, **kw)
    adaptive = simulate_attitude(
        sc, "sr+null", MomentReference([-10.0, 0.0, 0.0]), 1.0, method=method, rtol=1e-11, atol=1e-13, **kw
    )
    assert ref.status == adaptive.status == "success"
    assert adaptive.method == method
    for name in ("q", "omega", "theta", "theta_dot", "h", "torque"):
        scale = max(1.0, float(np.max(np.abs(getattr(ref, name)))))
        np.testing.assert_allclose(
            getattr(adaptive, name), getattr(ref, name), atol=1e-8 * scale, err_msg=name
        )


# ---- servos and sampling -------------------------------------------------------------------------


def test_gimbal_servo_is_first_order():
    c, bw = np.array([0.5, -0.3, 0.2, 0.1]), 40.0
    traj = simulate_attitude(
        valk_spacecraft(), Constant(c), ZERO, 0.3, control_dt=0.01, dt=0.0005,
        servo=GimbalServo(bandwidth=bw, rate_limit=None),
    )  # fmt: skip
    t = traj.t[:, None]
    np.testing.assert_allclose(traj.theta_dot, c * (1 - np.exp(-bw * t)), atol=1e-9)
    np.testing.assert_allclose(traj.theta, c * (t - (1 - np.exp(-bw * t)) / bw), atol=1e-9)


def test_gimbal_servo_rate_and_acceleration_limits():
    bw, a = 40.0, 10.0
    traj = simulate_attitude(
        valk_spacecraft(), Constant([5.0, -5.0, 0.5, 0.0]), ZERO, 0.5, control_dt=0.01, dt=0.0005,
        servo=GimbalServo(bandwidth=bw, rate_limit=2.0, accel_limit=a),
    )  # fmt: skip
    np.testing.assert_allclose(traj.theta_dot_cmd[:, 0], 5.0)  # the law's command, before the servo
    # the clipped command 2: the acceleration limit until bw (2 - w) = a, then the first-order loop
    t1 = (2.0 - a / bw) / a
    t = traj.t
    expected = np.where(t < t1, a * t, 2.0 - a / bw * np.exp(-bw * (t - t1)))
    np.testing.assert_allclose(traj.theta_dot[:, 0], expected, atol=1e-6)
    np.testing.assert_allclose(traj.theta_dot[:, 1], -expected, atol=1e-6)
    assert np.max(np.abs(traj.theta_dot)) <= 2.0


def test_ideal_servo_clips_and_holds_the_command():
    law = Constant([3.0, -0.5, 0.0, 1.0])
    traj = simulate_attitude(valk_spacecraft(), law, ZERO, 0.2, servo=IdealServo(rate_limit=2.0))
    np.testing.assert_allclose(traj.theta_dot, np.tile([2.0, -0.5, 0.0, 1.0], (len(traj.t), 1)))
    np.testing.assert_allclose(traj.theta[-1], [0.4, -0.1, 0.0, 0.2], atol=1e-13)
    np.testing.assert_allclose(law.times, np.arange(21) * 0.01, atol=1e-15)  # once per control step


def test_request_is_the_commanded_internal_moment():
    sc = valk_spacecraft()
    traj = simulate_attitude(
        sc, "sr", QuaternionPD(), 1.0, q0=quaternion.from_axis_angle([1, 0, 0], 0.1), omega0=[0.0, 0.01, 0.0]
    )
    expected = -traj.torque_cmd - np.cross(traj.omega, traj.h)
    np.testing.assert_allclose(traj.hdot, expected, atol=1e-12)
    J = sc.array.jacobian(traj.theta)
    np.testing.assert_allclose(
        traj.torque, -np.einsum("nij,nj->ni", J, traj.theta_dot) - np.cross(traj.omega, traj.h), atol=1e-12
    )
    np.testing.assert_allclose(
        traj.torque_error, traj.hdot - np.einsum("nij,nj->ni", J, traj.theta_dot_cmd), atol=1e-9
    )


def test_stateful_law_is_reset_and_law_may_be_a_name():
    law = Counting()
    a = simulate_attitude(valk_spacecraft(), law, ZERO, 0.1, servo=IdealServo())
    b = simulate_attitude(valk_spacecraft(), law, ZERO, 0.1, servo=IdealServo())
    assert law.resets == 2
    np.testing.assert_array_equal(a.theta, b.theta)
    by_name = simulate_attitude(valk_spacecraft(), "sr+null", MomentReference([-10.0, 0, 0]), 0.2)
    by_law = simulate_attitude(
        valk_spacecraft(), qpsteer.laws.get("sr+null"), MomentReference([-10.0, 0, 0]), 0.2
    )
    np.testing.assert_array_equal(by_name.theta, by_law.theta)
    assert by_name.law == "sr+null"


@pytest.mark.parametrize("feedforward", [False, True])
def test_eigenaxis_slew_tracking_error(feedforward):
    # 2 deg about a body diagonal on an ideal array (mp, m stays large). The PD alone lags a reference
    # of constant acceleration a by its linear steady-state error e = a / (kp / 2) (q_e ~ e / 2);
    # the feed-forward J_B alpha_ref + w x J_B w removes it (to the zero-order hold's sample lag).
    kp, a = 7.0, 0.005
    slew = EigenaxisSlew(
        [1, 1, 1], math.radians(2.0), rate_limit=0.01, accel_limit=a, kp=kp, feedforward=feedforward
    )
    traj = simulate_attitude(valk_spacecraft(), "mp", slew, 10.0, servo=IdealServo())
    assert traj.status == "success"
    lag = a / (kp / 2)
    if feedforward:
        assert np.max(traj.error_angle) < 0.01 * lag
    else:
        assert np.max(traj.error_angle) == pytest.approx(lag, rel=0.03)
    final = quaternion.error_angle(traj.q[-1], quaternion.from_axis_angle([1, 1, 1], math.radians(2.0)))
    assert final < 0.1 * lag


# ---- outcomes ------------------------------------------------------------------------------------


def test_pseudoinverse_stops_at_the_elliptic_singularity():
    # -10 N m internal moment along X = +10 N m s/s into the array: the pseudoinverse meets the
    # elliptic singular state h = 2 cos(beta) h0 X = 12 N m s and its rates diverge
    traj = simulate_attitude(valk_spacecraft(), "mp", MomentReference([-10.0, 0.0, 0.0]), 3.0)
    assert traj.status == "singular"
    assert "max_rate" in traj.message
    assert traj.h[-1, 0] == pytest.approx(12.0, rel=1e-3)
    assert np.all(np.isfinite(traj.theta_dot_cmd))


def test_law_failure_after_start_ends_the_run_failed():
    traj = simulate_attitude(valk_spacecraft(), Constant([0.1] * 4, fail_at=0.5), ZERO, 1.0)
    assert traj.status == "failed"
    assert "ZeroDivisionError" in traj.message and isinstance(traj.error, ZeroDivisionError)
    assert traj.t[-1] == pytest.approx(0.49)
    for name in ("q", "omega", "theta", "theta_dot", "torque", "h"):
        assert np.all(np.isfinite(getattr(traj, name)))
    with pytest.raises(ZeroDivisionError):
        simulate_attitude(valk_spacecraft(), Constant([0.1] * 4, fail_at=0.0), ZERO, 1.0)


def test_nonfinite_external_moment_or_torque_ends_the_run_failed():
    def moment(t):
        return np.array([np.nan if t > 0.3 else 0.0, 0.0, 0.0])

    traj = simulate_attitude(valk_spacecraft(), "sr", ZERO, 1.0, external_moment=moment)
    assert traj.status == "failed" and "NonFiniteError" in traj.message
    assert traj.t[-1] == pytest.approx(0.3)

    class Bad(MomentReference):
        def torque(self, t, q, omega, h, spacecraft):
            return np.array([np.inf, 0, 0]) if t > 0.2 else np.zeros(3)

    traj = simulate_attitude(valk_spacecraft(), "sr", Bad([0, 0, 0]), 1.0)
    assert traj.status == "failed" and traj.t[-1] == pytest.approx(0.2)
    assert np.all(np.isfinite(traj.torque_cmd))


def test_external_moment_callable_errors():
    def late(t):
        if t > 0.25:
            raise KeyError("no table entry")
        return np.zeros(3)

    traj = simulate_attitude(valk_spacecraft(), "sr", ZERO, 1.0, external_moment=late)
    assert traj.status == "failed" and isinstance(traj.error, TorqueRequestError)
    assert isinstance(traj.error.__cause__, KeyError)
    with pytest.raises(SignatureError):
        simulate_attitude(valk_spacecraft(), "sr", ZERO, 1.0, external_moment=lambda t, q: np.zeros(3))
    with pytest.raises(TorqueRequestError):
        simulate_attitude(valk_spacecraft(), "sr", ZERO, 1.0, external_moment=lambda t: 1 / 0)


def test_external_moment_changes_the_inertial_momentum_by_its_integral():
    sc = valk_spacecraft()
    m = np.array([0.0, 0.0, 0.5])
    traj = simulate_attitude(sc, "sr+null", ZERO, 2.0, external_moment=m, servo=IdealServo())
    H = traj.inertial_momentum()
    # the body turns about z only at first order: R(q) m is m to within the angle turned
    np.testing.assert_allclose(H[-1] - H[0], m * 2.0, atol=1e-6)


# ---- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"dt": 0.02}, ParameterError),
        ({"dt": 0.003}, ParameterError),
        ({"t_end": 1.005}, ParameterError),
        ({"t_end": 0.0}, ParameterError),
        ({"t_end": True}, ParameterError),
        ({"t_end": math.nan}, ParameterError),
        ({"control_dt": -0.01}, ParameterError),
        ({"q0": [math.nan, 0, 0, 0]}, NonFiniteError),
        ({"q0": [1.0, 1.0, 0, 0]}, ParameterError),
        ({"q0": [1.0, 0, 0]}, ShapeError),
        ({"omega0": [0.0, 0.0]}, ShapeError),
        ({"omega0": ["0", 0, 0]}, InputTypeError),
        ({"theta0": [0.0] * 3}, ShapeError),
        ({"theta_dot0": [math.inf] * 4}, NonFiniteError),
        ({"method": "euler"}, UnknownNameError),
        ({"method": 4}, UnknownNameError),
        ({"law": "bogus"}, UnknownNameError),
        ({"law": 3}, InputTypeError),
        ({"servo": "fast"}, InputTypeError),
        ({"controller": None}, InputTypeError),
        ({"spacecraft": qpsteer.pyramid()}, InputTypeError),
        ({"external_moment": [1.0, 2.0]}, ShapeError),
        ({"max_rate": 0.0}, ParameterError),
        ({"rtol": -1.0, "method": "RK45"}, ParameterError),
    ],
)
def test_simulate_attitude_rejects_bad_input(kwargs, error):
    args = {"spacecraft": valk_spacecraft(), "law": "sr", "controller": ZERO, "t_end": 1.0}
    args.update(kwargs)
    with pytest.raises(error):
        simulate_attitude(**args)


@pytest.mark.parametrize(
    ("build", "error"),
    [
        (lambda: GimbalServo(bandwidth=0.0), ParameterError),
        (lambda: GimbalServo(rate_limit=-1.0), ParameterError),
        (lambda: GimbalServo(accel_limit=math.nan), ParameterError),
        (lambda: IdealServo(rate_limit="2"), ParameterError),
        (lambda: QuaternionPD(kp=-1.0), ParameterError),
        (lambda: QuaternionPD(kv=np.diag([1.0, -1.0, 1.0])), ParameterError),
        (lambda: QuaternionPD(kp=np.eye(2)), ShapeError),
        (lambda: QuaternionPD(kv=[[1.0, 2.0], [3.0]]), ShapeError),  # ragged: was numpy's ValueError
        (lambda: QuaternionPD(kp=[7.0]), ShapeError),
        (lambda: QuaternionPD(form="lqr"), UnknownNameError),
        (lambda: QuaternionPD(q_ref=[0.0, 0, 0, 0]), ParameterError),
        (lambda: EigenaxisSlew([0, 0, 0], 1.0, 0.1, 0.1), NonFiniteError),
        (lambda: EigenaxisSlew([1, 0, 0], 1.0, 0.0, 0.1), ParameterError),
        (lambda: EigenaxisSlew([1, 0, 0], math.inf, 0.1, 0.1), ParameterError),
        (lambda: EigenaxisSlew([1, 0, 0], 1.0, 0.1, 0.1, t_start=-1.0), ParameterError),
        (lambda: MomentReference([1.0, 2.0]), ShapeError),
        (lambda: MomentReference([1.0, 0, 0], t_end=-1.0), ParameterError),
    ],
)
def test_components_reject_bad_parameters(build, error):
    with pytest.raises(error):
        build()


# ---- output --------------------------------------------------------------------------------------


def test_to_csv_and_to_npz(tmp_path):
    traj = simulate_attitude(valk_spacecraft(), "sr+null", MomentReference([-10.0, 0, 0]), 0.1)
    with traj.to_csv(tmp_path / "run.csv").open(encoding="utf-8") as fh:
        first = fh.readline()
        rows = list(csv.DictReader(fh))
    assert "law=sr+null" in first and "status=success" in first
    assert len(rows) == len(traj.t) == 11
    assert float(rows[-1]["h_x"]) == pytest.approx(traj.h[-1, 0], rel=1e-12)
    assert float(rows[3]["theta_dot_4"]) == pytest.approx(traj.theta_dot[3, 3], rel=1e-12)
    assert float(rows[5]["q_0"]) == pytest.approx(traj.q[5, 0], rel=1e-12)
    data = np.load(traj.to_npz(tmp_path / "run.npz"))
    np.testing.assert_array_equal(data["torque_cmd"], traj.torque_cmd)
    np.testing.assert_array_equal(data["inertia"], traj.inertia)
    assert str(data["status"]) == "success"
    np.testing.assert_allclose(traj.error_angle_deg, np.degrees(traj.error_angle))
