"""Property-based tests: every closed-form law, random states near and at singular states."""

import numpy as np
from conftest import assert_rates_split
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpsteer
from qpsteer import laws

angles = st.lists(st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False), min_size=4, max_size=4)
torques = st.lists(st.floats(-5.0, 5.0, allow_nan=False), min_size=3, max_size=3)
skews = st.floats(5.0, 85.0)
LAWS = ("mp", "sr", "null", "sr+null")


def _singular_angles(array: qpsteer.CMGArray, direction: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Drive the angles to a singular state by steepest ascent of h . direction."""
    th = start.copy()
    for _ in range(400):
        th = th + 0.2 * array.jacobian(th).T @ direction
    return th


def _check(array, law, th, hd):
    step = law.rates(array, th, hd)
    J = array.jacobian(th)
    assert np.all(np.isfinite(step.theta_dot))
    assert np.all(np.isfinite(step.torque_error))
    np.testing.assert_allclose(
        step.torque_error, hd - J @ step.theta_dot, atol=1e-9 * (1 + np.abs(step.theta_dot).max())
    )
    np.testing.assert_allclose(J @ step.null, 0.0, atol=1e-9)
    assert_rates_split(J, step)
    assert step.m >= 0.0 and np.isfinite(step.m)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(angles, torques, skews, st.sampled_from(LAWS))
def test_random_states(th, hd, beta, name):
    _check(qpsteer.pyramid(beta), laws.get(name), np.array(th), np.array(hd))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(angles, torques, st.lists(st.floats(-1, 1), min_size=3, max_size=3), skews, st.sampled_from(LAWS))
def test_near_and_at_singular_states(th0, hd, direction, beta, name):
    d = np.array(direction)
    if np.linalg.norm(d) < 1e-3:
        d = np.array([1.0, 0.0, 0.0])
    array = qpsteer.pyramid(beta)
    th = _singular_angles(array, d / np.linalg.norm(d), np.array(th0))
    _check(array, laws.get(name), th, np.array(hd))
    # And the request exactly along the singular direction.
    u = np.linalg.svd(array.jacobian(th))[0][:, -1]
    _check(array, laws.get(name), th, u)
