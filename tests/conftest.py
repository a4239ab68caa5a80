import math
import os
import time
from pathlib import Path
from typing import Any

# No test may depend on the machine's load: the QP laws the suite builds without a step_budget get
# no wall-clock limit (their solves stay bounded by iteration limits), here and in every process
# the suite starts (CLI runs, notebooks, sweep workers inherit the variable). The budget's own
# tests (tests/laws/qp/test_step_budget.py) set step_budget and the solver limits explicitly.
os.environ["QPSTEER_STEP_BUDGET"] = "none"

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

import qpsteer
from qpsteer.errors import SolverUnavailableError
from qpsteer.laws.pseudoinverse import PseudoInverse

BETA = math.radians(54.73)
#: The repository: problems/, examples/, docs/ and the README are found from here.
ROOT = Path(__file__).resolve().parent.parent

#: A sweep of 24 cases that runs in a second: 2 laws x 12 directions from zero angles (tests/sweep).
TINY_SWEEP = """
name = "tiny"
torque = 1.0
t_end = 1.0
dt = 0.01
[array]
type = "pyramid"
[directions]
kind = "fibonacci"
count = 10
extra = [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]
[initial]
kind = "zero"
[laws.mp]
[laws."sr+null"]
"""

#: The arrays the batched laws are checked on (tests/laws, tests/native).
ARRAYS = {
    "pyramid": qpsteer.pyramid(),
    "pyramid h0=2.5": qpsteer.pyramid(h0=2.5),
    "locked": qpsteer.pyramid().with_locked([1], [0.4]),
    "cone6": qpsteer.cone(6),
}


# Fuzz profiles: "ci" (the default) is derandomized (fixed seeds) and small; QPSTEER_FUZZ=slow runs
# many more examples. Tests that set their own max_examples keep it; use fuzz_examples(n) to scale.
settings.register_profile(
    "ci", derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow], print_blob=True
)
settings.register_profile(
    "slow", derandomize=False, deadline=None, suppress_health_check=[HealthCheck.too_slow], max_examples=2000
)
FUZZ_PROFILE = os.environ.get("QPSTEER_FUZZ", "ci")
settings.load_profile(FUZZ_PROFILE)


def docs_numbers() -> Any:
    """``docs/_numbers.py`` imported as a module (the generators and the check of the docs' numbers)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("docs_numbers", ROOT / "docs" / "_numbers.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fuzz_examples(n: int) -> int:
    """``n`` examples in CI, 20 n under QPSTEER_FUZZ=slow."""
    return n * 20 if FUZZ_PROFILE == "slow" else n


@pytest.fixture
def pyr() -> qpsteer.CMGArray:
    return qpsteer.pyramid()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


def fd_jacobian(array: qpsteer.CMGArray, theta: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(array.n):
        e = np.zeros(array.n)
        e[i] = eps
        cols.append((array.momentum(theta + e) - array.momentum(theta - e)) / (2 * eps))
    return np.array(cols).T


def six_cmg_array() -> qpsteer.CMGArray:
    """A six-CMG roof-like array (gimbal axes on a cone), for n > 4 paths."""
    b = math.radians(60.0)
    gimbal, rotor = [], []
    for i in range(6):
        a = 2 * math.pi * i / 6
        g = np.array([math.sin(b) * math.cos(a), math.sin(b) * math.sin(a), math.cos(b)])
        r = np.array([-math.sin(a), math.cos(a), 0.0])
        gimbal.append(g)
        rotor.append(r)
    return qpsteer.CMGArray(gimbal, rotor, 1.0)


class _Broken(PseudoInverse):
    """A law whose arithmetic fails part way through a maneuver (the run ends "failed")."""

    def _step(self, array, theta, hdot):
        if abs(float(theta[0])) > 0.2:
            raise FloatingPointError("overflow in the test law")
        return super()._step(array, theta, hdot)


class _Buggy(PseudoInverse):
    """A law with a programming error (an unexpected exception at its first step)."""

    def _step(self, array, theta, hdot):
        raise RuntimeError("bug in the test law")


class _Slow(PseudoInverse):
    """A law that never finishes in time (a stuck integrator)."""

    def _step(self, array, theta, hdot):
        time.sleep(0.01)
        return super()._step(array, theta, hdot)


def _solver_missing(**params):
    raise SolverUnavailableError("QP solver 'gurobi' is not installed; installed: osqp")


@pytest.fixture
def register_law():
    """``register_law(name, factory)``: a law registered for this test only (qpsteer.laws.register)."""
    added: list[tuple[str, object]] = []

    def add(name: str, factory) -> None:
        added.append((name, qpsteer.laws.register(name, factory)))

    yield add
    for name, previous in reversed(added):
        qpsteer.laws.unregister(name, previous)


@pytest.fixture
def extra_laws(register_law):
    """Registers the test laws "broken", "buggy", "slow" and "no-solver" (a missing QP solver)."""
    register_law("broken", lambda: _Broken())
    register_law("buggy", lambda: _Buggy())
    register_law("no-solver", _solver_missing)
    register_law("slow", lambda: _Slow())


def elliptic_angles(pyr):
    th = np.zeros(4)
    for _ in range(4000):
        th = th + 0.05 * pyr.jacobian(th)[0]
    return th


def saturation_state(array: qpsteer.CMGArray, d: np.ndarray) -> np.ndarray:
    """The angles that align every rotor's momentum with d as far as possible (a singular state)."""
    return np.arctan2(d @ array.T, d @ array.R)


