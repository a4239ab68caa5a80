"""Tests of the box-QP toolkit (qpsteer.qp): BoxQP, sr_qp, limits, the exact active set, backends."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
import qpsolvers

import qpsteer
from qpsteer.errors import (
    InfeasibleError,
    InputTypeError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    SolverUnavailableError,
    UnknownKeywordError,
    UnknownNameError,
)
from qpsteer.laws import NondirectionalNull
from qpsteer.qp import (
    K_FLOOR,
    AccelerationLimit,
    ActiveSetResult,
    BackendResult,
    Bounds,
    Box,
    BoxQP,
    Hold,
    RateLimit,
    available_solvers,
    intersect,
    make_backend,
    refine_active_set,
    solve_exact,
    sr_qp,
)
from qpsteer.qp.backends import DIRECT, solver_table
from qpsteer.qp.backends import osqp as osqp_backend
from qpsteer.qp.backends.qpsolvers import QpsolversBackend

ARRAY = qpsteer.pyramid()
SOLVERS = available_solvers()


@pytest.fixture(autouse=True)
def _quiet_backends():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=UserWarning, module="qpsolvers")
        warnings.filterwarnings("ignore", message=".*Converted matrix.*")
        warnings.filterwarnings("ignore", category=PendingDeprecationWarning, module="osqp")
        yield


def random_qp(seed: int, n: int = 4, limit: float = 1.0) -> BoxQP:
    """A strictly convex box QP with some bounds active at its optimum."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    P = A @ A.T + 0.1 * np.eye(n)
    return BoxQP(P, 3.0 * rng.normal(size=n), -limit * np.ones(n), limit * np.ones(n))


# -- imports ------------------------------------------------------------------------------------------


