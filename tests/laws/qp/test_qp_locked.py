"""The QP law's ``locked=``: the QP law on ``array.with_locked`` (issue 10), against ``hold=``."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import qpsteer
from qpsteer.errors import LockedGimbalError, ParameterError
from qpsteer.laws.qp import QPSteering, make_qp_sr, make_qp_sr_null
from qpsteer.qp import solve_exact

PYRAMID = qpsteer.pyramid()
BETA = np.radians(54.73)  # the default skew of qpsteer.pyramid()


def states(seed: int, count: int, n: int, scale: float = 1.5):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, n), rng.normal(size=3) * scale


def free_law_rates(law_factory, array, locked, theta, hdot):
    """The same law on array.with_locked(...) at the free angles, embedded into the whole array."""
    sub = array.with_locked(locked, theta[locked])
    free = [i for i in range(array.n) if i not in locked]
    step = law_factory().rates(sub, theta[free], hdot)
    out = np.zeros(array.n)
    out[free] = step.theta_dot
    return out, step


@pytest.mark.parametrize("locked", [[0], [2], [3]])
def test_locked_is_the_law_on_with_locked(locked):
    law = make_qp_sr(locked=locked)
    for theta, hdot in states(1, 40, 4):
        step = law.rates(PYRAMID, theta, hdot)
        expected, sub_step = free_law_rates(make_qp_sr, PYRAMID, locked, theta, hdot)
        assert np.all(step.theta_dot[locked] == 0.0)
        np.testing.assert_allclose(step.theta_dot, expected, rtol=0, atol=1e-8)
        assert step.m == pytest.approx(sub_step.m, rel=1e-12)
        assert step.k == pytest.approx(sub_step.k, rel=1e-12, abs=1e-15)
        # Three free gimbals have no null space: all of the rates are the particular part.
        assert np.all(step.particular[locked] == 0.0)
        np.testing.assert_allclose(step.null, 0.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(step.particular, step.theta_dot, rtol=0, atol=1e-12)
        assert np.max(np.abs(step.theta_dot)) <= 2.0 + 1e-9


def test_locked_schedule_differs_from_hold():
    # At zero angles the full pyramid has m = 4 cos^2(beta) sin(beta) ~ 1.09 > m_CR (k = 0); with
    # CMG 4 failed the three free gimbals' m is smaller, and the schedule acts: the two constraints
    # are not the same law.
    theta, hdot = np.zeros(4), np.array([0.3, 0.2, 0.1])
    locked = make_qp_sr(locked=[3]).rates(PYRAMID, theta, hdot)
    held = make_qp_sr(hold=[3]).rates(PYRAMID, theta, hdot)
    sub = PYRAMID.with_locked([3], [0.0])
    m_free = sub.state(np.zeros(3)).m
    assert locked.m == pytest.approx(m_free, rel=1e-12) and m_free < 1.0
    assert held.m == pytest.approx(4 * np.cos(BETA) ** 2 * np.sin(BETA), rel=1e-12)
    assert locked.k > 0.0 and held.k == 0.0
    assert np.max(np.abs(locked.theta_dot - held.theta_dot)) > 1e-3


def test_null_preference_needs_four_free_gimbals():
    with pytest.raises(ParameterError, match="4 CMGs"):
        make_qp_sr_null(locked=[1]).rates(PYRAMID, np.zeros(4), [0.1, 0.0, 0.0])
    # hold= keeps the whole array's null motion.
    assert make_qp_sr_null(hold=[1]).rates(PYRAMID, np.zeros(4), [0.1, 0.0, 0.0]).theta_dot[1] == 0.0


def test_null_preference_on_a_five_cmg_cone_with_one_failure():
    cone = qpsteer.cone(5)
    law = make_qp_sr_null(locked=[1])
    for theta, hdot in states(2, 25, 5, scale=1.0):
        step = law.rates(cone, theta, hdot)
        expected, sub_step = free_law_rates(make_qp_sr_null, cone, [1], theta, hdot)
        np.testing.assert_allclose(step.theta_dot, expected, rtol=0, atol=1e-8)
        assert step.lam == pytest.approx(sub_step.lam, rel=1e-12, abs=1e-300)


def test_box_qp_and_problem_follow_the_free_gimbals():
    law = make_qp_sr(locked=[2])
    for theta, hdot in states(3, 20, 4, scale=3.0):  # the box is active for most
        step = law.rates(PYRAMID, theta, hdot)
        prob = law.box_qp(PYRAMID, theta, hdot)
        assert prob.lb[2] == prob.ub[2] == 0.0
        np.testing.assert_allclose(step.theta_dot, solve_exact(prob), rtol=0, atol=1e-8)


def test_fewer_than_three_free_gimbals_is_refused_but_hold_allows_it():
    with pytest.raises(LockedGimbalError, match="free"):
        make_qp_sr(locked=[1, 3]).rates(PYRAMID, np.zeros(4), [0.1, 0.0, 0.0])
    step = make_qp_sr(hold=[1, 3]).rates(PYRAMID, np.zeros(4), [0.1, 0.0, 0.0])
    assert step.theta_dot[1] == step.theta_dot[3] == 0.0 and np.all(np.isfinite(step.theta_dot))


def test_locked_and_hold_in_params_pickle_and_weights():
    law = QPSteering(locked=[0], hold=[2], gimbal_weights=[1.0, 2.0, 1.0, 0.5])
    assert law.params()["locked"] == [0] and law.params()["hold"] == [2]
    step = law.rates(PYRAMID, np.full(4, 0.3), [0.2, -0.1, 0.3])
    assert step.theta_dot[0] == 0.0 and step.theta_dot[2] == 0.0
    again = pickle.loads(pickle.dumps(law)).rates(PYRAMID, np.full(4, 0.3), [0.2, -0.1, 0.3])
    np.testing.assert_array_equal(step.theta_dot, again.theta_dot)


def test_simulate_with_locked_gimbal_keeps_it_still():
    law = make_qp_sr(locked=[3])
    traj = qpsteer.simulate(PYRAMID, law, [0.5, 0.0, 0.0], 1.0, method="sampled", dt=0.01)
    assert np.all(traj.theta[:, 3] == 0.0)
    sub = PYRAMID.with_locked([3], [0.0])
    ref = qpsteer.simulate(sub, make_qp_sr(), [0.5, 0.0, 0.0], 1.0, method="sampled", dt=0.01)
    np.testing.assert_allclose(traj.theta[:, :3], ref.theta, rtol=0, atol=1e-8)
