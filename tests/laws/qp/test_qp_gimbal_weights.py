"""Per-gimbal weights on the QP laws (issue 10): the weighted minimum-norm SR inverse as a box QP."""

import pickle

import numpy as np
import pytest

import qpsteer
from qpsteer import laws
from qpsteer.errors import InputTypeError, ParameterError, ShapeError
from qpsteer.qp import K_FLOOR, solve_exact

A = qpsteer.pyramid()
W = np.array([0.2, 1.0, 3.0, 0.7])


def _states(count, scale, seed=5):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-3, 3, 4), scale * rng.normal(size=3)) for _ in range(count)]


@pytest.mark.parametrize("name", ["qp-sr", "qp-sr+null"])
def test_box_inactive_steps_are_the_weighted_minimum_norm_sr_inverse(name):
    law = laws.get(name, gimbal_weights=W)
    seen = 0
    for theta, hdot in _states(40, 0.2):
        step = law.rates(A, theta, hdot)
        if not step.status.startswith("closed-form"):
            continue
        seen += 1
        J = A.jacobian(theta)
        c = qpsteer.laws.sr_gain(A.state(theta).m, 0.1, 0.2, 1.0) + K_FLOOR
        ref = np.diag(W) @ J.T @ np.linalg.solve(J @ np.diag(W) @ J.T + c * np.eye(3), hdot)
        np.testing.assert_allclose(step.theta_dot - step.null, ref, atol=1e-12)
        np.testing.assert_allclose(J @ step.null, 0.0, atol=1e-12)
    assert seen >= 20


@pytest.mark.parametrize("solver", ["osqp", "daqp", "quadprog"])
def test_box_active_steps_solve_the_weighted_qp(solver):
    law = laws.get("qp-sr+null", solver=solver, gimbal_weights=W)
    active = 0
    for theta, hdot in _states(30, 3.0):
        step = law.rates(A, theta, hdot)
        assert np.all(np.abs(step.theta_dot) <= 2.0 + 1e-9) and not step.fallback
        qp = law.box_qp(A, theta, hdot)
        # The posed QP is the formula: P = J^T J + c diag(1/w), q = -J^T hdot - c diag(1/w) x_ref.
        J = A.jacobian(theta)
        c = qpsteer.laws.sr_gain(A.state(theta).m, 0.1, 0.2, 1.0) + K_FLOOR
        xr = np.asarray(law.null.compute(A.state(theta))[0])
        np.testing.assert_allclose(qp.P, J.T @ J + c * np.diag(1.0 / W), atol=1e-12)
        np.testing.assert_allclose(qp.q, -J.T @ hdot - c * xr / W, atol=1e-12)
        np.testing.assert_allclose(step.theta_dot, solve_exact(qp), atol=1e-6)
        active += step.bound_active
    assert active >= 10


def test_a_small_weight_moves_its_gimbal_less():
    plain, weighted = laws.get("qp-sr"), laws.get("qp-sr", gimbal_weights=[0.01, 1.0, 1.0, 1.0])
    smaller = 0
    for theta, hdot in _states(30, 0.3):
        a, b = plain.rates(A, theta, hdot).theta_dot, weighted.rates(A, theta, hdot).theta_dot
        smaller += abs(b[0]) < abs(a[0])
    assert smaller >= 27


def test_unit_weights_are_the_unweighted_law():
    a, b = laws.get("qp-sr+null"), laws.get("qp-sr+null", gimbal_weights=[1.0] * 4)
    for theta, hdot in _states(20, 2.0):
        np.testing.assert_allclose(
            b.rates(A, theta, hdot).theta_dot, a.rates(A, theta, hdot).theta_dot, atol=1e-7
        )


def test_bad_gimbal_weights_are_named_errors():
    for bad in ([0.0, 1, 1, 1], [-1.0, 1, 1, 1], [np.nan, 1, 1, 1], [], [[1.0, 2.0]]):
        with pytest.raises(ParameterError, match="gimbal_weights"):
            laws.get("qp-sr", gimbal_weights=bad)
    with pytest.raises(InputTypeError):
        laws.get("qp-sr", gimbal_weights=["a", 1, 1, 1])
    with pytest.raises(ShapeError, match="gimbal_weights has 3 entries"):
        laws.get("qp-sr", gimbal_weights=[1.0, 1.0, 1.0]).rates(A, np.zeros(4), [0.1, 0.0, 0.0])
    with pytest.raises(ShapeError, match="different lengths"):
        laws.get("qp-sr", gimbal_weights=[1.0] * 4, rate_limit=[2.0] * 3)


def test_gimbal_weights_are_parameters_and_pickle():
    law = laws.get("qp-sr", gimbal_weights=W)
    assert law.params()["gimbal_weights"] == W.tolist()
    theta, hdot = np.array([0.3, -0.2, 0.5, 1.0]), np.array([2.5, 0.3, -0.4])
    copy = pickle.loads(pickle.dumps(law))
    np.testing.assert_array_equal(copy.rates(A, theta, hdot).theta_dot, law.rates(A, theta, hdot).theta_dot)