def test_import_qpsteer_qp_imports_no_solver():
    code = (
        "import sys, qpsteer, qpsteer.qp, qpsteer.laws.qp\n"
        "law = qpsteer.laws.get('sr+null')\n"
        "bad = [m for m in ('osqp', 'daqp', 'quadprog', 'qpsolvers', 'casadi', 'proxsuite', 'piqp')"
        " if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


@pytest.mark.parametrize("solver", ["osqp", "daqp", "quadprog"])
def test_a_direct_backend_steps_without_importing_qpsolvers(solver):
    """A law on a direct backend builds and solves a box-active step; qpsolvers stays out (a large import)."""
    code = (
        "import sys, qpsteer, numpy as np\n"
        f"law = qpsteer.laws.get('qp-sr+null', solver={solver!r})\n"
        "step = law.rates(qpsteer.pyramid(), np.zeros(4), np.array([3.0, 0.0, 0.0]))\n"
        "assert step.status.startswith(('solved', 'optimal')) and not step.fallback, step.status\n"
        f"assert {solver!r} in sys.modules\n"
        "print('qpsolvers' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


# -- BoxQP and sr_qp ------------------------------------------------------------------------------------


def test_box_qp_value():
    qp = random_qp(0)
    x = np.array([0.1, -0.2, 0.3, 0.0])
    assert qp.n == 4
    assert qp.objective(x) == pytest.approx(0.5 * x @ qp.P @ x + qp.q @ x)
    prob = qp.to_qpsolvers()
    assert isinstance(prob, qpsolvers.Problem) and prob.G is None and prob.A is None
    back = BoxQP.from_qpsolvers(prob)
    for a, b in zip((back.P, back.q, back.lb, back.ub), (qp.P, qp.q, qp.lb, qp.ub)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ParameterError, match="general constraints"):
        BoxQP.from_qpsolvers(qpsolvers.Problem(qp.P, qp.q, G=np.eye(4), h=np.ones(4)))
    with pytest.raises(ShapeError, match="BoxQP"):
        BoxQP(np.eye(3), np.zeros(4), np.zeros(4), np.ones(4))
    with pytest.raises(ShapeError):
        BoxQP(np.eye(4), np.zeros(4), np.zeros(3), np.ones(4))
    with pytest.raises(AttributeError):
        qp.q = np.zeros(4)  # frozen


def test_sr_qp_formulation_with_weights():
    theta, hdot = np.array([0.3, -0.2, 0.5, 0.1]), np.array([1.0, 0.2, -0.4])
    state = ARRAY.state(theta)
    J = state.jacobian()
    W = np.diag([1.0, 4.0, 0.25])
    x_ref, _ = NondirectionalNull().compute(state)
    lb, ub = -np.ones(4), np.ones(4)
    c = 0.05 + K_FLOOR
    for weights, Wm in ((None, np.eye(3)), (W, W)):
        qp = sr_qp(state, hdot, 0.05, x_ref, weights, lb, ub)
        np.testing.assert_allclose(qp.P, J.T @ Wm @ J + c * np.eye(4), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(qp.q, -J.T @ Wm @ hdot - c * np.array(x_ref), rtol=1e-13, atol=1e-14)
        assert qp.lb is lb and qp.ub is ub


# -- limits ---------------------------------------------------------------------------------------------


def test_limits_give_boxes_and_compose():
    lb, ub = RateLimit(2.0).box(4)
    np.testing.assert_array_equal(lb, -2.0 * np.ones(4))
    np.testing.assert_array_equal(ub, 2.0 * np.ones(4))
    box = intersect(
        RateLimit([2.0, 1.0, 2.0, 0.5]).box(4),
        Bounds([-1.0, -3.0, 0.0, 0.0], 3.0).box(4),
        Hold([2]).box(4),
        AccelerationLimit(10.0, 0.01).box(4, np.array([0.95, 0.0, 0.0, 0.45])),
    )
    assert isinstance(box, Box)
    np.testing.assert_allclose(box.lb, [0.85, -0.1, 0.0, 0.35])
    np.testing.assert_allclose(box.ub, [1.05, 0.1, 0.0, 0.5])
    # Without previous rates the acceleration limit does not bound anything.
    assert np.all(np.isinf(AccelerationLimit(10.0, 0.01).box(4).lb))
    held = Hold([3, 1, 1]).box(4)
    assert Hold([3, 1, 1]).indices == (1, 3)
    np.testing.assert_array_equal(held.lb, [-np.inf, 0.0, -np.inf, 0.0])
    assert AccelerationLimit(10.0, 0.01).stateful and not RateLimit().stateful
    assert RateLimit([1.0, 2.0]).size == 2 and RateLimit(1.0).size is None
    assert Bounds(0.0, [1.0, 2.0, 3.0]).size == 3


def test_empty_box_names_the_gimbal():
    with pytest.raises(InfeasibleError, match=r"gimbal 1: lower bound 3 > upper bound 2 rad/s"):
        intersect(RateLimit(2.0).box(4), Bounds([0.0, 3.0, 0.0, 0.0], 4.0).box(4))
    with pytest.raises(InfeasibleError, match="gimbal 2"):
        Bounds([0.0, 0.0, 1.0], [1.0, 1.0, 0.5])
    with pytest.raises(ShapeError):
        intersect(RateLimit(2.0).box(4), RateLimit(2.0).box(3))


def test_limits_validate_at_construction():
    for bad in (0.0, -1.0, [2.0, 0.0], np.inf, np.nan, "fast"):
        with pytest.raises(ParameterError, match="rate_limit"):
            RateLimit(bad)
    with pytest.raises(ShapeError):
        RateLimit(np.ones((2, 2)))
    with pytest.raises(ParameterError, match="accel_limit"):
        AccelerationLimit(0.0, 0.01)
    with pytest.raises(ParameterError, match="dt"):
        AccelerationLimit(1.0, 0.0)
    with pytest.raises(NonFiniteError):
        Bounds(-np.inf, 1.0)
    with pytest.raises(ShapeError, match="bounds"):
        Bounds([0.0, 0.0], [1.0, 1.0, 1.0])
    with pytest.raises(ParameterError, match="hold"):
        Hold([-1])
    with pytest.raises(ParameterError, match="hold"):
        Hold(["a"])
    with pytest.raises(ParameterError, match="out of range"):
        Hold([4]).box(4)
    with pytest.raises(ShapeError, match=r"shape \(4,\)"):
        RateLimit([1.0, 2.0, 3.0]).box(4)


# -- the exact active set -------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(8))
def test_refine_from_any_guess_is_exact(seed):
    qp = random_qp(seed)
    exact = solve_exact(qp)
    rng = np.random.default_rng(100 + seed)
    for x0 in (np.zeros(4), rng.normal(size=4) * 3, exact + 1e-3 * rng.normal(size=4)):
        res = refine_active_set(qp.P, qp.q, qp.lb, qp.ub, x0)
        assert isinstance(res, ActiveSetResult) and res.converged
        np.testing.assert_allclose(res.x, exact, atol=1e-10)
        x, active, iterations, converged = res  # still a 4-tuple
        assert iterations >= 1 and converged
        np.testing.assert_array_equal(active, np.where(x <= qp.lb, -1.0, np.where(x >= qp.ub, 1.0, 0.0)))


def test_solve_exact_inputs():
    qp = random_qp(3)
    np.testing.assert_array_equal(solve_exact(qp), solve_exact(qp.to_qpsolvers()))
    # Unbounded variables (a held gimbal's box alone) are fine.
    free = BoxQP(qp.P, qp.q, *Hold([1]).box(4))
    x = solve_exact(free)
    assert x[1] == 0.0
    assert refine_active_set(free.P, free.q, free.lb, free.ub, np.zeros(4)).converged
    np.testing.assert_allclose(
        refine_active_set(free.P, free.q, free.lb, free.ub, np.zeros(4)).x, x, atol=1e-10
    )
    with pytest.raises(InfeasibleError):
        solve_exact(BoxQP(qp.P, qp.q, np.ones(4), np.zeros(4)))
    # A singular or indefinite P is a named error, not a LinAlgError.
    for P in (np.zeros((4, 4)), np.diag([1.0, 1.0, 1.0, 0.0]), np.diag([1.0, -1.0, 1.0, 1.0])):
        with pytest.raises(ParameterError, match="positive definite"):
            solve_exact(BoxQP(P, qp.q, qp.lb, qp.ub))
    with pytest.raises(ParameterError):
        solve_exact(BoxQP(np.triu(qp.P), qp.q, qp.lb, qp.ub))
    big = random_qp(4, n=10)
    np.testing.assert_allclose(
        solve_exact(big), refine_active_set(big.P, big.q, big.lb, big.ub, np.zeros(10), max_iter=1000).x
    )


def test_a_box_qp_takes_lists_and_refuses_nan_before_any_solve():
    qp = BoxQP([[2.0, 0.0], [0.0, 2.0]], [1.0, -1.0], [-1.0, -1.0], [1.0, 1.0])  # was an AttributeError
    assert qp.P.dtype == float and qp.n == 2
    np.testing.assert_allclose(solve_exact(qp), [-0.5, 0.5], rtol=1e-15)  # (LU round-off)
    np.testing.assert_allclose(
        refine_active_set([[2.0, 0.0], [0.0, 2.0]], [1.0, -1.0], [-1.0, -1.0], [1.0, 1.0], [0.0, 0.0]).x,
        [-0.5, 0.5],
        rtol=1e-15,
    )
    eye, ones = np.eye(2), np.ones(2)
    # A NaN in q gave the answer [-1, -1]; a NaN bound an InfeasibleError ("no feasible point")
    with pytest.raises(NonFiniteError, match="q must be finite"):
        BoxQP(eye, [np.nan, 1.0], -ones, ones)
    with pytest.raises(NonFiniteError, match=r"lb has NaN.*-inf / inf mean no bound"):
        BoxQP(eye, ones, [np.nan, 0.0], ones)
    with pytest.raises(NonFiniteError, match="P must be finite"):
        BoxQP([[np.inf, 0.0], [0.0, 1.0]], ones, -ones, ones)
    with pytest.raises(InputTypeError, match="q must be real numbers"):
        BoxQP(eye, ["a", "b"], -ones, ones)
    unbounded_below = BoxQP(eye, ones, [-np.inf, -np.inf], ones)
    np.testing.assert_allclose(solve_exact(unbounded_below), [-1.0, -1.0], rtol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"P": None}, InputTypeError, "P must be real numbers"),  # was "'float' object is not subscriptable"
        ({"q": []}, ShapeError, "BoxQP needs"),  # was an IndexError
        ({"lb": "x"}, InputTypeError, "lb must be real numbers"),  # was "could not convert string to float"
        ({"x0": None}, InputTypeError, "x0 must be real numbers"),
        ({"x0": [0.0]}, ShapeError, "x0 must be 3 finite numbers"),
        ({"x0": [0.0, np.nan, 0.0]}, NonFiniteError, "x0 must be 3 finite numbers"),
        ({"active": [2.0, 0.0, 0.0]}, ParameterError, "active must be 3 entries of -1"),
        ({"active": [1.0]}, ShapeError, "active must be 3 entries"),
        ({"max_iter": 0}, ParameterError, "max_iter must be an integer >= 1"),
        ({"max_iter": True}, ParameterError, "max_iter"),
    ],
)
def test_refine_active_set_checks_its_inputs(kwargs, error, match):
    args = {"P": np.eye(3), "q": np.ones(3), "lb": -np.ones(3), "ub": np.ones(3), "x0": np.zeros(3), **kwargs}
    with pytest.raises(error, match=match):
        refine_active_set(**args)