def states(array: qpsteer.CMGArray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Angles (N, n) and requests (N, 3): random, singular and near-singular states."""
    n = array.n
    rows = [rng.uniform(-math.pi, math.pi, (120, n)), np.zeros((3, n))]
    x = np.array([1.0, 0.0, 0.0])
    sat = saturation_state(array, x)
    rows.append(np.repeat(sat[None], 3, axis=0))
    if n == 4:
        elliptic = np.array([-math.pi / 2, 0.0, math.pi / 2, 0.0])
        rows.append(np.repeat(elliptic[None], 3, axis=0))
        for base in (elliptic, sat):
            dirs = rng.normal(size=(12, n))
            dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
            rows.append(base + np.logspace(-6, -3, 12)[:, None] * dirs)
    theta = np.concatenate(rows)
    hdot = rng.normal(size=(theta.shape[0], 3)) * array.h_ref
    hdot[120:] = np.where(np.arange(theta.shape[0] - 120)[:, None] % 3 == 0, x * array.h_ref, hdot[120:])
    hdot[121] = 0.0
    hdot[5] *= 1e3
    return theta, hdot


def assert_rates_split(J: np.ndarray, step, rtol: float = 1e-9) -> None:
    """A Step's split is the kinematic one, computed here from J and theta_dot alone (so the check
    does not repeat the law's own sum): at a state of full rank, ``null`` is the null-space
    component of ``theta_dot`` and ``particular`` the rest, its row-space component.

    At a rank-deficient state the null space is larger than the laws' null vector (the cofactor
    vector vanishes there), and the laws split differently (the QP law reports no null part); there
    only ``J null = 0`` and ``J particular = J theta_dot`` are checked. The tolerance is ``rtol``
    times ``1 + max |theta_dot|``.
    """
    from qpsteer.model.kinematics import SINGULAR_RCOND

    _, sigma, vt = np.linalg.svd(J)
    x = np.asarray(step.theta_dot)
    tol = rtol * (1.0 + float(np.max(np.abs(x))))
    scale = tol * (1.0 + float(sigma[0]))
    np.testing.assert_allclose(J @ step.null, 0.0, rtol=0.0, atol=scale)
    np.testing.assert_allclose(J @ step.particular, J @ x, rtol=0.0, atol=scale)
    if sigma[-1] <= SINGULAR_RCOND * sigma[0]:
        return
    N = vt[J.shape[0] :].T  # (n, n - 3), orthonormal
    along = N @ (N.T @ x)
    np.testing.assert_allclose(step.null, along, rtol=0.0, atol=tol)
    np.testing.assert_allclose(step.particular, x - along, rtol=0.0, atol=tol)


# ----------------------------------------------------------------------------------------------
# Reports the htmlreport tests (and the browser tests) generate: runs, an atlas, a sweep.

#: A small sweep for the report tests: a pyramid with CMG 4 failed, 2 laws x 30 directions x 2 states.
REPORT_SWEEP = """
name = "failed_small"
torque = 1.0
t_end = 2.0
dt = 0.02
rate_limit = 2.0
[array]
type = "pyramid"
locked = [3]
locked_angles = [0.5]
[directions]
kind = "fibonacci"
count = 30
[initial]
kind = "random"
count = 2
seed = 3
[laws.sr]
[laws."qp-sr"]
"""


@pytest.fixture(scope="session")
def report_runs() -> list[tuple[qpsteer.Trajectory, float]]:
    """Three laws on x_axis and two on xy_axis (continuous method)."""
    out = []
    from qpsteer.campaign import make_law

    for name, laws in (("x_axis", ("mp", "sr", "sr+null")), ("xy_axis", ("null", "qp-sr+null"))):
        man = qpsteer.load_maneuver(name)
        for law in laws:
            traj = qpsteer.simulate(man.array, make_law(man, law), man)
            traj.law, traj.maneuver = law, name
            out.append((traj, man.rate_limit))
    return out


@pytest.fixture(scope="session")
def failed_atlas() -> object:
    """The atlas of the pyramid with CMG 4 locked at 0.5 rad (a non-zero locked momentum)."""
    from qpsteer.model.atlas import singular_surfaces

    return singular_surfaces(qpsteer.pyramid().with_locked([3], [0.5]), 800)


@pytest.fixture(scope="session")
def small_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[object, object, Path]:
    """The spec, its table and the sweep's output folder (report.html written by run_sweep)."""
    from qpsteer.sweep.runner import run_sweep
    from qpsteer.sweep.spec import loads_spec

    spec = loads_spec(REPORT_SWEEP, name="failed_small")
    out = tmp_path_factory.mktemp("sweep")
    result = run_sweep(spec, out=out, workers=1, progress=False, figures=False)
    return spec, result.table, out
