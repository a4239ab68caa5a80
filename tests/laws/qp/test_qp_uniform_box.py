"""The normalised QP of the common box [-d, d]^n, built in one pass (``sr_scaled``), and the checks on it.

Every expected value is written from the formulas of :mod:`qpsteer.qp.scaling` (``P_y = D P D / sigma``,
``q_y = D q / sigma``, ``sigma`` the largest coefficient) with numpy, from the Jacobian, or from the
exact active-set solution of the unscaled QP.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpsteer
from qpsteer.laws.qp import QPSteering
from qpsteer.qp import K_FLOOR, BoxQP, solve_exact
from qpsteer.qp.problem import sr_inputs, sr_scaled, sr_terms
from qpsteer.qp.scaling import scale_qp, uniform_factors, uniform_width, unscale
from qpsteer.qp.verify import kkt_ok

ARRAY = qpsteer.pyramid()


def _state(rng: np.random.Generator):
    theta = rng.uniform(-np.pi, np.pi, 4)
    return ARRAY.state(theta), rng.normal(size=3) * rng.choice([0.1, 1.0, 5.0]), rng.normal(size=4) * 0.3


@pytest.mark.parametrize("seed", range(5))
def test_sr_scaled_is_the_normalised_sr_qp(seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        state, hdot, xr = _state(rng)
        k, d = float(rng.uniform(0.0, 0.2)), float(rng.choice([1e-3, 0.5, 2.0, 40.0]))
        J = state.jacobian()
        c = k + K_FLOOR
        P = J.T @ J + c * np.eye(4)
        q = -J.T @ hdot - c * xr
        # In y = x / d the objective is 1/2 d^2 y'Py + d q'y; divided by its largest coefficient d sigma.
        sigma = max(d * np.max(np.abs(P)), np.max(np.abs(q)))
        sq = sr_scaled(state, hdot.tolist(), k, xr.tolist(), [-d] * 4, [d] * 4)
        np.testing.assert_allclose(sq.P, d * d * P / (d * sigma), rtol=0.0, atol=1e-14)  # entries <= 1
        np.testing.assert_allclose(sq.q, d * q / (d * sigma), rtol=0.0, atol=1e-14)
        assert sq.uniform == d and sq.free == [0, 1, 2, 3] and not sq.linear
        assert np.array_equal(sq.P, np.array(sq.Pl)) and np.array_equal(sq.q, np.array(sq.ql))
        # The same numbers as building the terms, then normalising them.
        Pl, ql = sr_terms(*sr_inputs(state, hdot.tolist(), k, xr.tolist()))
        general = scale_qp(Pl, ql, 1.0, [0.0] * 4, [-d] * 4, [d] * 4)
        assert sq.Pl == general.Pl and sq.ql == general.ql
        # Its minimiser, unscaled, is the minimiser of the QP as posed.
        y = solve_exact(BoxQP(sq.P, sq.q, -np.ones(4), np.ones(4)))
        x = np.array(unscale(sq, y.tolist()))
        exact = solve_exact(BoxQP(P, q, -d * np.ones(4), d * np.ones(4)))
        np.testing.assert_allclose(x, exact, rtol=0.0, atol=1e-9 * d)


def test_uniform_width_only_for_a_symmetric_equal_box():
    assert uniform_width([-2.0] * 4, [2.0] * 4) == 2.0
    assert uniform_width([-1.0, -2.0, -1.0, -1.0], [1.0] * 4) == 0.0  # one gimbal wider below
    assert uniform_width([-1.0] * 4, [1.0, 1.0, 1.0, 0.5]) == 0.0
    assert uniform_width([-1.0, -1.0], [2.0, 2.0]) == 0.0
    assert uniform_width([0.0] * 4, [0.0] * 4) == 0.0  # a point, not a box


@pytest.mark.parametrize(
    ("p_max", "g_max", "d", "t"),
    [(1.3, 0.7, 2.0, 1.0), (0.2, 5.0, 1e-12, 1.0), (1.0, 1.0, 2.0, 2.0**900), (1.0, 0.0, 1e-300, 1.0)],
)
def test_uniform_factors_are_the_box_and_objective_scales(p_max, g_max, d, t):
    quad, ratio, linear = uniform_factors(p_max, g_max, d, t)
    sigma = max(d * p_max, t * g_max)  # finite for these values
    assert quad == pytest.approx(d / sigma, rel=1e-13)
    assert ratio == pytest.approx(t / sigma, rel=1e-13)
    assert linear == (d * p_max / sigma < 1e-8)


@pytest.mark.slow
def test_kkt_check_is_the_first_order_conditions():
    rng = np.random.default_rng(4)
    for n in (4, 5):
        for _ in range(200):
            M = rng.normal(size=(n, n))
            P = M @ M.T + 0.1 * np.eye(n)
            P /= np.max(np.abs(P))
            q = rng.normal(size=n)
            y = np.clip(rng.normal(size=n), -1.0, 1.0)
            if rng.random() < 0.5:  # the minimiser itself, where the check must pass
                y = solve_exact(BoxQP(P, q, -np.ones(n), np.ones(n)))
            g = P @ y + q
            tol = 1e-10
            at_hi, at_lo = y >= 1.0 - 1e-12, y <= -(1.0 - 1e-12)
            ok = np.all(g[at_hi] <= tol) and np.all(g[at_lo] >= -tol)
            ok = ok and np.all(np.abs(g[~at_hi & ~at_lo]) <= tol)
            assert kkt_ok(P.tolist(), q.tolist(), y.tolist(), tol) == bool(ok)


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_box_with_one_wider_bound_is_not_read_as_symmetric(solver):
    # rate_limit 2 with bounds ([-1, -2, -1, -1], 1): lb = [-1, -2, -1, -1], ub = 1. Its upper bounds are
    # equal and its largest lower bound is -1, which once made it pass for [-1, 1]^4 (1 rad/s off).
    law = QPSteering(rate_limit=2.0, bounds=([-1.0, -2.0, -1.0, -1.0], 1.0), solver=solver)
    rng = np.random.default_rng(3)
    below = 0
    for _ in range(60):
        theta, hdot = rng.uniform(-np.pi, np.pi, 4), rng.normal(size=3) * 3.0
        step = law.rates(ARRAY, theta, hdot)
        exact = solve_exact(law.problem(ARRAY, theta, hdot))
        np.testing.assert_allclose(step.theta_dot, exact, rtol=0.0, atol=1e-7)
        below += exact[1] < -1.0 + 1e-9
    assert below > 0  # the wider bound was reached
