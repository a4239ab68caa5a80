"""The batched exact box-QP solver and the QP laws' ``rates_batch``.

References: :func:`qpsteer.qp.solve_exact` (every active set enumerated, one row at a time), the KKT
conditions checked directly, and the per-call QP law with the exact backend ``solver="daqp"``.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import qpsteer
from qpsteer.errors import InfeasibleError, NonFiniteError, ParameterError, ShapeError
from qpsteer.laws.qp.batch import BATCH_EXACT
from qpsteer.qp import BoxQP, solve_exact
from qpsteer.qp.active_set_batch import solve_exact_batch

RTOL = 1e-12


def random_qps(rng: np.random.Generator, N: int, n: int) -> tuple[np.ndarray, ...]:
    """N random strictly convex box QPs with some fixed variables and some infinite bounds."""
    A = rng.normal(size=(N, n, n))
    P = A @ np.swapaxes(A, 1, 2) + 0.2 * np.eye(n)
    q = rng.normal(size=(N, n)) * 3.0
    lb = -rng.uniform(0.2, 1.5, (N, n))
    ub = rng.uniform(0.2, 1.5, (N, n))
    lb[::4, 0] = ub[::4, 0] = 0.3  # a fixed variable
    lb[1::5, -1] = -np.inf
    ub[2::5, -1] = np.inf
    return P, q, lb, ub


def kkt_violation(P, q, lb, ub, x) -> float:
    """The largest violation of the box QP's KKT conditions at x (primal bounds, multiplier signs)."""
    g = P @ x + q
    primal = max(np.max(lb - x), np.max(x - ub), 0.0)
    at_lb, at_ub = np.isclose(x, lb, rtol=0, atol=1e-12), np.isclose(x, ub, rtol=0, atol=1e-12)
    free = ~(at_lb | at_ub)
    dual = max(
        np.max(np.abs(g[free]), initial=0.0),
        np.max(-g[at_lb & ~at_ub], initial=0.0),
        np.max(g[at_ub & ~at_lb], initial=0.0),
    )
    return max(primal, dual / (1.0 + np.max(np.abs(q))))


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_equals_solve_exact_and_meets_kkt(n):
    rng = np.random.default_rng(n)
    P, q, lb, ub = random_qps(rng, 400, n)
    result = solve_exact_batch(P, q, lb, ub)
    assert result.x.shape == (400, n)
    assert not result.enumerated.any()
    for j in range(400):
        assert kkt_violation(P[j], q[j], lb[j], ub[j], result.x[j]) < 1e-10
        if j % (5 if n <= 4 else 25):  # solve_exact enumerates 3^n sets per row: a subset
            continue
        ref = solve_exact(BoxQP(P[j], q[j], lb[j], ub[j]))
        assert np.max(np.abs(result.x[j] - ref)) <= RTOL * (1.0 + np.max(np.abs(ref))), j
        assert np.array_equal(result.active[j] < 0, result.x[j] <= lb[j])


def test_enumeration_path_and_a_guess():
    """max_iter=1 sends most rows to the vectorised enumeration; a guess of the active set changes nothing."""
    rng = np.random.default_rng(21)
    P, q, lb, ub = random_qps(rng, 200, 4)
    plain = solve_exact_batch(P, q, lb, ub)
    enumerated = solve_exact_batch(P, q, lb, ub, max_iter=1)
    assert enumerated.enumerated.sum() > 100
    guess = solve_exact_batch(P, q, lb, ub, active=np.sign(rng.normal(size=(200, 4))))
    for j in range(0, 200, 4):
        ref = solve_exact(BoxQP(P[j], q[j], lb[j], ub[j]))
        for res in (plain, enumerated, guess):
            assert np.max(np.abs(res.x[j] - ref)) <= RTOL * (1.0 + np.max(np.abs(ref)))


def test_rows_are_independent():
    rng = np.random.default_rng(4)
    P, q, lb, ub = random_qps(rng, 50, 4)
    whole = solve_exact_batch(P, q, lb, ub).x
    for j in (0, 17, 49):
        np.testing.assert_array_equal(
            solve_exact_batch(P[j : j + 1], q[j : j + 1], lb[j], ub[j]).x[0], whole[j]
        )


def test_bad_problems():
    P = np.tile(np.eye(3), (2, 1, 1))
    q = np.zeros((2, 3))
    with pytest.raises(ShapeError):
        solve_exact_batch(P, np.zeros((2, 4)), -1.0, 1.0)
    with pytest.raises(ShapeError):
        solve_exact_batch(P, q, -np.ones(4), 1.0)
    with pytest.raises(InfeasibleError):
        solve_exact_batch(P, q, [0.0, 2.0, 0.0], 1.0)
    with pytest.raises(NonFiniteError):
        solve_exact_batch(P, np.full((2, 3), np.nan), -1.0, 1.0)
    bad = P.copy()
    bad[1, 0, 1] = 0.5
    with pytest.raises(ParameterError):
        solve_exact_batch(bad, q, -1.0, 1.0)
    indefinite = P.copy()
    indefinite[0, 2, 2] = -1.0
    with pytest.raises(ParameterError):
        solve_exact_batch(indefinite, q + 1.0, -1.0, 1.0)


