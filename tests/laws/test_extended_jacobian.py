"""The extended-Jacobian law's Step: its parts add up, and the figures count each part once."""

import numpy as np
import pytest
from conftest import assert_rates_split

import qpsteer
from qpsteer import laws
from qpsteer.offline import project_to_constraint


@pytest.fixture(scope="module")
def on_constraint() -> np.ndarray:
    return project_to_constraint(qpsteer.pyramid(), np.array([0.3, -0.2, 0.5, 0.1]))


def test_rates_are_particular_plus_null(on_constraint, rng):
    arr = qpsteer.pyramid()
    law = laws.get("extended-jacobian")
    states = [on_constraint, *rng.uniform(-np.pi, np.pi, (20, 4))]
    worst = 0.0
    for th in states:
        step = law.rates(arr, th, rng.normal(size=3))
        J = arr.jacobian(th)
        assert_rates_split(J, step)
        np.testing.assert_allclose(J @ step.null, 0.0, atol=1e-10)
        # The particular part is orthogonal to the null space (the row-space component).
        assert step.particular @ step.null == pytest.approx(0.0, abs=1e-10)
        worst = max(worst, float(np.max(np.abs(step.null))))
    assert worst > 0.05  # the states exercise a real null component, so the check can fail


def test_trajectory_parts_add_up(on_constraint):
    arr = qpsteer.pyramid()
    traj = qpsteer.simulate(arr, "extended-jacobian", [0.0, 1.0, 0.0], t_end=0.5, theta0=on_constraint)
    np.testing.assert_allclose(traj.theta_dot, traj.theta_dot_particular + traj.theta_dot_null, atol=1e-12)
    assert np.max(np.abs(traj.theta_dot_null)) > 1e-3
