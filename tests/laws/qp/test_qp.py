"""Tests of the per-step QP law (qpsteer.laws.qp): accuracy per backend, box, fallback, inputs."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import qpsolvers
from conftest import assert_rates_split
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

import qpsteer
from qpsteer import laws
from qpsteer.errors import (
    InfeasibleError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    SolverUnavailableError,
    UnknownKeywordError,
    UnknownNameError,
)
from qpsteer.laws import NondirectionalNull, SRInverse
from qpsteer.laws.qp import QPSteering, make_qp_sr, make_qp_sr_null
from qpsteer.model.kinematics import ArrayState
from qpsteer.model.singularity import null_vector
from qpsteer.qp import K_FLOOR, available_solvers, solve_exact

ARRAY = qpsteer.pyramid()
SOLVERS = available_solvers()

#: One tolerance table for every backend: (box inactive: relative to closed-form SR,
#: box active: absolute vs the exact bounded least-squares solution, rad/s). These are the
#: issue's targets; the refinement (or an exact active-set backend) is what meets them.
TOL = {
    "osqp": (1e-6, 1e-5),
    "daqp": (1e-6, 1e-5),
    "quadprog": (1e-6, 1e-5),
    "proxqp": (1e-6, 1e-5),
    "piqp": (1e-6, 1e-5),
    "clarabel": (1e-6, 1e-5),
    "highs": (1e-6, 1e-5),
    "qpsolvers:osqp": (1e-6, 1e-5),
    "qpsolvers:daqp": (1e-6, 1e-5),
    "qpsolvers:quadprog": (1e-6, 1e-5),
}
#: How far any answer may leave the box, rad/s.
BOX_TOL = 1e-9


@pytest.fixture(autouse=True)
def _quiet_backends():
    # qpsolvers converts dense P to CSC for the sparse backends and says so; not what we test.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=UserWarning, module="qpsolvers")
        warnings.filterwarnings("ignore", message=".*Converted matrix.*")
        # qpsolvers' OSQP wrapper calls OSQP.solve() without raise_error.
        warnings.filterwarnings("ignore", category=PendingDeprecationWarning, module="osqp")
        yield


def random_states(seed: int, count: int, min_m: float = 0.0):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        theta = rng.uniform(-np.pi, np.pi, 4) if len(out) % 3 else rng.normal(0.0, 0.4, 4)
        hdot = rng.normal(size=3) * rng.choice([0.2, 1.0, 3.0])
        if ArrayState(ARRAY, theta).m > min_m:
            out.append((theta, hdot))
    return out


def stacked_reference(theta, hdot, k, x_ref, lb, ub):
    """Independent exact solution: bounded least squares on [J; sqrt(c) I] x ~ [hdot; sqrt(c) x_ref]."""
    J = ARRAY.jacobian(theta)
    c = k + K_FLOOR
    A = np.vstack([J, math.sqrt(c) * np.eye(4)])
    b = np.concatenate([hdot, math.sqrt(c) * x_ref])
    res = lsq_linear(A, b, bounds=(lb, ub), method="bvls", tol=1e-14, lsmr_tol="auto", max_iter=200)
    assert res.success
    return res.x


def test_tolerance_table_covers_installed_backends():
    assert set(SOLVERS) <= set(TOL)
    assert SOLVERS[0] == "osqp"


# -- box inactive: the QP is the closed-form SR (+ null) law ----------------------------------------


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize(
    "schedule",
    [
        pytest.param({}, id="paper"),
        pytest.param({"k0": 0.0, "k_max": 0.2, "m_cr": 10.0}, id="k=0"),
        pytest.param({"k0": 100.0, "k_max": 0.2, "m_cr": 10.0}, id="k=k_max"),
    ],
)
@pytest.mark.parametrize("with_null", [False, True], ids=["sr", "sr+null"])
def test_box_inactive_equals_closed_form(solver, schedule, with_null):
    rel = TOL[solver][0]
    null = NondirectionalNull() if with_null else None
    qp = QPSteering(rate_limit=1e3, null=null, solver=solver, **schedule)
    sr = SRInverse(null=null, **schedule)
    # k = 0 is the pseudoinverse, whose rates blow up near singular states; the floor's relative
    # effect is K_FLOOR / sigma_min^2, so stay where the pseudoinverse is well conditioned.
    min_m = 0.5 if schedule.get("k0") == 0.0 else 0.0
    ks = []
    for theta, hdot in random_states(1, 12, min_m):
        step = qp.rates(ARRAY, theta, hdot)
        ref = sr.rates(ARRAY, theta, hdot)
        assert not step.fallback, step.status
        assert not step.bound_active
        assert step.k == ref.k
        ks.append(step.k)
        err = np.max(np.abs(step.theta_dot - ref.theta_dot)) / np.max(np.abs(ref.theta_dot))
        assert err <= rel, (solver, step.k, err)
    if schedule.get("k0") == 0.0:
        assert all(k == 0.0 for k in ks)
    if schedule.get("k0") == 100.0:
        assert all(k == 0.2 for k in ks)


# -- box active: the QP is the exact bounded least-squares solution ---------------------------------


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("with_null", [False, True], ids=["sr", "sr+null"])
def test_box_active_equals_exact_solution(solver, with_null):
    tol = TOL[solver][1]
    null = NondirectionalNull() if with_null else None
    rng = np.random.default_rng(7)
    active = 0
    for i, (theta, hdot) in enumerate(random_states(2, 16)):
        limit = [2.0, 1.0, 0.5][i % 3]
        rate_limit = limit if i % 2 else rng.uniform(0.3, 2.0, 4)
        law = QPSteering(rate_limit=rate_limit, null=null, solver=solver)
        step = law.rates(ARRAY, theta, 3.0 * hdot)
        assert not step.fallback, step.status
        ub = np.broadcast_to(np.asarray(rate_limit, dtype=float), (4,))
        x_ref = np.zeros(4) if null is None else np.array(null.compute(ArrayState(ARRAY, theta))[0])
        ref = stacked_reference(theta, 3.0 * hdot, step.k, x_ref, -ub, ub)
        assert np.max(np.abs(step.theta_dot - ref)) <= tol, (solver, i, step.theta_dot, ref)
        assert np.all(np.abs(step.theta_dot) <= ub + BOX_TOL)
        active += step.bound_active
    assert active >= 10  # the test is about active boxes


@pytest.mark.parametrize("with_null", [False, True], ids=["sr", "sr+null"])
def test_solve_exact_matches_lsq_linear(with_null):
    null = NondirectionalNull() if with_null else None
    law = QPSteering(rate_limit=1.0, null=null)
    for theta, hdot in random_states(3, 20):
        prob = law.problem(ARRAY, theta, 2.0 * hdot)
        assert isinstance(prob, qpsolvers.Problem)
        x = solve_exact(prob)
        geo = ArrayState(ARRAY, theta)
        x_ref = np.zeros(4) if null is None else np.array(null.compute(geo)[0])
        k = law.gain(geo.m)
        ref = stacked_reference(theta, 2.0 * hdot, k, x_ref, prob.lb, prob.ub)
        assert np.max(np.abs(x - ref)) <= 1e-6
        assert np.all(x >= prob.lb) and np.all(x <= prob.ub)


def test_problem_matches_formulation():
    law = make_qp_sr_null(rate_limit=1.5)
    theta, hdot = np.array([0.3, -0.2, 0.5, 0.1]), np.array([1.0, 0.2, 0.0])
    prob = law.problem(ARRAY, theta, hdot)
    geo = ArrayState(ARRAY, theta)
    J = geo.jacobian()
    c = law.gain(geo.m) + K_FLOOR
    x_ref = np.array(NondirectionalNull().compute(geo)[0])
    np.testing.assert_allclose(prob.P, J.T @ J + c * np.eye(4), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(prob.q, -J.T @ hdot - c * x_ref, rtol=1e-13, atol=1e-14)
    np.testing.assert_array_equal(prob.lb, -1.5 * np.ones(4))
    np.testing.assert_array_equal(prob.ub, 1.5 * np.ones(4))
    assert prob.G is None and prob.A is None


def test_weights_give_weighted_least_squares():
    W = np.diag([1.0, 4.0, 0.25])
    law = QPSteering(rate_limit=1e3, weights=[1.0, 4.0, 0.25], null=NondirectionalNull())
    for theta, hdot in random_states(4, 6, min_m=0.3):
        step = law.rates(ARRAY, theta, hdot)
        geo = ArrayState(ARRAY, theta)
        J = geo.jacobian()
        c = law.gain(geo.m) + K_FLOOR
        x_ref = np.array(NondirectionalNull().compute(geo)[0])
        ref = np.linalg.solve(J.T @ W @ J + c * np.eye(4), J.T @ W @ hdot + c * x_ref)
        assert np.max(np.abs(step.theta_dot - ref)) <= 1e-6 * np.max(np.abs(ref))


# -- the Step -----------------------------------------------------------------------------------------


def test_step_fields_and_null_split():
    law = make_qp_sr_null()
    theta, hdot = np.array([0.1, 0.7, -0.4, 0.2]), np.array([3.0, -1.0, 0.5])
    step = law.rates(ARRAY, theta, hdot)
    J = ARRAY.jacobian(theta)
    # The split: the null part in the null space of J, the particular part orthogonal to it.
    assert np.max(np.abs(J @ step.null)) <= 1e-12
    n_hat = null_vector(J) / np.linalg.norm(null_vector(J))
    assert abs(n_hat @ step.particular) <= 1e-12 * np.linalg.norm(step.particular)
    assert np.linalg.norm(step.null) > 1e-3  # there is a null part to split off
    np.testing.assert_allclose(step.torque_error, hdot - J @ step.theta_dot, atol=1e-14)
    assert step.bound_active and not step.fallback
    assert step.status == "solved" and step.iterations > 0 and step.solve_time > 0
    assert step.lam > 0 and step.m == pytest.approx(ArrayState(ARRAY, theta).m)
    assert np.linalg.norm(step.torque_error) > 1e-3  # 3 N m is more than the box allows here


def test_registry_and_lazy_names():
    assert laws.QPSteering is QPSteering
    law = laws.get("qp-sr", rate_limit=1.5, k0=0.1)
    assert isinstance(law, QPSteering) and law.name == "qp-sr" and law.null is None
    law = laws.get("qp-sr+null", lam_max=2.0, solver="daqp")
    assert law.name == "qp-sr+null" and isinstance(law.null, NondirectionalNull)
    assert law.null.lam_max == 2.0 and law.solver == "daqp"
    assert not QPSteering.exact
    with pytest.raises(UnknownKeywordError, match="max_iter"):
        laws.get("qp-sr", max_iters=10)


def test_reset_makes_runs_repeatable():
    law = make_qp_sr_null()
    states = random_states(5, 8)
    first = [law.rates(ARRAY, th, hd).theta_dot for th, hd in states]
    law.reset()
    second = [law.rates(ARRAY, th, hd).theta_dot for th, hd in states]
    np.testing.assert_array_equal(np.array(first), np.array(second))


# -- maneuvers ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def x_axis():
    return qpsteer.builtin_maneuvers()["x_axis"]


def test_x_axis_sampled_qp_sr_null_respects_limit(x_axis, capsys):
    traj = qpsteer.simulate(ARRAY, "qp-sr+null", x_axis, method="sampled")
    paper = qpsteer.simulate(ARRAY, "sr+null", x_axis, method="sampled")
    assert traj.success and traj.law == "qp-sr+null"
    assert float(np.max(traj.max_rate)) <= 2.0 + 1e-9
    assert float(np.max(paper.max_rate)) > 2.4  # the paper's SR + null breaks the limit
    assert float(np.min(traj.m)) > 0.5  # and the QP law still keeps m away from 0
    assert traj.fallbacks == 0
    summary = traj.summary()
    assert summary["max_rate"] <= 2.0 + 1e-9
    assert math.isfinite(summary["torque_error_integral"]) and summary["torque_error_integral"] > 0
    with capsys.disabled():
        print(
            f"\nx_axis sampled qp-sr+null: max rate {summary['max_rate']:.6f} rad/s, min m "
            f"{summary['min_m']:.3f}, torque error integral {summary['torque_error_integral']:.4f} N m s, "
            f"max {summary['max_torque_error']:.4f} N m (sr+null max rate {np.max(paper.max_rate):.3f})"
        )


def test_x_axis_continuous_qp_sr_respects_limit(x_axis):
    short = qpsteer.Maneuver(**{**x_axis.__dict__, "t_end": 1.0})
    traj = qpsteer.simulate(ARRAY, "qp-sr", short, method="continuous", rtol=1e-6, atol=1e-8)
    assert traj.success
    assert float(np.max(traj.max_rate)) <= 2.0 + 1e-9


# -- fallback -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("solver", "settings"),
    [
        ("osqp", {"max_iter": 1}),
        ("qpsolvers:osqp", {"max_iter": 1}),
        ("daqp", {"iter_limit": 1}),
    ],
)
def test_forced_failure_takes_fallback(solver, settings):
    assert solver in SOLVERS, f"{solver} is part of the test extra and must be installed"
    law = make_qp_sr_null(rate_limit=1.0, solver=solver, **settings)
    theta, hdot = np.array([0.1, 0.7, -0.4, 0.2]), np.array([3.0, -1.0, 0.5])
    step = law.rates(ARRAY, theta, hdot)
    assert step.fallback
    assert np.all(np.isfinite(step.theta_dot))
    assert np.all(np.abs(step.theta_dot) <= 1.0 + BOX_TOL)
    # Direction-preserving: the fallback is the closed-form SR + null rates scaled into the box.
    ref = SRInverse(null=NondirectionalNull()).rates(ARRAY, theta, hdot).theta_dot
    scale = 1.0 / np.max(np.abs(ref))
    np.testing.assert_allclose(step.theta_dot, scale * ref, rtol=1e-12, atol=1e-15)


def test_non_finite_solver_output_takes_fallback(monkeypatch):
    law = make_qp_sr(solver="daqp")

    def broken(P, q, lb, ub):
        return np.full(4, np.nan), "solved", 1, True

    # A request the box cannot meet, so the solver is called (inside the box the closed form is used).
    monkeypatch.setattr(law, "_solve", broken)
    step = law.rates(ARRAY, [0.0, 0.0, 0.0, 0.0], [10.0, 0.0, 0.0])
    assert step.fallback and "non-finite" in step.status
    assert np.all(np.isfinite(step.theta_dot)) and np.all(np.abs(step.theta_dot) <= 2.0)

    def raises(P, q, lb, ub):
        raise RuntimeError("boom")

    monkeypatch.setattr(law, "_solve", raises)
    step = law.rates(ARRAY, [0.0, 0.0, 0.0, 0.0], [10.0, 0.0, 0.0])
    assert step.fallback and "boom" in step.status


def test_fallbacks_counted_in_trajectory(x_axis):
    law = make_qp_sr_null(max_iter=1)
    # The box is first active (so OSQP is called, and fails) at t = 0.59 s.
    traj = qpsteer.simulate(ARRAY, law, x_axis, method="sampled", t_end=0.8)
    assert traj.fallbacks == int(np.count_nonzero(traj.fallback)) > 0
    assert traj.summary()["fallbacks"] == traj.fallbacks
    assert float(np.max(traj.max_rate)) <= 2.0 + BOX_TOL


# -- constraints ------------------------------------------------------------------------------------------


def test_accel_limit_respected(x_axis):
    a, dt = 20.0, 0.01
    law = make_qp_sr_null(accel_limit=a, dt=dt)
    traj = qpsteer.simulate(ARRAY, law, x_axis, method="sampled", dt=dt)
    free = make_qp_sr_null()
    ref = qpsteer.simulate(ARRAY, free, x_axis, method="sampled", dt=dt)
    jumps = np.max(np.abs(np.diff(traj.theta_dot, axis=0)), axis=1)
    assert float(np.max(jumps)) <= a * dt + 1e-9
    assert float(np.max(np.abs(np.diff(ref.theta_dot, axis=0)))) > a * dt  # the limit binds
    assert float(np.max(traj.max_rate)) <= 2.0 + 1e-9


@pytest.mark.parametrize("solver", SOLVERS)
def test_held_gimbal(solver):
    # hold=: the rates boxed at 0, the schedule and null motion of the whole array (the old locked=).
    law = make_qp_sr_null(solver=solver, hold=[2])
    for theta, hdot in random_states(6, 5):
        step = law.rates(ARRAY, theta, hdot)
        assert step.theta_dot[2] == 0.0
        assert np.all(np.abs(step.theta_dot) <= 2.0 + BOX_TOL)
        prob = law.problem(ARRAY, theta, hdot)
        assert np.max(np.abs(step.theta_dot - solve_exact(prob))) <= TOL[solver][1]


def test_explicit_bounds_and_per_gimbal_limits():
    law = QPSteering(rate_limit=[2.0, 1.0, 2.0, 0.5], bounds=([-1.0, -3.0, 0.0, 0.0], [1.0, 3.0, 0.0, 3.0]))
    prob = law.problem(ARRAY, np.zeros(4), [1.0, 0.5, 0.2])
    np.testing.assert_array_equal(prob.lb, [-1.0, -1.0, 0.0, 0.0])
    np.testing.assert_array_equal(prob.ub, [1.0, 1.0, 0.0, 0.5])
    step = law.rates(ARRAY, np.zeros(4), [1.0, 0.5, 0.2])
    assert np.all(step.theta_dot >= prob.lb) and np.all(step.theta_dot <= prob.ub)
    assert step.theta_dot[2] == 0.0


# -- bad input ---------------------------------------------------------------------------------------------


def test_bad_inputs_raise_named_errors():
    with pytest.raises(InfeasibleError, match="lower bound"):
        QPSteering(bounds=([0.0, 1.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0]))
    with pytest.raises(InfeasibleError):
        QPSteering(rate_limit=2.0, bounds=(3.0, 4.0))  # empty after intersecting with +-2
    for bad in (0.0, -1.0, [2.0, 2.0, 0.0, 2.0], math.inf, math.nan):
        with pytest.raises(ParameterError, match="rate_limit"):
            QPSteering(rate_limit=bad)
    with pytest.raises(ParameterError):
        QPSteering(accel_limit=0.0)
    with pytest.raises(ParameterError):
        QPSteering(k_max=0.0)
    with pytest.raises(ParameterError):
        QPSteering(weights=[1.0, -1.0, 1.0])
    with pytest.raises(ShapeError):
        QPSteering(weights=np.ones((2, 2)))
    with pytest.raises(ShapeError):
        QPSteering(rate_limit=[2.0, 2.0, 2.0], accel_limit=[1.0, 1.0, 1.0, 1.0])
    with pytest.raises(UnknownNameError, match="installed: osqp") as info:
        QPSteering(solver="no-such-solver")
    for name in SOLVERS:
        assert name in str(info.value)
    with pytest.raises(UnknownKeywordError, match="eps_abs"):
        QPSteering(max_iters=10)
    with pytest.raises(UnknownKeywordError, match="iter_limit"):
        QPSteering(solver="daqp", iter_limt=10)
    law = make_qp_sr()
    with pytest.raises(NonFiniteError):
        law.rates(ARRAY, np.zeros(4), [np.nan, 0.0, 0.0])
    with pytest.raises(NonFiniteError):
        law.rates(ARRAY, [0.0, np.inf, 0.0, 0.0], [1.0, 0.0, 0.0])
    with pytest.raises(ShapeError):
        law.rates(ARRAY, np.zeros(3), [1.0, 0.0, 0.0])
    with pytest.raises(ShapeError):
        law.rates(ARRAY, np.zeros(4), [1.0, 0.0])
    with pytest.raises(ShapeError):
        law.problem(ARRAY, np.zeros(5), [1.0, 0.0, 0.0])
    with pytest.raises(ShapeError):
        QPSteering(rate_limit=[2.0, 2.0, 2.0]).rates(ARRAY, np.zeros(4), [1.0, 0.0, 0.0])
    with pytest.raises(ParameterError):
        QPSteering(locked=[7]).rates(ARRAY, np.zeros(4), [1.0, 0.0, 0.0])


def test_unavailable_known_solver(monkeypatch):
    # Pretend a known backend is not installed (whatever this machine has).
    others = [s for s in qpsolvers.available_solvers if s != "piqp"]
    monkeypatch.setattr(qpsolvers, "available_solvers", others)
    with pytest.raises(SolverUnavailableError, match="installed: osqp") as info:
        QPSteering(solver="piqp")
    assert isinstance(info.value, ImportError)


# -- backends qpsolvers offers that qpsteer has no row for ------------------------------------------------


def test_any_installed_qpsolvers_backend_is_usable(monkeypatch):
    # qtqp is a qpsolvers 4.13 backend that qpsteer has no profile for. Pretend it is installed,
    # backed by a fake solve function in qpsolvers' own table: the law must construct and step.
    from qpsolvers.solvers import solve_function

    calls = []

    def fake_solve_problem(problem, initvals=None, verbose=False, **settings):
        calls.append(settings)
        P = problem.P.toarray() if hasattr(problem.P, "toarray") else problem.P
        x = solve_exact(qpsolvers.Problem(P, problem.q, lb=problem.lb, ub=problem.ub))
        return qpsolvers.Solution(problem, x=x, found=True)

    monkeypatch.setattr(qpsolvers, "available_solvers", [*qpsolvers.available_solvers, "qtqp"])
    monkeypatch.setitem(solve_function, "qtqp", fake_solve_problem)
    assert "qtqp" in available_solvers()
    law = laws.get("qp-sr", solver="qtqp", some_setting=1)
    assert law.solver == "qtqp" and law.refine
    theta, hdot = np.array([0.1, 0.7, -0.4, 0.2]), np.array([9.0, -3.0, 1.5])  # beyond the box
    step = law.rates(ARRAY, theta, hdot)
    assert calls == [{"some_setting": 1}]
    assert not step.fallback and step.status == "solved" and step.bound_active
    np.testing.assert_allclose(step.theta_dot, solve_exact(law.problem(ARRAY, theta, hdot)), atol=1e-9)


def test_every_qpsolvers_backend_is_offered():
    names = available_solvers()
    assert set(qpsolvers.available_solvers) <= set(names)
    assert len(names) == len(set(names))


# -- the closed-form fast path ---------------------------------------------------------------------------


@pytest.mark.parametrize("solver", SOLVERS)
def test_box_inactive_skips_the_solver(solver, monkeypatch):
    from qpsteer.laws.qp import BOX_INACTIVE

    law = make_qp_sr_null(solver=solver)
    calls = []
    solve = law._backend._solve

    def counting(*args, **kwargs):
        calls.append(1)
        return solve(*args, **kwargs)

    monkeypatch.setattr(law._backend, "_solve", counting)
    theta, small = np.array([0.3, -0.2, 0.5, 0.1]), np.array([0.2, 0.1, 0.0])
    step = law.rates(ARRAY, theta, small)
    assert calls == []
    assert step.status == BOX_INACTIVE and step.iterations == 0 and not step.fallback
    assert step.solve_time == 0.0 and not step.bound_active
    exact = solve_exact(law.problem(ARRAY, theta, small))
    assert np.max(np.abs(step.theta_dot - exact)) <= TOL[solver][0] * np.max(np.abs(exact))
    assert_rates_split(ARRAY.jacobian(theta), step)
    # A request the box cannot meet goes to the solver, once.
    step = law.rates(ARRAY, theta, 10.0 * small)
    assert calls == [1] and step.status != BOX_INACTIVE and step.bound_active


def test_weighted_law_always_solves(monkeypatch):
    law = QPSteering(weights=[1.0, 2.0, 1.0], solver="daqp")
    calls = []
    solve = law._backend._solve
    monkeypatch.setattr(law._backend, "_solve", lambda *a: calls.append(1) or solve(*a))
    law.rates(ARRAY, np.array([0.3, -0.2, 0.5, 0.1]), [0.2, 0.1, 0.0])
    assert calls == [1]


def test_stateful_only_with_accel_limit():
    assert not make_qp_sr().stateful
    assert make_qp_sr(accel_limit=10.0).stateful
    assert QPSteering(accel_limit=[1.0, 2.0, 3.0, 4.0], dt=0.02).stateful


def test_the_law_has_one_home_and_the_toolkit_no_law():
    import qpsteer.laws.qp
    import qpsteer.qp

    assert laws.QPSteering is qpsteer.laws.qp.QPSteering
    for name in ("QPSteering", "make_qp_sr", "make_qp_sr_null"):
        assert not hasattr(qpsteer.qp, name), name
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = qpsteer.qp.no_such_name


# -- property test: every backend, random and exactly singular states ----------------------------------------

#: Exactly singular states of the pyramid (m = 0 to round-off): the elliptic (-pi/2, 0, pi/2, 0) and
#: its images, and the all-pi/2 state.
SINGULAR = [
    (-np.pi / 2, 0.0, np.pi / 2, 0.0),
    (np.pi / 2, 0.0, -np.pi / 2, 0.0),
    (0.0, -np.pi / 2, 0.0, np.pi / 2),
    (np.pi / 2, np.pi / 2, np.pi / 2, np.pi / 2),
]
_LAWS: dict[tuple[str, bool, float], QPSteering] = {}


def _law(solver: str, with_null: bool, limit: float) -> QPSteering:
    key = (solver, with_null, limit)
    if key not in _LAWS:
        _LAWS[key] = QPSteering(
            rate_limit=limit, null=NondirectionalNull() if with_null else None, solver=solver
        )
    return _LAWS[key]


_angles = st.lists(st.floats(-np.pi, np.pi, allow_nan=False), min_size=4, max_size=4)
_states = st.one_of(
    _angles,
    st.sampled_from(SINGULAR),
    st.tuples(st.sampled_from(SINGULAR), st.floats(-1e-6, 1e-6)).map(lambda p: [a + p[1] for a in p[0]]),
)


@pytest.mark.parametrize("solver", SOLVERS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    theta=_states,
    hdot=st.lists(st.floats(-4.0, 4.0, allow_nan=False), min_size=3, max_size=3),
    limit=st.sampled_from([0.5, 1.0, 2.0]),
    with_null=st.booleans(),
)
def test_property_rates_are_the_exact_qp_solution(solver, theta, hdot, limit, with_null):
    law = _law(solver, with_null, limit)
    th, hd = np.array(theta, dtype=float), np.array(hdot)
    exact = solve_exact(law.problem(ARRAY, th, hd))
    step = law.rates(ARRAY, th, hd)
    x = step.theta_dot
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(step.particular)) and np.all(np.isfinite(step.null))
    assert np.all(np.abs(x) <= limit + BOX_TOL)
    assert not step.fallback, step.status
    inactive_rel, active_abs = TOL[solver]
    tol = active_abs if step.bound_active else inactive_rel * max(1.0, float(np.max(np.abs(exact))))
    assert np.max(np.abs(x - exact)) <= tol, (step.status, x, exact)
    J = ARRAY.jacobian(th)
    assert_rates_split(J, step)
    assert np.max(np.abs(J @ step.null)) <= 1e-9 * (1.0 + np.max(np.abs(step.null)))
