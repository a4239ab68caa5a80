"""simulate_batch: every run equals simulate(..., method="sampled"); the metrics; bad input."""

import itertools
import math

import measures  # the measurements docs/batch.md quotes
import numpy as np
import pytest
from conftest import BETA, fuzz_examples
from hypothesis import given, settings
from hypothesis import strategies as st

import qpsteer
from qpsteer import Maneuver, simulate, simulate_batch
from qpsteer.errors import (
    InputTypeError,
    MagnitudeError,
    MethodError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    SignatureError,
    TorqueRequestError,
    UnknownKeywordError,
    UnknownNameError,
)
from qpsteer.laws.base import damped_step
from qpsteer.laws.protocol import SteeringLaw
from qpsteer.sim.batch import DEFAULT_M_THRESHOLD
from qpsteer.sim.trajectory_batch import TrajectoryBatch

H_ELLIPTIC = 2 * math.cos(BETA)  # 1.1547 N m s: the elliptic singular state along X
ENVELOPE_X = 2 + 2 * math.cos(BETA)  # 3.1547 N m s: the envelope along X
DIRECTIONS = np.array(
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.3, -0.5, 0.8], [-0.2, 0.1, -1.0]]
)
DIRECTIONS /= np.linalg.norm(DIRECTIONS, axis=1)[:, None]
SERIES = {
    "t": "t", "theta": "theta", "theta_dot": "theta_dot", "h": "h", "m": "m", "hdot": "hdot",
    "torque_error": "torque_error",
}  # fmt: skip


@pytest.fixture(scope="module")
def array():
    return qpsteer.pyramid()


def sampled(array, law, hdot, t_end=None, **kw):
    return simulate(array, law, hdot, t_end, method="sampled", **kw)