def law_states(array: qpsteer.CMGArray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random and singular states with requests that leave the box inactive, active or saturated."""
    n = array.n
    theta = rng.uniform(-math.pi, math.pi, (240, n))
    if n == 4:
        theta[:20] = [-math.pi / 2, 0.0, math.pi / 2, 0.0]
        theta[20:40] = theta[:20] + 1e-4 * rng.normal(size=(20, 4))
    theta[40:50] = 0.0
    hdot = rng.normal(size=(240, 3)) * array.h_ref * np.logspace(-1, 1, 240)[:, None]
    hdot[::7] = [array.h_ref, 0.0, 0.0]
    hdot[3] = 0.0
    hdot[4] *= 1e-6
    hdot[6] *= 1e5
    return theta, hdot


QP_CASES = [
    ("qp-sr", {}, "pyramid"),
    ("qp-sr+null", {}, "pyramid"),
    ("qp-sr+null", {"normalize": True}, "pyramid h0=2.5"),
    ("qp-sr", {"bounds": ([-1.0, -2.0, -0.5, -2.0], [2.0, 1.0, 0.5, 2.0])}, "pyramid"),
    ("qp-sr", {"hold": [2]}, "pyramid"),
    ("qp-sr", {}, "locked"),
    ("qp-sr", {}, "cone6"),
    ("qp-sr", {"locked": [0]}, "pyramid"),
    ("qp-sr", {"gimbal_weights": [1.0, 0.5, 2.0, 1.0]}, "pyramid"),
]
ARRAYS = {
    "pyramid": qpsteer.pyramid(),
    "pyramid h0=2.5": qpsteer.pyramid(h0=2.5),
    "locked": qpsteer.pyramid().with_locked([1], [0.4]),
    "cone6": qpsteer.cone(6),
}


@pytest.mark.parametrize(
    ("name", "params", "array_name"), QP_CASES, ids=[f"{c[0]}{c[1]}-{c[2]}" for c in QP_CASES]
)
def test_qp_law_rows(name, params, array_name):
    """Each row: the per-call law's rates (exact backend) to its accuracy, solve_exact to 1e-12."""
    array = ARRAYS[array_name]
    rng = np.random.default_rng(8)
    theta, hdot = law_states(array, rng)
    law = qpsteer.laws.get(name, **params)
    batch = law.rates_batch(array, theta, hdot)
    plain = not {"locked", "gimbal_weights"} & set(params)
    assert batch.vectorized == plain
    ref = qpsteer.laws.get(name, solver="daqp", **params)
    statuses = set(batch.status.tolist())
    if plain:
        assert BATCH_EXACT in statuses and "closed-form (box inactive)" in statuses
    for i in range(len(theta)):
        s, r = ref.rates(array, theta[i], hdot[i]), batch[i]
        assert not s.fallback and not r.fallback
        scale = 1.0 + np.max(np.abs(s.theta_dot))
        # the exact backend is itself exact to about 1e-8 along a free null direction (n = 6)
        tol = 1e-7 if array.n > 4 else 1e-12
        for f in ("theta_dot", "particular", "null"):
            assert np.max(np.abs(getattr(r, f) - getattr(s, f))) <= tol * scale, (i, f, r, s)
        assert np.max(np.abs(r.torque_error - s.torque_error)) <= tol * array.h_ref * scale
        for f in ("m", "k", "lam"):
            assert abs(getattr(r, f) - getattr(s, f)) <= RTOL * abs(getattr(s, f)), (i, f)
        assert r.bound_active == s.bound_active, i
        assert np.all(r.theta_dot >= law._lb0 - 1e-12) and np.all(r.theta_dot <= law._ub0 + 1e-12)
        if r.status == BATCH_EXACT and i % (4 if array.n <= 4 else 40) == 0:  # solve_exact: 3^n sets
            exact = solve_exact(ref.box_qp(array, theta[i], hdot[i]))
            bound = (1e-7 if array.n > 4 else RTOL) * (1.0 + np.max(np.abs(exact)))
            assert np.max(np.abs(r.theta_dot - exact)) <= bound, i
            assert r.iterations >= 1 and r.solve_time >= 0.0
        elif plain and r.status == "closed-form (box inactive)":
            assert s.status == r.status and r.iterations == 0


def test_qp_law_with_an_acceleration_limit_keeps_its_state():
    """accel_limit: every row's box is around the previous rates of the last rates(); they stay."""
    array = qpsteer.pyramid()
    rng = np.random.default_rng(9)
    theta, hdot = law_states(array, rng)
    law = qpsteer.laws.get("qp-sr+null", accel_limit=20.0, dt=0.01)
    law.rates(array, [0.1, 0.2, 0.3, 0.4], [0.5, 0.5, 0.0])
    prior = copy.deepcopy(law)
    batch = law.rates_batch(array, theta, hdot)
    assert batch.vectorized
    for i in range(0, len(theta), 3):
        s = copy.deepcopy(prior).rates(array, theta[i], hdot[i])
        assert not s.fallback
        assert np.max(np.abs(batch.theta_dot[i] - s.theta_dot)) <= 1e-9 * (1.0 + np.max(np.abs(s.theta_dot)))
    nxt = law.rates(array, theta[0], hdot[0])
    np.testing.assert_allclose(
        nxt.theta_dot, prior.rates(array, theta[0], hdot[0]).theta_dot, rtol=0, atol=1e-9
    )
