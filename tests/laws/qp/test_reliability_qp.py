"""Reliability of the QP laws and backends: threads, copies, silence, warm starts, sizes, settings, answers.

Issues 14 (items 1, 2, 7), 16 (items 4, 6, 8, 10: the QP parts). Each test fails on the code before
the fix: the message of each says what it guards.
"""

from __future__ import annotations

import copy
import itertools
import pickle
import subprocess
import sys
import threading
import warnings

import numpy as np
import pytest
from conftest import six_cmg_array

import qpsteer
from qpsteer import laws
from qpsteer.errors import ParameterError, QpsteerError
from qpsteer.laws.qp import QPSteering, make_qp_sr, make_qp_sr_null
from qpsteer.qp import BoxQP, available_solvers, make_backend, solve_exact
from qpsteer.qp.backends import BackendResult

ARRAY = qpsteer.pyramid()
SOLVERS = available_solvers()
BOX_TOL = 1e-12


@pytest.fixture(autouse=True)
def _quiet_backends():
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=UserWarning, module="qpsolvers")
        warnings.filterwarnings("ignore", message=".*Converted matrix.*")
        yield


def _states(seed: int, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [
        (rng.uniform(-np.pi, np.pi, 4), rng.normal(size=3) * rng.choice([0.5, 3.0])) for _ in range(count)
    ]


# -- 14.1: threads ----------------------------------------------------------------------------------------

#: A generous step budget: a time limit hit because another thread held the CPU falls back (by
#: design), which would make the comparison a test of the machine's load, not of thread safety.
_BUDGET = 5.0


@pytest.mark.slow
@pytest.mark.parametrize("solver", SOLVERS)
def test_threads_give_the_single_threaded_rates(solver):
    states = _states(14, 60)
    fresh = [QPSteering(null=laws.NondirectionalNull(), solver=solver, step_budget=_BUDGET) for _ in states]
    reference = [law.rates(ARRAY, th, hd) for law, (th, hd) in zip(fresh, states)]
    # Only states a cold, fresh instance solves: there every warm or cold success is the exact optimum.
    keep = [i for i, s in enumerate(reference) if not s.fallback]
    assert len(keep) >= 0.8 * len(states)
    errors: list[str] = []

    def run(law: QPSteering, order: list[int]) -> None:
        try:
            for _ in range(2):
                for i in order:
                    got = law.rates(ARRAY, *states[i]).theta_dot
                    if not np.allclose(got, reference[i].theta_dot, rtol=0.0, atol=1e-9):
                        errors.append(f"state {i}: {got} != {reference[i].theta_dot}")
        except Exception as exc:  # an AttributeError from a half-built workspace, for instance
            errors.append(f"{type(exc).__name__}: {exc}")

    shared = QPSteering(null=laws.NondirectionalNull(), solver=solver, step_budget=_BUDGET)
    threads = [threading.Thread(target=run, args=(shared, order)) for order in (keep, keep[::-1])]
    threads += [
        threading.Thread(target=run, args=(QPSteering(null=laws.NondirectionalNull(), solver=solver,
                                                      step_budget=_BUDGET), keep))
        for _ in range(4)
    ]  # fmt: skip
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads), "a thread hung"
    assert errors == [], errors[:3]


# -- 14.2: pickling and deepcopy --------------------------------------------------------------------------


def _law_cases() -> list[tuple[str, dict]]:
    cases: list[tuple[str, dict]] = []
    for name in laws.available():
        if name in ("qp-sr", "qp-sr+null"):
            cases += [(name, {"solver": s}) for s in SOLVERS]
        else:
            cases.append((name, {}))
    return cases


@pytest.mark.parametrize(
    ("name", "params"), _law_cases(), ids=lambda v: str(v.get("solver", "")) if isinstance(v, dict) else v
)
def test_every_law_pickles_and_deep_copies(name, params):
    law = laws.get(name, **params)
    theta, hdot = np.array([0.1, 0.7, -0.4, 0.2]), np.array([3.0, -1.0, 0.5])
    law.rates(ARRAY, theta, hdot)  # the original has a workspace (and module references) now
    expected = laws.get(name, **params).rates(ARRAY, theta, hdot).theta_dot
    for copied in (pickle.loads(pickle.dumps(law)), copy.deepcopy(law)):
        assert type(copied) is type(law) and repr(copied) == repr(law)
        got = copied.rates(ARRAY, theta, hdot)
        assert not got.fallback, got.status
        # Equal to a fresh instance's rates (a copied workspace is rebuilt cold; the answer is exact).
        np.testing.assert_allclose(got.theta_dot, expected, rtol=0.0, atol=1e-9)
    if law.stateful:  # its next step starts from its state (qp-mpc's plan): reset, it is a fresh law
        law.reset()
    np.testing.assert_allclose(law.rates(ARRAY, theta, hdot).theta_dot, expected, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("solver", SOLVERS)
def test_every_backend_pickles_and_rebuilds_its_workspace(solver):
    qp = make_qp_sr(rate_limit=1.0).box_qp(ARRAY, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5])
    backend = make_backend(solver)
    first = backend.solve(qp.P, qp.q, qp.lb, qp.ub)
    for copied in (pickle.loads(pickle.dumps(backend)), copy.deepcopy(backend)):
        again = copied.solve(qp.P, qp.q, qp.lb, qp.ub)
        assert again.success == first.success
        np.testing.assert_allclose(again.x, first.x, rtol=0.0, atol=1e-6)


