"""Bounded control steps (issue 15) and exact answers at any scale (issues 14.6, 16.3) for the QP laws.

The hard states run in a subprocess with a timeout: a backend that hangs or kills the process
(a C-level floating point exception cannot be caught in Python) fails the test instead of
stalling the suite. No test measures time: the timeout only detects a hang.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

import qpsteer
from qpsteer import laws
from qpsteer.laws.qp import DEFAULT_STEP_BUDGET, ZERO_WIDTH_BOX, QPSteering
from qpsteer.laws.qp.solve import FLIGHT_STEP_BUDGET, STEP_BUDGET_ENV, step_budget_from_environment
from qpsteer.qp import available_solvers, solve_exact
from qpsteer.qp.backends import UNSAFE_FOR_FLIGHT, BackendResult
from qpsteer.qp.tolerances import HDOT_ZERO, ZERO_WIDTH

ARRAY = qpsteer.pyramid()
SOLVERS = available_solvers()
EXACT = [s for s in ("daqp", "quadprog", "qpsolvers:daqp", "qpsolvers:quadprog") if s in SOLVERS]

#: The issue's states and the reliability campaign's worst cases: (law name, law parameters, theta, hdot).
HARD_STATES: list[tuple[str, dict, list[float], list[float]]] = [
    # Issue 15: HiGHS did not return in 120 s.
    ("qp-sr+null", {"rate_limit": 0.001, "k0": 0.0, "k_max": 0.382, "m_cr": 1.0,
                    "weights": [0.178, 0.122, 0.095]},
     [2 * np.pi, np.pi, 2 * np.pi, np.pi], [0.229, 0.0, 0.0]),
    # Issue 15: gimbal angles of order 1e5 rad, a request of order 1e-200 N m.
    ("qp-sr+null", {"rate_limit": 0.001}, [1.3e5, -2.2e5, 0.7e5, 3.1e5], [1e-200, -3e-200, 2e-200]),
    ("qp-sr", {"rate_limit": 0.001}, [1.3e5, -2.2e5, 0.7e5, 3.1e5], [5e-320, 0.0, -5e-320]),
    # Huge and tiny magnitudes (issue 14.6).
    ("qp-sr", {}, [0.1, 0.7, -0.4, 0.2], [1e300, -1e300, 1e299]),
    ("qp-sr+null", {}, [0.1, 0.7, -0.4, 0.2], [1.7e308, 0.0, -1.7e308]),
    ("qp-sr", {"rate_limit": 1e-300}, [0.1, 0.7, -0.4, 0.2], [1.0, 0.5, 0.0]),
    ("qp-sr", {"rate_limit": 1e-12}, [-2.7283, -2.7075, 2.9951, 0.9142], [-1.2333, -0.9583, 1.6]),
    ("qp-sr+null", {"rate_limit": 1e-12}, [0.0, 0.0, 0.0, 0.0], [1e12, 0.0, 0.0]),
    # Zero-width and near-empty boxes.
    ("qp-sr", {"bounds": (0.5, 0.5)}, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5]),
    ("qp-sr", {"bounds": (0.0, 1e-280)}, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5]),
    ("qp-sr+null", {"hold": [0, 1, 2, 3]}, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5]),
    ("qp-sr+null", {"hold": [1, 3]}, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5]),
    ("qp-sr", {"bounds": ([-1.0, -1e-200, -1.0, -1.0], [1.0, 1e-200, 1.0, 1.0])}, [0.3, -0.2, 1.1, 2.0],
     [2.0, 2.0, -1.0]),
    # Exactly singular states (the elliptic singularity along X) with the request along and across it.
    ("qp-sr+null", {"k0": 0.0, "k_max": 1e-12}, [np.pi / 2, 0.0, -np.pi / 2, 0.0], [1.0, 0.0, 0.0]),
    ("qp-sr", {"k0": 0.0, "k_max": 1e-12, "rate_limit": 1e-9}, [np.pi / 2, 0.0, -np.pi / 2, 0.0],
     [0.0, 1e9, 0.0]),
]  # fmt: skip


def _random_extremes(count: int) -> list[tuple[str, dict, list[float], list[float]]]:
    rng = np.random.default_rng(15)
    out = []
    for i in range(count):
        theta = rng.uniform(-1e4, 1e4, 4) if i % 2 else rng.uniform(-np.pi, np.pi, 4)
        hdot = rng.normal(size=3) * 10.0 ** rng.integers(-300, 300)
        limit = 10.0 ** rng.integers(-13, 3)
        params = {"rate_limit": limit, "k0": float(rng.uniform(0, 0.2)), "k_max": 0.3}
        if i % 3 == 0:
            params["weights"] = rng.uniform(0.05, 2.0, 3).tolist()
        out.append(("qp-sr+null" if i % 2 else "qp-sr", params, theta.tolist(), hdot.tolist()))
    return out


_RUNNER = r"""
import json, sys, warnings
import numpy as np
import qpsteer
from qpsteer import laws
warnings.simplefilter("ignore")
array = qpsteer.pyramid()
cases = json.loads(sys.stdin.read())
for solver in sys.argv[1:]:
    for i, (name, params, theta, hdot) in enumerate(cases):
        law = laws.get(name, solver=solver, **params)
        step = law.rates(array, np.array(theta), np.array(hdot))
        lb, ub = law._box(4)[:2]
        row = {
            "solver": solver, "case": i, "fallback": bool(step.fallback), "status": step.status,
            "finite": bool(np.all(np.isfinite(step.theta_dot)) and np.all(np.isfinite(step.torque_error))),
            "in_box": bool(np.all(step.theta_dot >= lb) and np.all(step.theta_dot <= ub)),
        }
        print(json.dumps(row), flush=True)