def test_refine_reports_a_singular_subproblem():
    P = np.diag([1.0, 1.0, 1.0, 0.0])
    res = refine_active_set(P, np.ones(4), -np.ones(4), np.ones(4), np.zeros(4))
    assert not res.converged and np.all(np.abs(res.x) <= 1.0)


# -- backends -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("solver", SOLVERS)
def test_backend_then_refinement_is_exact(solver):
    backend = make_backend(solver)
    assert backend.name == solver
    for seed in range(4):
        qp = random_qp(seed)
        res = backend.solve(qp.P, qp.q, qp.lb, qp.ub)
        assert isinstance(res, BackendResult) and res.success, res.status
        assert isinstance(res.status, str) and isinstance(res.iterations, int)
        x = refine_active_set(qp.P, qp.q, qp.lb, qp.ub, np.clip(res.x, qp.lb, qp.ub)).x
        np.testing.assert_allclose(x, solve_exact(qp), atol=1e-9)
        if backend.exact:
            np.testing.assert_allclose(res.x, solve_exact(qp), atol=1e-7)


def test_solver_table():
    table = solver_table()
    assert list(table) == available_solvers() and available_solvers()[0] == "osqp"
    for name in DIRECT:
        assert type(make_backend(name)) is DIRECT[name]
        if name in qpsolvers.available_solvers:
            via = make_backend(f"qpsolvers:{name}")
            assert isinstance(via, QpsolversBackend) and via.backend == name
            assert via.exact == DIRECT[name].exact
    others = [b for b in qpsolvers.available_solvers if b not in DIRECT]
    for name in others:
        assert isinstance(make_backend(name), QpsolversBackend)