# -- 14.7: silence -----------------------------------------------------------------------------------------

_QUIET = """
import numpy as np, qpsteer, warnings
warnings.simplefilter("ignore")
from qpsteer import laws
from qpsteer.qp import available_solvers
for solver in available_solvers():
    law = laws.get("qp-sr+null", solver=solver, rate_limit=0.5)
    for th in ([0.1, 0.7, -0.4, 0.2], [1.0, 2.0, 3.0, -1.0]):
        step = law.rates(qpsteer.pyramid(), th, [3.0, -1.0, 0.5])
        assert not step.fallback, (solver, step.status)
"""


def test_backends_print_nothing_at_the_c_level():
    # A fresh interpreter (HiGHS prints its banner from C++, once per process, not via sys.stdout),
    # every installed backend in it; the C-level stdout and stderr must stay empty.
    out = subprocess.run([sys.executable, "-c", _QUIET], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "", out.stdout
    assert out.stderr == "", out.stderr


# -- 16.4: a warm start that hurts is dropped ----------------------------------------------------------------


# The warm-started backends among the installed ones (the test extra installs both).
@pytest.mark.parametrize("solver", [s for s in ("osqp", "proxqp") if s in SOLVERS])
def test_failed_warm_start_is_retried_cold(solver):
    law = make_qp_sr_null(rate_limit=1.0, solver=solver)
    backend = law._backend
    solve = backend._solve
    calls: list[bool] = []
    cold = {"yes": True}

    def hurt_by_warm_start(P, q, lb, ub, x0=None):
        # The solver's warm start (its own workspace, or x0) hurts: it reaches its iteration limit.
        warm = x0 is not None or not cold["yes"]
        calls.append(warm)
        cold["yes"] = False
        if warm:
            return BackendResult(None, "maximum iterations reached", 10000, False)
        return solve(P, q, lb, ub, x0)

    def reset():
        cold["yes"] = True
        type(backend).reset(backend)

    backend._solve, backend.reset = hurt_by_warm_start, reset  # type: ignore[method-assign]
    for th, hd in _states(16, 40):
        step = law.rates(ARRAY, th, 3.0 * hd)
        ref = make_qp_sr_null(rate_limit=1.0, solver=solver).rates(ARRAY, th, 3.0 * hd)
        np.testing.assert_allclose(step.theta_dot, ref.theta_dot, rtol=0.0, atol=1e-9)
        assert step.fallback == ref.fallback
    assert any(calls), "the warm start was never used"


def test_random_history_gives_the_fresh_instance_rates():
    # The history: random states with seed 1; the default law must not depend on it.
    rng = np.random.default_rng(1)
    law = laws.get("qp-sr+null")
    for _ in range(900):
        th, hd = rng.uniform(-np.pi, np.pi, 4), rng.normal(size=3)
        step = law.rates(ARRAY, th, hd)
        ref = laws.get("qp-sr+null").rates(ARRAY, th, hd)
        assert step.fallback == ref.fallback
        np.testing.assert_allclose(step.theta_dot, ref.theta_dot, rtol=0.0, atol=1e-9)


# -- 16.6: a stateful law on two arrays ---------------------------------------------------------------------


@pytest.mark.parametrize("solver", [s for s in ("osqp", "daqp", "proxqp") if s in SOLVERS])
def test_accel_limited_law_on_two_array_sizes(solver):
    six = six_cmg_array()
    law = make_qp_sr(accel_limit=20.0, dt=0.01, solver=solver)
    for array in (ARRAY, six, ARRAY, six):
        theta = np.linspace(0.1, 0.9, array.n)
        steps = [law.rates(array, theta, [1.0, -0.5, 0.3]) for _ in range(5)]
        for a, b in itertools.pairwise(steps):  # the limit holds within one array's run
            assert np.max(np.abs(b.theta_dot - a.theta_dot)) <= 20.0 * 0.01 + 1e-12
        for s in steps:
            assert s.theta_dot.shape == (array.n,) and np.all(np.isfinite(s.theta_dot))
            assert np.all(np.abs(s.theta_dot) <= 2.0 + BOX_TOL)
            assert not s.fallback, s.status


# -- 16.10: solver settings ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "settings",
    [{"eps_abs": -1}, {"eps_rel": float("nan")}, {"rho": 0}, {"max_iter": 0}, {"max_iter": "ten"},
     {"max_iter": 2.5}, {"max_iter": True}, {"alpha": 2.0}, {"time_limit": -1.0}],
    ids=str,
)  # fmt: skip
@pytest.mark.parametrize("solver", ["osqp", "qpsolvers:osqp"])
def test_invalid_solver_settings_rejected_when_built(solver, settings):
    with pytest.raises(ParameterError, match=next(iter(settings))):
        laws.get("qp-sr", solver=solver, **settings)


