"""The receding-horizon law ``qp-mpc`` (:mod:`qpsteer.laws.mpc`): its QP, its promises, its targets.

The QP's block-structured Hessian is checked against the sum it stands for, built term by term;
the flown steps against the protocol (finite, inside the box and the acceleration box, ``J null =
0``, exact torque where the box allows); the maneuvers against issue 31's targets (X: torque
delivered to 1e-3 N m s, within 2 rad/s, min m >= 0.7; XY and corner: no worse than qp-sr+null).
"""

from __future__ import annotations

import copy
import pickle
import threading

import numpy as np
import pytest

import qpsteer
from qpsteer import laws
from qpsteer.attitude.problem import load_attitude_problem, run_problem
from qpsteer.errors import InputTypeError, MethodError, ParameterError, UnknownNameError
from qpsteer.laws.mpc import PredictiveQP
from qpsteer.model.singularity import measure_gradient

ARRAY = qpsteer.pyramid()


def _torque_integral(traj, dt: float) -> float:
    return float(np.sum(np.linalg.norm(traj.torque_error[:-1], axis=1)) * dt)


def test_the_hessian_is_the_sum_it_stands_for():
    """P, q of the block form equal the objective's terms summed node by node (module docstring)."""
    rng = np.random.default_rng(3)
    law = PredictiveQP(steps=5, horizon=0.5, accel_limit=None)
    theta, hdot = rng.uniform(-2, 2, 4), rng.normal(size=3)
    nominal = rng.normal(0, 0.5, (5, 4))
    tau = law.intervals()
    targets = ARRAY.momentum(theta) + np.cumsum(rng.normal(size=(5, 3)) * tau[:, None], axis=0)
    P, q, _ = law._qp(ARRAY, theta, hdot, nominal, targets)
    # Build the same quadratic by brute force: S_k maps d to delta theta_k.
    N, n = nominal.shape
    nodes = theta + np.cumsum(tau[:, None] * nominal, axis=0)
    P_ref, q_ref = np.zeros((N * n, N * n)), np.zeros(N * n)
    for k in range(N):
        S = np.zeros((n, N * n))
        for j in range(k + 1):
            S[:, j * n : (j + 1) * n] = tau[j] * np.eye(n)
        J = ARRAY.jacobian(nodes[k])
        r = ARRAY.momentum(nodes[k]) - targets[k]
        m = np.sqrt(np.linalg.det(J @ J.T))
        g = measure_gradient(ARRAY, nodes[k])
        short = max(law.m_ref - m, 0.0)
        M = law.momentum_weight * J.T @ J + law.trust_weight * np.eye(n)
        v = law.momentum_weight * J.T @ r
        if short > 0:
            M = M + law.singularity_weight * np.outer(g, g)
            v = v - law.singularity_weight * short * g
        P_ref += S.T @ M @ S
        q_ref += S.T @ v
    P_ref += law.rate_weight * np.eye(N * n)
    q_ref += law.rate_weight * nominal.reshape(-1)
    J0 = ARRAY.jacobian(theta)
    P_ref[:n, :n] += law.torque_weight * J0.T @ J0
    q_ref[:n] += law.torque_weight * J0.T @ (J0 @ nominal[0] - hdot)
    D = np.eye(N * n) - np.eye(N * n, k=-n)
    D = D[n:]  # no rate flown yet: the changes within the plan only
    P_ref += law.smoothing_weight * D.T @ D
    q_ref += law.smoothing_weight * D.T @ (D @ nominal.reshape(-1))
    np.testing.assert_allclose(P, P_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(q, q_ref, rtol=1e-12, atol=1e-9)


def test_the_qp_is_the_same_for_ten_times_the_rotor_momentum():
    """Every weight is on normalised quantities: the array with ten times the rotor momentum under a
    ten times larger request poses the same QP (to round-off)."""
    rng = np.random.default_rng(11)
    law = PredictiveQP(accel_limit=None)
    big = qpsteer.pyramid(h0=10.0)
    for _ in range(10):
        theta, hdot = rng.uniform(-3, 3, 4), rng.normal(size=3)
        nominal = rng.normal(0, 0.5, (law.steps, 4))
        increments = rng.normal(size=(law.steps, 3)) * law.intervals()[:, None]
        unit_qp = law._qp(ARRAY, theta, hdot, nominal, ARRAY.momentum(theta) + np.cumsum(increments, axis=0))
        big_qp = law._qp(
            big, theta, 10 * hdot, nominal, big.momentum(theta) + np.cumsum(10 * increments, axis=0)
        )
        for a, b in zip(unit_qp, big_qp):
            np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-9 * np.abs(a).max())