def test_backend_names_and_settings_errors(monkeypatch):
    with pytest.raises(UnknownNameError, match="installed: osqp"):
        make_backend("no-such-solver")
    with pytest.raises(UnknownNameError, match=r"unknown QP solver 'oqsp' \(did you mean 'osqp'\?\)"):
        make_backend("oqsp")
    with pytest.raises(UnknownNameError):
        make_backend(3)  # type: ignore[arg-type]
    with pytest.raises(UnknownKeywordError, match=r"max_iters.*valid:.*max_iter"):
        make_backend("osqp", {"max_iters": 10})
    with pytest.raises(UnknownKeywordError, match="iter_limit"):
        make_backend("daqp", {"iter_limt": 10})
    with pytest.raises(UnknownKeywordError, match="none"):
        make_backend("quadprog", {"factorized": True})
    with pytest.raises(UnknownKeywordError, match="eps_abs"):
        make_backend("qpsolvers:osqp", {"eps_absolute": 1e-3})
    # A qpsolvers backend that is not installed here is "unavailable", not "unknown".
    monkeypatch.setattr(
        qpsolvers, "available_solvers", [s for s in qpsolvers.available_solvers if s != "piqp"]
    )
    with pytest.raises(SolverUnavailableError, match="piqp"):
        make_backend("piqp")