def test_invalid_settings_of_other_backends_rejected():
    with pytest.raises(ParameterError, match="iter_limit"):
        laws.get("qp-sr", solver="daqp", iter_limit=0)
    with pytest.raises(ParameterError, match="max_iter"):
        laws.get("qp-sr", solver="proxqp", max_iter=-3)
    with pytest.raises(ParameterError, match="step_budget"):
        laws.get("qp-sr", step_budget=0.0)
    with pytest.raises(ParameterError, match="refine"):
        laws.get("qp-sr", refine="yes")


def test_qpsolvers_osqp_warns_nothing_per_step():
    law = laws.get("qp-sr", solver="qpsolvers:osqp")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for th, hd in _states(10, 5):
            assert not law.rates(ARRAY, th, 3.0 * hd).fallback


# -- 16.8: named errors and odd solver answers ------------------------------------------------------------


def test_bad_bounds_named_error():
    with pytest.raises(ParameterError):
        laws.get("qp-sr", bounds=("a", 1))
    with pytest.raises(ParameterError):
        laws.get("qp-sr", bounds=(1,))


@pytest.mark.parametrize("eps", [1e-17, 1e-15, 1e-12])
def test_solve_exact_on_ill_conditioned_p(eps):
    u = np.array([1.0, 1.0, 0.0, 0.0]) / np.sqrt(2.0)
    P = np.eye(4) * eps + np.outer(u, u)
    q = np.array([1.0, -1.0, 0.5, 0.0])
    qp = BoxQP(P, q, -np.ones(4), np.ones(4))
    try:
        x = solve_exact(qp)
    except QpsteerError:
        return  # a named error is allowed
    assert np.all(np.isfinite(x)) and np.all(np.abs(x) <= 1.0)
    g = P @ x + q  # KKT, to the conditioning of P
    for xi, gi in zip(x, g):
        if -1.0 < xi < 1.0:
            assert abs(gi) <= 1e-6
        elif xi == 1.0:
            assert gi <= 1e-9
        else:
            assert gi >= -1e-9


def test_solve_exact_never_raises_linalg_error(monkeypatch):
    qp = make_qp_sr(rate_limit=1.0).box_qp(ARRAY, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5])

    def singular(*args, **kwargs):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(np.linalg, "solve", singular)
    with pytest.raises(ParameterError, match="solve_exact"):
        solve_exact(qp)


@pytest.mark.parametrize(
    ("answer", "usable"),
    [
        (lambda x: x.reshape(-1, 1), True),
        (lambda x: x.reshape(1, -1), True),
        (lambda x: x.astype(object), False),
        (lambda x: x.astype(complex), False),
        (lambda x: x.tolist(), True),
        (lambda x: np.array(["1"] * x.size), False),
        (lambda x: x[:2], False),
        (lambda x: np.concatenate([x, x]).reshape(2, -1), False),
        (lambda x: object(), False),
    ],
    ids=["n1", "1n", "object", "complex", "list", "str", "short", "2n", "opaque"],
)
def test_odd_solver_answers_are_reshaped_or_fall_back(answer, usable):
    law = make_qp_sr(rate_limit=1.0, solver="daqp")
    solve = law._backend._solve

    def odd(P, q, lb, ub, x0=None):
        res = solve(P, q, lb, ub)
        return BackendResult(answer(np.asarray(res.x)), res.status, res.iterations, res.success)

    law._backend._solve = odd  # type: ignore[method-assign]
    theta, hdot = np.array([0.1, 0.7, -0.4, 0.2]), np.array([3.0, -1.0, 0.5])
    step = law.rates(ARRAY, theta, hdot)
    assert np.all(np.isfinite(step.theta_dot)) and np.all(np.abs(step.theta_dot) <= 1.0)
    assert step.fallback == (not usable), step.status
    if usable:
        exact = solve_exact(law.box_qp(ARRAY, theta, hdot))
        np.testing.assert_allclose(step.theta_dot, exact, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("locked", [[1.5], [1.0], [True], ["1"], "1", [-1]])
def test_locked_takes_integer_indices_only(locked):
    # 16.9: int(1.5) used to lock gimbal 1 silently.
    with pytest.raises(ParameterError, match="locked"):
        laws.get("qp-sr", locked=locked)
    assert laws.get("qp-sr", locked=[0, np.int64(2)]).params()["locked"] == [0, 2]