def test_every_step_keeps_the_promises():
    rng = np.random.default_rng(5)
    law = laws.get("qp-mpc", rate_limit=1.5, accel_limit=30.0)
    theta = rng.uniform(-3, 3, 4)
    previous = None
    for k in range(60):
        hdot = 3.0 * rng.normal(size=3)
        step = law.rates(ARRAY, theta, hdot, t=0.01 * k)
        assert np.all(np.isfinite(step.theta_dot)) and np.max(np.abs(step.theta_dot)) <= 1.5
        if previous is not None:
            assert np.max(np.abs(step.theta_dot - previous)) <= 30.0 * 0.01 + 1e-12
        J = ARRAY.jacobian(theta)
        np.testing.assert_allclose(J @ step.null, 0.0, atol=1e-10)
        np.testing.assert_allclose(step.particular + step.null, step.theta_dot, atol=1e-12)
        np.testing.assert_allclose(step.torque_error, hdot - J @ step.theta_dot, atol=1e-12)
        assert step.extras["preview"] == "held"
        previous = step.theta_dot
        theta = theta + 0.01 * step.theta_dot


def test_a_feasible_request_is_delivered_exactly():
    law = laws.get("qp-mpc")
    step = law.rates(ARRAY, [0.3, -0.2, 0.5, 0.1], [0.2, -0.1, 0.1])
    assert np.linalg.norm(step.torque_error) < 1e-12 and not step.fallback


def test_a_solve_out_of_iterations_falls_back_with_a_flag():
    law = laws.get("qp-mpc", max_iter=1)  # an OSQP setting: one ADMM iteration cannot converge
    step = law.rates(ARRAY, [0.3, -0.2, 0.5, 0.1], [0.5, 0.2, -0.3])
    assert step.fallback and step.status.startswith("fallback")
    assert np.all(np.isfinite(step.theta_dot)) and np.max(np.abs(step.theta_dot)) <= 2.0


def test_copies_are_fresh_laws_with_the_same_parameters():
    law = laws.get("qp-mpc")
    law.set_preview(lambda t: np.array([1.0, 0.0, 0.0]))
    theta, hdot = np.array([0.1, 0.7, -0.4, 0.2]), np.array([1.0, -0.5, 0.5])
    law.rates(ARRAY, theta, hdot)
    fresh = laws.get("qp-mpc").rates(ARRAY, theta, hdot).theta_dot
    for copied in (pickle.loads(pickle.dumps(law)), copy.deepcopy(law)):
        assert copied.preview is None and repr(copied) == repr(law)
        np.testing.assert_allclose(copied.rates(ARRAY, theta, hdot).theta_dot, fresh, atol=1e-12)


def test_the_preview_is_used_and_restored():
    law = laws.get("qp-mpc")
    seen = []
    law.set_preview(lambda t: seen.append(t) or np.array([0.0, 1.0, 0.0]))
    assert law.rates(ARRAY, np.zeros(4), [0.0, 1.0, 0.0]).extras["preview"] == "given"
    assert len(seen) == law.steps and seen[0] == pytest.approx(0.005)  # the first interval's midpoint
    mine = law.preview
    man = qpsteer.load_maneuver("x_axis")
    qpsteer.simulate(man.array, law, man, method="sampled", t_end=0.05)
    assert law.preview is mine  # the run previewed its maneuver, then gave the law's own back
    law.set_preview([0.0, 0.0, 1.0])
    assert law.rates(ARRAY, np.zeros(4), [0.0, 0.0, 1.0]).extras["preview"] == "given"


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"horizon": 0.0}, ParameterError),
        ({"steps": 0}, ParameterError),
        ({"steps": 2.5}, InputTypeError),
        ({"iterations": True}, InputTypeError),
        ({"rate_limit": -1.0}, ParameterError),
        ({"singularity_weight": -1.0}, ParameterError),
        ({"smoothing_weight": 1e308}, ParameterError),  # numpy overflowed, then the step fell back
        ({"horizon": 1e100}, ParameterError),  # OSQP: "problem non convex", the step fell back
        ({"solver": np.zeros((2, 2))}, UnknownNameError),  # was numpy's "truth value ... ambiguous"
        ({"solver": ["osqp"]}, UnknownNameError),
        ({"solver": "oqsp"}, UnknownNameError),
    ],
)
def test_bad_parameters_are_named(kwargs, error):
    with pytest.raises(error, match=next(iter(kwargs))):
        laws.get("qp-mpc", **kwargs)


