"""Attitude problem files (problems/attitude/*.toml); Valk et al.'s internal-moment references in closed loop.

The Valk runs use the files' own settings (RK4 at 1 ms, steering at 100 Hz, 3 s or less): each
closed-loop run is compared with the open-loop kinematics (``qpsteer.simulate``, sampled at the
same 100 Hz) on the same array and request, and with closed forms (the elliptic singular state
h = 2 cos(beta) h0 along X, the first-order servo's step response 1 - exp(-bandwidth t)).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import measures  # the measurements docs/attitude.md quotes
import numpy as np
import pytest

import qpsteer
from qpsteer.attitude.problem import (
    attitude_problem_path,
    builtin_attitude_problems,
    load_attitude_problem,
    loads_attitude_problem,
    run_problem,
)
from qpsteer.errors import InputTypeError, ProblemFileError, UnknownNameError

VALK_H0 = 10.0  # N m s, Valk et al. Table 2
VALK_COS_BETA = 0.6  # skew acos(0.6)
ELLIPTIC_HX = 2.0 * VALK_COS_BETA * VALK_H0  # 12 N m s: the elliptic singular state along X


@pytest.fixture(scope="module")
def valk_x_clipped():
    return load_attitude_problem("valk_x_clipped")


def test_shipped_problems_load_with_their_published_numbers():
    problems = builtin_attitude_problems()
    assert set(problems) == {
        "valk_x_clipped",
        "valk_xy_clipped",
        "slew_60deg",
        "slew_cone6_failed",
        "valk_fig4",
        "valk_fig5",
        "valk_fig6",
        "valk_fig7",
    }
    for name in ("valk_x_clipped", "valk_xy_clipped"):
        p = problems[name]
        assert p.array.n == 4 and p.array.h_ref == VALK_H0
        # the pyramid's gimbal axes make the skew angle with the base plane: cos(beta) = 0.6
        assert abs(p.array.gimbal_axes[0, 2]) == pytest.approx(VALK_COS_BETA, abs=1e-12)
        np.testing.assert_allclose(p.spacecraft.inertia, np.diag([214.0, 201.0, 50.0]))
        assert (p.control_dt, p.dt, p.rate_limit) == (0.01, 0.001, 2.0)
        servo = p.servo()
        assert (servo.bandwidth, servo.rate_limit) == (40.0, 2.0)
        # the law is asked for 10 N m of momentum rate along the reference direction
        assert np.linalg.norm(p.maneuver.hdot(0.0)) == pytest.approx(10.0)
        assert p.source_text and p.description
    np.testing.assert_allclose(problems["valk_x_clipped"].maneuver.hdot(0.0), [10.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(
        problems["valk_xy_clipped"].maneuver.hdot(0.0), [50**0.5, 50**0.5, 0.0], atol=1e-12
    )


def test_slew_is_feasible_within_the_momentum_envelope():
    p = load_attitude_problem("slew_60deg")
    ctrl = p.controller()
    e = np.ones(3) / math.sqrt(3.0)
    np.testing.assert_allclose(ctrl.axis, e)
    assert ctrl.angle == pytest.approx(math.radians(60.0))
    assert math.degrees(math.acos(p.array.gimbal_axes[0, 2])) == pytest.approx(
        54.73, abs=1e-9
    )  # g1 = (sb, 0, cb)
    # From rest with zero array momentum the total momentum stays zero: h = -J omega along the
    # eigenaxis, largest at the profile's peak rate. It must sit well inside the envelope.
    J = np.diag([214.0, 201.0, 50.0])
    peak_h = -J @ e * ctrl.peak_rate
    envelope = p.array.envelope_radius(peak_h)
    assert measures.slew_sizing("slew_60deg", "peak_momentum") == pytest.approx(np.linalg.norm(peak_h))
    assert measures.slew_sizing("slew_60deg", "envelope") == pytest.approx(envelope)
    assert measures.slew_sizing("slew_60deg", "share") < 50.0
    assert measures.slew_sizing("slew_60deg", "peak_moment") == pytest.approx(np.linalg.norm(J @ e) * 0.04)
    # and the bang-coast-bang profile fits the run: a = 0.04, w = 0.08 -> 2 + 13.09 + ... s
    duration = 2.0 * 0.08 / 0.04 + (math.radians(60.0) - 0.08**2 / 0.04) / 0.08
    assert ctrl.duration == pytest.approx(duration)
    assert measures.slew_sizing("slew_60deg", "duration") == ctrl.duration
    assert duration < p.t_end - 3.0


def test_builtin_names_and_paths():
    assert attitude_problem_path("valk_x_clipped").name == "valk_x_clipped.toml"
    with pytest.raises(UnknownNameError, match="valk_x_clipped"):
        load_attitude_problem("valk_z")
    with pytest.raises(InputTypeError):
        load_attitude_problem(3)  # type: ignore[arg-type]
    p = load_attitude_problem(attitude_problem_path("valk_xy_clipped"))
    assert p.name == "valk_xy_clipped" and p.path is not None


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


SLEW = attitude_problem_path("slew_60deg").read_text(encoding="utf-8")
VALK = attitude_problem_path("valk_x_clipped").read_text(encoding="utf-8")

MALFORMED = [
    (VALK, "t_end = 3.0 ", "t_end = -3.0 ", "'t_end'"),
    (VALK, "dt = 0.001 ", "dt = 0.1 ", "'dt'"),
    (VALK, "control_dt = 0.01 ", "control_dt = 30.0 ", "'control_dt'"),
    (VALK, "t_end = 3.0 ", "t_end = 3.005 ", "'t_end'"),
    (VALK, "dt = 0.001 ", "dt = 0.003 ", "'dt'"),
    (VALK, "h0 = 10.0 ", 'h0 = "ten" ', "'array.h0'"),
    (VALK, "[laws.sr]", "[laws.s_r]", "'laws.s_r'"),
    (VALK, "theta0 = [0.0, 0.0, 0.0, 0.0]", "theta0 = [0.0, 0.0]", "'theta0'"),
    (VALK, "inertia = [214.0, 201.0, 50.0]", "inertia = [214.0, 201.0]", "'spacecraft.inertia'"),
    (VALK, "inertia = [214.0, 201.0, 50.0]", "inertia = [214.0, -201.0, 50.0]", "'spacecraft.inertia'"),
    (VALK, "bandwidth = 40.0 ", "bandwidth = 0.0 ", "'servo.bandwidth'"),
    (VALK, "bandwidth = 40.0 ", "rate_limit = 3.0 ", "'servo.rate_limit'"),
    (VALK, 'type = "first-order"', 'type = "second-order"', "'servo.type'"),
    (VALK, 'type = "moment-reference"', 'type = "lqr"', "'controller.type'"),
    (VALK, "moment = [-10.0, 0.0, 0.0]", "moment = [-10.0, 0.0]", "'controller.moment'"),
    (VALK, "moment = [-10.0, 0.0, 0.0]", "momentum = [-10.0, 0.0, 0.0]", "'controller.moment"),
    (VALK, "q0 = [1.0, 0.0, 0.0, 0.0]", "q0 = [0.0, 0.0, 0.0, 0.0]", "'initial.q0'"),
    (VALK, "omega0 = [0.0, 0.0, 0.0]", "omega0 = [0.0, nan, 0.0]", "'initial.omega0'"),
    (SLEW, "kp = 7.0 ", "kp = -7.0 ", "'controller.kp'"),
    (SLEW, "angle_deg = 60.0\n", "\n", "'controller.angle_deg'"),
    (SLEW, "feedforward = true ", "feedforward = 1 ", "'controller.feedforward'"),
    (SLEW, "accel_limit = 0.04 ", "accel_limit = 0.0 ", "controller"),
    (SLEW, 'name = "slew_60deg"', 'name = "slew_60deg"\nsegments = []', "'segments'"),
]


@pytest.mark.parametrize(
    ("text", "old", "new", "key"), MALFORMED, ids=[m[3] + ":" + m[2][:18] for m in MALFORMED]
)
def test_malformed_file_names_the_file_and_the_key(text, old, new, key):
    with pytest.raises(ProblemFileError, match=r"bad\.toml") as info:
        loads_attitude_problem(_edit(text, old, new), "bad.toml")
    assert key in str(info.value)


def test_not_toml_and_not_utf8(tmp_path: Path):
    with pytest.raises(ProblemFileError, match="not valid TOML"):
        loads_attitude_problem("t_end = = 3", "bad.toml")
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"t_end = 3.0\nname = '\xff'\n")
    with pytest.raises(ProblemFileError, match="UTF-8"):
        load_attitude_problem(bad)
    with pytest.raises(ProblemFileError, match="cannot read"):
        load_attitude_problem(tmp_path / "missing.toml")


def test_locked_array_and_law_tables_are_the_maneuver_readers():
    text = _edit(VALK, "h0 = 10.0  ", "locked = [3]\nlocked_angles = [0.0]\nh0 = 10.0  ")
    text = _edit(text, "theta0 = [0.0, 0.0, 0.0, 0.0]", "theta0 = [0.0, 0.0, 0.0]")
    p = loads_attitude_problem(text, "locked.toml")
    assert p.array.n == 3 and p.theta0.shape == (3,)
    assert p.law("sr").k0 == 0.1
    assert p.maneuver.params_for("qp-sr")["rate_limit"] == 2.0  # the problem's rate limit is the QP box


# -- Valk's X reference in closed loop -------------------------------------------------------------


def _open_loop(problem, law):
    hdot = problem.maneuver.hdot(0.0)
    return qpsteer.simulate(
        problem.array, problem.law(law), hdot, problem.t_end, dt=problem.control_dt, method="sampled"
    )


def test_pseudoinverse_stops_at_the_elliptic_singular_state(valk_x_clipped):
    cl = run_problem(valk_x_clipped, "mp")
    ol = _open_loop(valk_x_clipped, "mp")
    assert cl.status == ol.status == "singular"
    # h reaches 2 cos(beta) h0 = 12 N m s along X, where the request is along the singular direction
    np.testing.assert_allclose(cl.h[-1], [ELLIPTIC_HX, 0.0, 0.0], atol=0.02)
    reached = cl.t[np.argmax(cl.h[:, 0] >= 0.99 * ELLIPTIC_HX)]
    # in [1.2, 1.35] s: 1.2 s if the torque were delivered exactly; the servo lags
    assert reached == pytest.approx(1.275, abs=0.075)
    assert abs(cl.t[-1] - ol.t[-1]) <= 0.1
    assert cl.m[-1] / VALK_H0**3 < 0.02
    # it stops delivering torque: at the end the array gives under a tenth of the 10 N m asked
    assert np.linalg.norm(cl.torque_cmd[-1]) == pytest.approx(10.0, rel=1e-6)
    assert np.linalg.norm(cl.torque[-1]) < 1.0
    assert np.all(np.isfinite(cl.theta_dot_cmd))


@pytest.mark.parametrize("law", ["sr", "qp-sr"])
def test_sr_inverse_is_trapped_there_as_in_the_open_loop(valk_x_clipped, law):
    cl, ol = run_problem(valk_x_clipped, law), _open_loop(valk_x_clipped, law)
    assert cl.status == ol.status == "success"
    for traj in (cl, ol):
        np.testing.assert_allclose(traj.h[-1], [ELLIPTIC_HX, 0.0, 0.0], atol=0.05)
        assert np.min(traj.m) / VALK_H0**3 < 0.01
    assert np.max(np.abs(cl.theta_dot_cmd)) <= 2.0  # no rate above the limit: the SR gain bounds them


@pytest.mark.parametrize("law", ["null", "sr+null", "qp-sr+null", "dsea"])
def test_null_motion_laws_escape_as_in_the_open_loop(valk_x_clipped, law):
    cl, ol = run_problem(valk_x_clipped, law), _open_loop(valk_x_clipped, law)
    assert cl.status == ol.status == "success"
    for traj in (cl, ol):
        assert np.min(traj.m) / VALK_H0**3 > 0.1  # never near the singular state
        assert traj.h[-1, 0] > 1.5 * ELLIPTIC_HX  # carried on past 12 N m s
    assert cl.momentum_residual() < 1e-9  # no external moment: the inertial momentum is conserved


def test_servo_lag_is_visible_in_the_delivered_torque(valk_x_clipped):
    short = dataclasses.replace(valk_x_clipped, t_end=0.2)
    lagged = run_problem(short, "mp")
    bw = valk_x_clipped.servo().bandwidth
    # The first-order speed loop's step response: delivered = commanded (1 - exp(-bandwidth t))
    # while J(theta) barely changes (first 50 ms).
    early = lagged.t <= 0.05
    expected = lagged.torque_cmd[early, 0] * (1.0 - np.exp(-bw * lagged.t[early]))
    np.testing.assert_allclose(lagged.torque[early, 0], expected, atol=0.01 * 10.0)
    # Delivered lags commanded by about 1 / bandwidth = 25 ms: the area between the two over the
    # command (the time constant of a first-order step response; trapezoid on 10 ms samples: +1.3 %).
    assert measures.servo_lag_ms("valk_x_clipped") == pytest.approx(1e3 / bw, rel=0.06)
    assert measures.bandwidth_ms("valk_x_clipped") == pytest.approx(1e3 / bw, rel=1e-15)
    ideal = run_problem(dataclasses.replace(short, servo_type="ideal", servo_params={}), "mp")
    np.testing.assert_allclose(ideal.torque, ideal.torque_cmd, atol=1e-9)