def test_backend_status_mapping():
    qp = random_qp(1)
    res = make_backend("daqp", {"iter_limit": 1}).solve(qp.P, qp.q, qp.lb, qp.ub)
    assert not res.success and res.status == "iteration limit"
    res = make_backend("osqp", {"max_iter": 1}).solve(qp.P, qp.q, qp.lb, qp.ub)
    assert not res.success and res.status == "maximum iterations reached"
    res = make_backend("quadprog")._solve(qp.P, qp.q, np.ones(4), np.zeros(4))  # the solver's own failure
    assert not res.success and res.x is None and "failed" in res.status
    with pytest.raises(InfeasibleError, match="lb > ub at index 0"):  # the checked call refuses it first
        make_backend("quadprog").solve(qp.P, qp.q, np.ones(4), np.zeros(4))
    backend = make_backend("osqp")
    assert (
        backend.settings["eps_abs"] == 1e-8
        and make_backend("osqp", {"eps_abs": 1e-6}).settings["eps_abs"] == 1e-6
    )


def test_osqp_binding_pin():
    # The OSQP backend calls the 1.x binding object OSQP._solver directly; pin that it exists,
    # has the interface used, and gives what the public OSQP.solve() gives.
    backend = make_backend("osqp")
    qp = random_qp(2)
    res = backend.solve(qp.P, qp.q, qp.lb, qp.ub)
    ws = backend._ws
    core = getattr(ws, osqp_backend._BINDING)
    assert backend._core is core
    for method in ("update_data_mat", "update_data_vec", "solve"):
        assert callable(getattr(core, method))
    assert hasattr(core.info, "status_val") and hasattr(core.info, "iter") and hasattr(core.solution, "x")
    public = ws.solve(raise_error=True)
    np.testing.assert_allclose(res.x, public.x, atol=1e-10)
    assert res.status == public.info.status == "solved" and res.success


def test_osqp_without_binding_uses_public_solve(monkeypatch):
    qp = random_qp(2)
    expected = make_backend("osqp").solve(qp.P, qp.q, qp.lb, qp.ub)
    monkeypatch.setattr(osqp_backend, "_BINDING", "_no_such_binding")
    backend = make_backend("osqp")
    res = backend.solve(qp.P, qp.q, qp.lb, qp.ub)
    assert backend._core is None
    np.testing.assert_allclose(res.x, expected.x, atol=1e-12)
    assert res.status == expected.status and res.iterations == expected.iterations and res.success
    res = make_backend("osqp", {"max_iter": 1}).solve(qp.P, qp.q, qp.lb, qp.ub)
    assert not res.success


def test_osqp_workspace_is_set_up_once(monkeypatch):
    import osqp

    setups = []
    original = osqp.OSQP.setup

    def counting(self, *args, **kwargs):
        setups.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(osqp.OSQP, "setup", counting)
    backend = make_backend("osqp")
    for seed in range(5):
        qp = random_qp(seed)
        backend.solve(qp.P, qp.q, qp.lb, qp.ub)
    assert setups == [1]
    backend.reset()
    backend.solve(qp.P, qp.q, qp.lb, qp.ub)
    assert setups == [1, 1]