def test_the_continuous_method_is_refused():
    with pytest.raises(MethodError, match="stateful"):
        qpsteer.simulate(ARRAY, "qp-mpc", [1.0, 0.0, 0.0], 0.1)


@pytest.fixture(scope="module")
def maneuver_runs():
    runs = {}
    for name in ("x_axis", "xy_axis", "corner"):
        man = qpsteer.load_maneuver(name)
        for law in ("qp-mpc", "qp-sr+null"):
            runs[name, law] = (man, qpsteer.simulate(man.array, man_law(man, law), man, method="sampled"))
    return runs


def man_law(man, name):
    return laws.get(name, **man.params_for(name))


def test_x_maneuver_meets_issue_31_s_targets(maneuver_runs):
    man, traj = maneuver_runs["x_axis", "qp-mpc"]
    assert traj.status == "success"
    assert _torque_integral(traj, man.dt) <= 1e-3
    assert np.max(np.abs(traj.theta_dot)) <= 2.0
    assert np.min(traj.m) >= 0.7
    # the local QP law it improves on gives torque up (0.2 N m s) and gets to 0.63
    _, local = maneuver_runs["x_axis", "qp-sr+null"]
    assert _torque_integral(local, man.dt) > 0.1 and np.min(local.m) < np.min(traj.m)


@pytest.mark.parametrize("name", ["xy_axis", "corner"])
def test_xy_and_corner_are_no_worse_than_the_local_qp_law(maneuver_runs, name):
    man, mpc = maneuver_runs[name, "qp-mpc"]
    _, local = maneuver_runs[name, "qp-sr+null"]
    assert _torque_integral(mpc, man.dt) <= _torque_integral(local, man.dt)
    assert np.max(np.abs(mpc.theta_dot)) <= man.rate_limit


@pytest.mark.slow
def test_the_slew_is_flown_with_the_reference_as_preview():
    problem = load_attitude_problem("slew_60deg")
    traj = run_problem(problem, "qp-mpc")
    assert traj.status == "success"
    assert np.max(np.abs(traj.theta_dot_cmd)) <= problem.rate_limit
    assert traj.error_angle_deg[-1] < 0.1
    assert traj.momentum_residual() < 1e-8


def test_threads_each_with_their_own_law_fly_the_single_threaded_run():
    """No state outside the instance: laws in parallel threads give the rates of a run alone; one
    instance shared by two threads (its lock serialises them) returns valid steps only."""
    man = qpsteer.load_maneuver("x_axis")
    alone = qpsteer.simulate(man.array, laws.get("qp-mpc"), man, t_end=0.5, method="sampled")
    results: list = [None] * 3
    errors: list[str] = []

    def fly(i: int) -> None:
        try:
            results[i] = qpsteer.simulate(man.array, laws.get("qp-mpc"), man, t_end=0.5, method="sampled")
        except Exception as exc:
            errors.append(f"{type(exc).__name__}: {exc}")

    shared = laws.get("qp-mpc")
    rng = np.random.default_rng(9)
    states = [(rng.uniform(-3, 3, 4), rng.normal(size=3)) for _ in range(40)]

    def hammer() -> None:
        try:
            for k, (th, hd) in enumerate(states):
                step = shared.rates(ARRAY, th, hd, t=0.01 * k)
                if not (np.all(np.isfinite(step.theta_dot)) and np.max(np.abs(step.theta_dot)) <= 2.0):
                    errors.append(f"bad step {step.theta_dot}")
        except Exception as exc:
            errors.append(f"{type(exc).__name__}: {exc}")

    threads = [threading.Thread(target=fly, args=(i,)) for i in range(3)]
    threads += [threading.Thread(target=hammer) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads) and errors == [], errors[:3]
    for traj in results:
        np.testing.assert_array_equal(traj.theta_dot, alone.theta_dot)