"""


def _as_json(cases):
    def plain(v):
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        return v

    return json.dumps([[n, {k: plain(v) for k, v in p.items()}, t, h] for n, p, t, h in cases])


def _run(solvers: list[str], cases) -> list[dict]:
    try:
        out = subprocess.run(
            [sys.executable, "-c", _RUNNER, *solvers],
            input=_as_json(cases), capture_output=True, text=True, timeout=240,
        )  # fmt: skip
    except subprocess.TimeoutExpired as exc:
        done = (exc.stdout or b"").decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        last = done.strip().splitlines()[-1:] or ["(nothing)"]
        pytest.fail(f"a step did not return (hang) after: {last[0]}")
    assert out.returncode == 0, f"the process died (rc {out.returncode}): {out.stderr[-2000:]}"
    return [json.loads(line) for line in out.stdout.splitlines()]


def test_hard_states_return_finite_in_box_rates_on_every_backend():
    cases = HARD_STATES + _random_extremes(12)
    rows = _run(SOLVERS, cases)
    assert len(rows) == len(SOLVERS) * len(cases)
    bad = [r for r in rows if not (r["finite"] and r["in_box"])]
    assert bad == [], bad[:5]
    # Guarded states are not the backends' business at all: one answer, no solver call.
    for r in rows:
        if r["case"] in (5, 8, 9, 10):
            assert r["status"] == ZERO_WIDTH_BOX and not r["fallback"], r
    # The issue's HiGHS state is solved (not a fallback) by every backend once scaled.
    first = [r for r in rows if r["case"] == 0]
    assert all(not r["fallback"] for r in first), first


def test_step_budget_is_a_documented_law_parameter():
    assert FLIGHT_STEP_BUDGET == 0.01
    assert "step_budget" in (QPSteering.__doc__ or "")
    law = QPSteering(step_budget=FLIGHT_STEP_BUDGET)
    assert law.step_budget == 0.01
    assert law._backend.settings["time_limit"] == 0.01  # osqp's time limit
    tight = QPSteering(step_budget=0.002, solver="highs")
    assert tight._backend.settings["time_limit"] == 0.002
    assert tight._backend.settings["qp_iteration_limit"] > 0
    # Explicit settings win over the budget.
    assert QPSteering(step_budget=0.002, time_limit=0.5)._backend.settings["time_limit"] == 0.5


@pytest.mark.parametrize("solver", SOLVERS)
def test_no_budget_is_no_time_limit_but_an_iteration_limit(solver):
    """step_budget=None: no wall-clock limit anywhere, and every solve still bounded by iterations."""
    law = QPSteering(step_budget=None, solver=solver)
    assert law.step_budget is None
    settings = law._backend.settings if hasattr(law._backend, "settings") else {}
    assert "time_limit" not in settings, settings
    timed = QPSteering(step_budget=0.01, solver=solver)
    timed_settings = timed._backend.settings if hasattr(timed._backend, "settings") else {}
    iteration_caps = {k: v for k, v in timed_settings.items() if "iter" in k}
    assert {k: settings.get(k) for k in iteration_caps} == iteration_caps  # the same caps


def test_the_default_budget_is_10_ms_unless_the_environment_says_otherwise():
    assert step_budget_from_environment("") == FLIGHT_STEP_BUDGET == 0.01
    assert step_budget_from_environment("none") is None
    assert step_budget_from_environment(" OFF ") is None
    assert step_budget_from_environment("0.25") == 0.25
    for bad in ("ten", "0", "-1", "nan", "inf"):
        with pytest.warns(RuntimeWarning, match="QPSTEER_STEP_BUDGET.*positive number of seconds"):
            assert step_budget_from_environment(bad) == FLIGHT_STEP_BUDGET
    # A fresh process without the variable (this suite sets it to "none") gets the flight default.
    env = {k: v for k, v in os.environ.items() if k != STEP_BUDGET_ENV}
    code = "from qpsteer.laws.qp import QPSteering; law = QPSteering(); "
    code += "print(law.step_budget, law._backend.settings['time_limit'])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["0.01", "0.01"]
    assert os.environ[STEP_BUDGET_ENV] == "none" and DEFAULT_STEP_BUDGET is None  # this suite's


class _FakeClock:
    """A clock that advances ``tick`` seconds per reading: the law's time, set by the test."""

    def __init__(self, tick: float) -> None:
        self.now, self.tick = 0.0, tick

    def __call__(self) -> float:
        self.now += self.tick
        return self.now