def assert_run_equals(batch, i, traj, series=True):
    """Run i of the batch is the sampled Trajectory ``traj``."""
    assert batch.status[i] == traj.status
    assert batch.message[i] == traj.message
    s = traj.summary()
    assert batch.n_samples[i] == len(traj.t)
    assert batch.t_final[i] == traj.t[-1]
    np.testing.assert_allclose(batch.final_theta[i], traj.theta[-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(batch.final_h[i], traj.h[-1], rtol=0, atol=1e-12)
    assert batch.min_m[i] == pytest.approx(s["min_m"], rel=0, abs=1e-12)
    assert batch.t_min_m[i] == s["t_min_m"]
    assert batch.max_rate[i] == pytest.approx(s["max_rate"], rel=1e-12, abs=1e-12)
    if series:
        own = batch.steps(i)
        np.testing.assert_array_equal(own["t"], traj.t)
        for name in ("theta", "theta_dot", "h", "m", "hdot", "torque_error"):
            np.testing.assert_allclose(
                own[name], getattr(traj, SERIES[name]), rtol=0, atol=1e-12, err_msg=name
            )


# ---------------------------------------------------------------- 1. runs equal simulate(method="sampled")


@pytest.mark.parametrize(
    "name, params",
    [
        ("mp", {}),
        ("sr", {}),
        ("null", {}),
        ("sr+null", {}),
        ("qp-sr", {}),
        ("gsr", {}),
        ("dsea", {}),
        ("qp-sr", {"accel_limit": 20.0, "dt": 0.01}),
    ],
)
def test_runs_equal_simulate(array, name, params):
    law = qpsteer.laws.get(name, **params)
    batch = simulate_batch(array, law, DIRECTIONS, 3.0, keep_steps=True)
    assert len(batch) == len(DIRECTIONS)
    assert batch.law == law.name
    for i, d in enumerate(DIRECTIONS):
        assert_run_equals(batch, i, sampled(array, qpsteer.laws.get(name, **params), d, 3.0))


def test_stateful_law_is_copied_per_run(array):
    law = qpsteer.laws.get("dsea")
    assert law.stateful
    batch = simulate_batch(array, law, DIRECTIONS[:2], 1.0)
    assert not batch.vectorized
    # The caller's law is left reset: a single run after the batch is the one before it.
    np.testing.assert_array_equal(sampled(array, law, DIRECTIONS[0], 1.0).theta[-1], batch.final_theta[0])


def test_mp_on_x_ends_at_the_elliptic_singular_state(array):
    batch = simulate_batch(array, "mp", [[1.0, 0.0, 0.0]], 3.0)
    traj = sampled(array, "mp", [1.0, 0.0, 0.0], 3.0)
    assert traj.status == "singular" and batch.status[0] == "singular"
    assert batch.t_final[0] == traj.t[-1] == pytest.approx(2.31)
    assert batch.final_h[0, 0] == pytest.approx(traj.h[-1, 0], abs=1e-12)
    assert batch.final_h[0, 0] == pytest.approx(H_ELLIPTIC, abs=1e-3)
    assert_run_equals(batch, 0, traj, series=False)


def test_theta0_per_run_and_one_request(array, rng):
    theta0 = rng.uniform(-np.pi, np.pi, (4, 4))
    hdots = DIRECTIONS[:4] * 0.7
    per_run = simulate_batch(array, "sr+null", hdots, 2.0, theta0=theta0, keep_steps=True)
    one = simulate_batch(array, "sr+null", hdots[0], 2.0, theta0=theta0, keep_steps=True)
    for i in range(4):
        assert_run_equals(per_run, i, sampled(array, "sr+null", hdots[i], 2.0, theta0=theta0[i]))
        assert_run_equals(one, i, sampled(array, "sr+null", hdots[0], 2.0, theta0=theta0[i]))
    shared = simulate_batch(array, "sr", hdots, 1.0, theta0=theta0[0])
    for i in range(4):
        assert_run_equals(shared, i, sampled(array, "sr", hdots[i], 1.0, theta0=theta0[0]), series=False)


def _maneuvers(array):
    return [
        qpsteer.load_maneuver("x_axis"),
        qpsteer.load_maneuver("corner"),
        Maneuver.constant([0.0, 0.5, -0.5], 1.505, array=array, name="short"),
        Maneuver.constant([0.0, 1.0, 0.0], 2.0, array=array, theta0=[0.1, -0.2, 0.3, 0.0], name="offset"),
    ]


def test_maneuvers_of_different_lengths(array):
    mans = _maneuvers(array)
    law = qpsteer.laws.get("sr+null", **mans[0].params_for("sr+null"))
    batch = simulate_batch(array, law, mans, keep_steps=True)
    np.testing.assert_array_equal(batch.t_end, [3.0, 3.0, 1.505, 2.0])
    for i, man in enumerate(mans):
        assert_run_equals(batch, i, sampled(array, law, man))
    # One t_end for all: past its end a maneuver asks for nothing, as in simulate.
    common = simulate_batch(array, "mp", mans, 2.0, keep_steps=True)
    for i, man in enumerate(mans):
        assert_run_equals(common, i, sampled(array, "mp", man, 2.0))


def _rotating(n_runs):
    base = DIRECTIONS[:n_runs]

    def hdot(t):
        c, s = math.cos(0.8 * t), math.sin(0.8 * t)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return (1.0 + 0.3 * math.sin(2.0 * t)) * base @ rot.T

    return hdot


@pytest.mark.parametrize("name", ["sr+null", "gsr"])
def test_callable_request(array, name):
    fn = _rotating(4)
    batch = simulate_batch(array, name, fn, 2.5, keep_steps=True)
    for i in range(4):
        assert_run_equals(batch, i, sampled(array, name, lambda t, i=i: fn(t)[i], 2.5))


def test_law_failure_ends_only_its_runs(array):
    class Brittle(SteeringLaw):
        name = "brittle"

        def _step(self, array, theta, hdot):
            if abs(theta[0]) > 0.4:
                raise ZeroDivisionError("gimbal 1 too far")
            return damped_step(array, theta, hdot, None)

    batch = simulate_batch(array, Brittle(), DIRECTIONS, 2.0, keep_steps=True)
    assert "failed" in set(batch.status) and "success" in set(batch.status)
    for i, d in enumerate(DIRECTIONS):
        traj = sampled(array, Brittle(), d, 2.0)
        assert_run_equals(batch, i, traj)
        assert type(batch.error[i]) is type(traj.error)


def test_request_failure_ends_every_live_run(array):
    fn = _rotating(3)

    def broken(t):
        return fn(t) * (np.nan if t >= 0.5 else 1.0)

    batch = simulate_batch(array, "sr", broken, 1.0)
    for i in range(3):
        traj = sampled(array, "sr", lambda t, i=i: broken(t)[i], 1.0)
        assert_run_equals(batch, i, traj, series=False)
        assert isinstance(batch.error[i], NonFiniteError)


@given(
    law=st.sampled_from(["mp", "sr", "null", "sr+null", "sda", "lg"]),
    seed=st.integers(0, 2**32 - 1),
    t_end=st.floats(0.05, 0.6),
)
@settings(max_examples=fuzz_examples(8))
def test_random_batches_equal_simulate(law, seed, t_end):
    array = qpsteer.pyramid()
    rng = np.random.default_rng(seed)
    hdots = rng.normal(size=(3, 3)) * rng.uniform(0.1, 3.0, (3, 1))
    theta0 = rng.uniform(-np.pi, np.pi, (3, 4))
    batch = simulate_batch(array, law, hdots, t_end, theta0=theta0, keep_steps=True)
    for i in range(3):
        assert_run_equals(batch, i, sampled(array, law, hdots[i], t_end, theta0=theta0[i]))


def test_progress_is_called(array):
    calls = []
    simulate_batch(array, "sr", DIRECTIONS, 1.0, progress=lambda t, t_end: calls.append((t, t_end)))
    assert 10 <= len(calls) <= 30
    assert calls[-1] == (1.0, 1.0)
    assert all(b[0] >= a[0] for a, b in itertools.pairwise(calls))


# ---------------------------------------------------------------- 2. the metrics


def reference_metrics(array, traj, rate_limit=2.0, m_threshold=DEFAULT_M_THRESHOLD):
    """The metrics transcribed from their definitions, over a Trajectory's samples."""
    t, h, hdot, m = traj.t, traj.h, traj.hdot, traj.m
    rates = np.abs(traj.theta_dot).max(axis=1)
    last = len(t) - 1
    requested = np.zeros(3)
    reach_s = reach_r = -math.inf
    hit_s = hit_r = False
    for k in range(len(t)):
        d = requested if np.any(requested) else hdot[k]
        r = None
        if np.any(d):
            r = float(h[k] @ (d / np.linalg.norm(d))) / array.envelope_radius(d)
        singular = m[k] / array.h_ref**3 < m_threshold or (traj.status == "singular" and k == last)
        if r is not None and not hit_s and (k == 0 or not singular):
            reach_s = max(reach_s, r)
        hit_s = hit_s or singular
        if r is not None and not hit_r:
            reach_r = max(reach_r, r)
        hit_r = hit_r or rates[k] > rate_limit
        if k < last:
            requested = requested + (t[k + 1] - t[k]) * hdot[k]
    over = sum(t[k + 1] - t[k] for k in range(last) if rates[k] > rate_limit)
    err = np.linalg.norm(traj.torque_error, axis=1)
    return {
        "reach_singular": reach_s if math.isfinite(reach_s) else 0.0,
        "reach_rate": reach_r if math.isfinite(reach_r) else 0.0,
        "time_over_limit": over,
        "torque_error_integral": float(np.sum((err[1:] + err[:-1]) / 2 * np.diff(t))),
        "final_momentum": float(np.linalg.norm(h[-1])),
    }


def assert_metrics(batch, i, ref):
    for name, value in ref.items():
        assert getattr(batch, name)[i] == pytest.approx(value, rel=1e-12, abs=1e-12), name


def test_reach_on_x_for_mp_is_the_elliptic_state(array):
    batch = simulate_batch(array, "mp", [[1.0, 0.0, 0.0]], 3.0)
    # The pseudoinverse meets the elliptic singular state at h_x = 2 cos(beta): up to one sample
    # (|hdot| dt = 0.01 N m s) that is the momentum it reached, of 2 + 2 cos(beta) available.
    assert batch.reach_singular[0] == pytest.approx(H_ELLIPTIC / ENVELOPE_X, abs=0.01 / ENVELOPE_X)
    assert batch.reach_singular[0] < H_ELLIPTIC / ENVELOPE_X
    # Its rates pass 2 rad/s before it gets there (1.05 s, h_x = 1.046).
    assert batch.reach_rate[0] < batch.reach_singular[0]
    assert batch.reach_rate[0] == pytest.approx(1.05 / ENVELOPE_X, abs=0.01 / ENVELOPE_X)
    assert measures.batch_reach("mp", "t_rate") == pytest.approx(1.05, abs=0.01)
    assert measures.batch_reach("mp", "reach_singular") == batch.reach_singular[0]  # what batch.md quotes


@pytest.mark.parametrize("name", ["mp", "sr", "null", "sr+null", "qp-sr"])
def test_metrics_from_the_single_runs(array, name):
    batch = simulate_batch(array, name, DIRECTIONS, 3.0)
    assert batch.t is None and batch.theta is None  # no series kept
    for i, d in enumerate(DIRECTIONS):
        traj = sampled(array, name, d, 3.0)
        ref = reference_metrics(array, traj)
        assert ref["time_over_limit"] == pytest.approx(traj.time_above(2.0), abs=1e-12)
        assert_metrics(batch, i, ref)


def test_metric_settings(array):
    batch = simulate_batch(array, "sr+null", DIRECTIONS, 2.0, rate_limit=1.2, m_threshold=0.5)
    assert batch.rate_limit == 1.2 and batch.m_threshold == 0.5
    for i, d in enumerate(DIRECTIONS):
        ref = reference_metrics(array, sampled(array, "sr+null", d, 2.0), rate_limit=1.2, m_threshold=0.5)
        assert_metrics(batch, i, ref)


def test_metrics_of_varying_requests(array):
    mans = _maneuvers(array)
    batch = simulate_batch(array, "sr", mans)
    for i, man in enumerate(mans):
        assert_metrics(batch, i, reference_metrics(array, sampled(array, "sr", man)))
    fn = _rotating(4)
    batch = simulate_batch(array, "null", fn, 2.0)
    for i in range(4):
        assert_metrics(
            batch, i, reference_metrics(array, sampled(array, "null", lambda t, i=i: fn(t)[i], 2.0))
        )


def test_constant_callable_equals_constant(array):
    const = simulate_batch(array, "sr+null", DIRECTIONS * 0.5, 2.0)
    call = simulate_batch(array, "sr+null", lambda t: DIRECTIONS * 0.5, 2.0)
    for name in TrajectoryBatch.METRICS:
        np.testing.assert_allclose(getattr(call, name), getattr(const, name), rtol=1e-12, atol=1e-12)


def test_zero_request_has_zero_reach(array):
    batch = simulate_batch(array, "sr", [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], 0.5)
    assert batch.reach_singular[0] == 0.0 and batch.reach_rate[0] == 0.0
    assert batch.status[0] == "success" and batch.final_momentum[0] == 0.0


def test_locked_array_envelope(array):
    locked = array.with_locked([3], [0.4])
    hdots = DIRECTIONS * 0.6
    batch = simulate_batch(locked, "sr", hdots, 2.0)
    for i, d in enumerate(hdots):
        traj = sampled(locked, "sr", d, 2.0)
        assert_run_equals(batch, i, traj, series=False)
        assert_metrics(batch, i, reference_metrics(locked, traj))


def test_table(array, tmp_path):
    batch = simulate_batch(array, "sr+null", DIRECTIONS, 1.0)
    cols = batch.columns()
    assert list(cols)[:10] == [
        "status", "message", "min_m", "t_min_m", "max_rate", "reach_singular", "reach_rate",
        "time_over_limit", "torque_error_integral", "t_final",
    ]  # fmt: skip
    for name in ("final_h_x", "final_h_y", "final_h_z", "final_momentum", "final_theta_0", "final_theta_3"):
        assert name in cols
    assert all(c.shape == (len(DIRECTIONS),) for c in cols.values())
    assert set(TrajectoryBatch.METRICS) <= set(cols)
    for name in TrajectoryBatch.METRICS:
        assert np.isfinite(cols[name]).all()
    row = batch.run(2)
    assert row["status"] == "success" and isinstance(row["min_m"], float)
    assert row["final_h_x"] == batch.final_h[2, 0]
    assert batch.run(-1)["final_theta_1"] == batch.final_theta[-1, 1]
    data = np.load(batch.to_npz(tmp_path / "b.npz"))
    np.testing.assert_array_equal(data["reach_rate"], batch.reach_rate)
    assert list(data["status"]) == list(batch.status)
    assert batch.success.all()


def test_memory_bounded_without_steps():
    """docs/batch.md and docs/sweeps.md quote this peak: far below one (N, 301, 4) float array."""
    n_runs, steps, n = 1000, 301, 4
    peak_mb = measures.batch_peak_mb("sr+null", str(n_runs))  # raises if a run ended early
    assert 0.0 < peak_mb < n_runs * steps * n * 8 / 4 / 1e6


# ---------------------------------------------------------------- 3. bad input


@pytest.mark.parametrize(
    "hdot, error",
    [
        (np.zeros((0, 3)), ShapeError),
        ([], ShapeError),
        ([[1.0, 0.0]], ShapeError),
        ([1.0, 0.0, 0.0], ShapeError),
        ([[np.nan, 0.0, 0.0]], NonFiniteError),
        ([[1.0, np.inf, 0.0]], NonFiniteError),
        ([["a", 0.0, 0.0]], InputTypeError),
        ([[True, False, False]], InputTypeError),
        ([[1e13, 0.0, 0.0]], MagnitudeError),
        (lambda: np.zeros((2, 3)), SignatureError),
        (lambda t: 1 / 0, TorqueRequestError),
        (lambda t: np.zeros(3), ShapeError),
        (lambda t: np.full((2, 3), np.nan), NonFiniteError),
    ],
)
def test_bad_requests(array, hdot, error):
    with pytest.raises(error):
        simulate_batch(array, "sr", hdot, 1.0)


def test_bad_maneuver_lists(array):
    man = qpsteer.load_maneuver("x_axis")
    with pytest.raises(ParameterError, match="list of Maneuvers"):
        simulate_batch(array, "sr", man)
    with pytest.raises(ParameterError, match="hdot\\[1\\]"):
        simulate_batch(array, "sr", [man, [1.0, 0.0, 0.0]])
    for dt in ("0.01", 0.0, 5.0):
        with pytest.raises(ParameterError, match="dt"):
            simulate_batch(array, "sr", [man], dt=dt)
    six = qpsteer.load_maneuver("six_cmg_cone")
    with pytest.raises(ShapeError, match="CMGs"):
        simulate_batch(array, "sr", [man, six])


@pytest.mark.parametrize(
    "theta0, error",
    [
        (np.zeros((3, 4)), ShapeError),
        (np.zeros(5), ShapeError),
        (np.zeros((2, 3)), ShapeError),
        (np.full((2, 4), np.nan), NonFiniteError),
        ([["x"] * 4] * 2, InputTypeError),
        ([[0.0, 0.0], [0.0]], ShapeError),
    ],
)
def test_bad_theta0(array, theta0, error):
    with pytest.raises(error):
        simulate_batch(array, "sr", DIRECTIONS[:2], 1.0, theta0=theta0)


@pytest.mark.parametrize(
    "kwargs, error",
    [
        ({"t_end": 0.0}, ParameterError),
        ({"t_end": -1.0}, ParameterError),
        ({"t_end": math.nan}, ParameterError),
        ({"t_end": True}, ParameterError),
        ({"t_end": "3"}, ParameterError),
        ({"t_end": None}, ParameterError),
        ({"dt": 0.0}, ParameterError),
        ({"dt": 2.0}, ParameterError),
        ({"dt": math.inf}, ParameterError),
        ({"t_end": 1e5, "dt": 1e-5}, ParameterError),
        ({"method": "continuous"}, MethodError),
        ({"method": "dop853"}, MethodError),
        ({"method": "rk4"}, UnknownNameError),
        ({"method": 3}, UnknownNameError),
        ({"law": "no-such-law"}, UnknownNameError),
        ({"law": 3}, ParameterError),
        ({"array": "pyramid"}, ParameterError),
        ({"rate_limit": 0.0}, ParameterError),
        ({"rate_limit": math.nan}, ParameterError),
        ({"m_threshold": -0.1}, ParameterError),
        ({"max_rate": 0.0}, ParameterError),
        ({"keep_steps": "yes"}, ParameterError),
        ({"progress": 3}, ParameterError),
        ({"keep_step": True}, UnknownKeywordError),
    ],
)
def test_bad_settings(array, kwargs, error):
    args = {"array": array, "law": "sr", "hdot": DIRECTIONS[:2], "t_end": 1.0, **kwargs}
    with pytest.raises(error):
        simulate_batch(**args)


def test_kept_series_are_bounded(array):
    with pytest.raises(ParameterError, match="MAX_KEPT_SAMPLES"):
        simulate_batch(array, "sr", np.ones((40_000, 3)), 3.0, keep_steps=True)


def test_timeout_passes_through(array):
    class Alarm(SteeringLaw):
        name = "alarm"

        def _step(self, array, theta, hdot):
            if abs(theta[0]) > 0.1:
                raise TimeoutError("time limit")
            return damped_step(array, theta, hdot, None)

    with pytest.raises(TimeoutError):
        simulate_batch(array, Alarm(), DIRECTIONS, 2.0)


def test_zoh_alias_and_bad_indices(array):
    batch = simulate_batch(array, "sr", DIRECTIONS[:2], 0.5, method="zoh")
    assert batch.success.all()
    for bad in (2, -3, 1.0, True):
        with pytest.raises(ParameterError):
            batch.run(bad)
    with pytest.raises(ParameterError, match="keep_steps"):
        batch.steps(0)