def _warm_start_fails(law: QPSteering) -> list[bool]:
    """Make every warm-started call of the law's backend fail (an iteration limit); cold ones solve."""
    backend, solve = law._backend, law._backend._solve
    state = {"cold": True}
    calls: list[bool] = []

    def hurt(P, q, lb, ub, x0=None):
        warm = not state["cold"]
        calls.append(warm)
        state["cold"] = False
        return BackendResult(None, "iteration limit", 10, False) if warm else solve(P, q, lb, ub, x0)

    def reset():
        state["cold"] = True
        type(backend).reset(backend)

    backend._solve, backend.reset = hurt, reset  # type: ignore[method-assign]
    return calls


@pytest.mark.parametrize(("tick", "retried"), [(0.001, True), (0.006, False)])
def test_the_cold_retry_needs_half_the_budget_left(tick, retried):
    """The warm call took `tick` s of a 10 ms budget (a clock the test sets): retry cold, or fall back."""
    law = laws.get("qp-sr+null", rate_limit=1.0, step_budget=0.01)
    calls = _warm_start_fails(law)
    law.clock = _FakeClock(tick)
    theta, hdot = np.array([0.1, 0.7, -0.4, 0.2]), np.array([3.0, -1.0, 0.5])
    law.rates(ARRAY, theta, hdot)  # cold: solved; the workspace is now warm
    step = law.rates(ARRAY, theta + 0.01, hdot)
    assert calls[:2] == [False, True]
    if retried:
        assert not step.fallback and "cold retry" in step.status
        exact = solve_exact(law.box_qp(ARRAY, theta + 0.01, hdot))
        np.testing.assert_allclose(step.theta_dot, exact, rtol=0.0, atol=1e-9)
    else:
        assert step.fallback and "no time left for a cold retry" in step.status
    assert np.all(np.abs(step.theta_dot) <= 1.0) and np.all(np.isfinite(step.theta_dot))


def test_without_a_budget_the_cold_retry_always_runs():
    law = laws.get("qp-sr+null", rate_limit=1.0, step_budget=None)
    _warm_start_fails(law)
    law.clock = _FakeClock(1e9)  # however long the warm call took
    theta, hdot = np.array([0.1, 0.7, -0.4, 0.2]), np.array([3.0, -1.0, 0.5])
    law.rates(ARRAY, theta, hdot)
    step = law.rates(ARRAY, theta + 0.01, hdot)
    assert not step.fallback and "cold retry" in step.status


def test_hitting_the_budget_falls_back_inside_the_box():
    # An iteration limit of one is a budget no solve meets: the step falls back, flagged, in the box.
    for solver, settings in (("osqp", {"max_iter": 1}), ("highs", {"qp_iteration_limit": 1})):
        if solver not in SOLVERS:
            continue
        law = laws.get("qp-sr+null", solver=solver, rate_limit=1.0, **settings)
        step = law.rates(ARRAY, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5])
        assert step.fallback and np.all(np.abs(step.theta_dot) <= 1.0) and np.all(np.isfinite(step.theta_dot))


def test_unsafe_backends_documented_and_not_default():
    assert "highs" in UNSAFE_FOR_FLIGHT
    assert QPSteering().solver not in UNSAFE_FOR_FLIGHT
    assert "UNSAFE_FOR_FLIGHT" in (available_solvers.__doc__ or "")


# -- exact answers at any scale (16.3, 14.6) ----------------------------------------------------------------

ISSUE_THETA = np.array([-2.7283, -2.7075, 2.9951, 0.9142])
ISSUE_HDOT = np.array([-1.2333, -0.9583, 1.6])


@pytest.mark.parametrize("solver", EXACT)
@pytest.mark.parametrize(
    ("limit", "scale"),
    [(1e-12, 1.0), (1e-12, 1e-3), (1.0, 1e9), (1.0, 1e12), (1.0, 1e15), (1.0, 1e20), (1e-6, 1e14)],
)
def test_exact_backends_equal_solve_exact_at_extreme_scaling(solver, limit, scale):
    law = laws.get("qp-sr", solver=solver, rate_limit=limit)
    hdot = ISSUE_HDOT * scale
    step = law.rates(ARRAY, ISSUE_THETA, hdot)
    exact = solve_exact(law.box_qp(ARRAY, ISSUE_THETA, hdot))
    assert not step.fallback, step.status
    np.testing.assert_allclose(step.theta_dot, exact, rtol=0.0, atol=1e-9 * limit)
    assert np.all(np.abs(step.theta_dot) <= limit)


@pytest.mark.parametrize("solver", EXACT)
def test_exact_backends_on_random_states_at_a_tiny_limit(solver):
    # The issue: daqp was wrong on 95 % of random states at rate_limit = 1e-12, and said "solved".
    rng = np.random.default_rng(163)
    law = laws.get("qp-sr", solver=solver, rate_limit=1e-12)
    for _ in range(40):
        theta, hdot = rng.uniform(-np.pi, np.pi, 4), rng.normal(size=3)
        step = law.rates(ARRAY, theta, hdot)
        exact = solve_exact(law.box_qp(ARRAY, theta, hdot))
        np.testing.assert_allclose(step.theta_dot, exact, rtol=0.0, atol=1e-21)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("magnitude", [1e-300, 1e-150, 1e150, 1e300])
def test_absurd_magnitudes_give_finite_in_box_rates_and_torque_error(solver, magnitude):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        law = laws.get("qp-sr+null", solver=solver)
        theta = np.array([0.1, 0.7, -0.4, 0.2])
        hdot = np.array([1.0, -0.5, 0.25]) * magnitude
        step = law.rates(ARRAY, theta, hdot)
    assert np.all(np.isfinite(step.theta_dot)) and np.all(np.abs(step.theta_dot) <= 2.0)
    assert np.all(np.isfinite(step.torque_error))
    # The torque error means what it says: the request minus what the rates deliver.
    delivered = ARRAY.jacobian(theta) @ step.theta_dot
    np.testing.assert_allclose(step.torque_error, hdot - delivered, rtol=1e-12, atol=1e-14)
    if magnitude >= 1e150:  # the request dwarfs the box: the rates are at the corner it points to
        assert not step.fallback and step.bound_active
        exact = solve_exact(law.box_qp(ARRAY, theta, hdot))
        np.testing.assert_allclose(step.theta_dot, exact, rtol=0.0, atol=1e-9)
    if magnitude < HDOT_ZERO:  # zero to the array: the same rates as no request at all
        np.testing.assert_allclose(
            step.theta_dot, law.rates(ARRAY, theta, [0.0, 0.0, 0.0]).theta_dot, atol=1e-15
        )


def test_zero_width_box_short_circuits_the_backend():
    law = laws.get("qp-sr", bounds=(0.5, 0.5))
    calls = []
    solve = law._backend._solve
    law._backend._solve = lambda *a: calls.append(1) or solve(*a)  # type: ignore[method-assign]
    step = law.rates(ARRAY, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5])
    assert calls == [] and step.status == ZERO_WIDTH_BOX and not step.fallback
    np.testing.assert_array_equal(step.theta_dot, np.full(4, 0.5))
    narrow = laws.get("qp-sr", rate_limit=ZERO_WIDTH / 2)
    step = narrow.rates(ARRAY, [0.1, 0.7, -0.4, 0.2], [3.0, -1.0, 0.5])
    assert step.status == ZERO_WIDTH_BOX and np.all(step.theta_dot == 0.0)


@pytest.mark.parametrize("seed", range(6))
def test_scaling_keeps_the_minimiser(seed):
    from qpsteer.qp import BoxQP
    from qpsteer.qp.scaling import scale_qp, unscale

    rng = np.random.default_rng(seed)
    M = rng.normal(size=(4, 4))
    P = M @ M.T + 0.1 * np.eye(4)
    q1, q0 = rng.normal(size=4), rng.normal(size=4) * 0.1
    t = float(2.0 ** rng.integers(-20, 20))
    center = rng.normal(size=4) * 0.5
    half = rng.uniform(0.1, 2.0, 4) * 10.0 ** rng.integers(-6, 3)
    lb, ub = center - half, center + half
    if seed % 2:
        lb[1] = ub[1] = 0.3  # a fixed gimbal
    sq = scale_qp(P.tolist(), q1.tolist(), t, q0.tolist(), lb.tolist(), ub.tolist())
    assert np.max(np.abs(sq.P)) <= 1.0 + 1e-15 and np.max(np.abs(sq.q)) <= 2.0 + 1e-15
    f = len(sq.free)
    y = solve_exact(BoxQP(sq.P, sq.q, -np.ones(f), np.ones(f)))
    x = np.array(unscale(sq, y.tolist()))
    exact = solve_exact(BoxQP(P, t * q1 + q0, lb, ub))
    np.testing.assert_allclose(x, exact, rtol=0.0, atol=1e-9 * float(np.max(half)))
