"""The simulator under bad input and faults (issues 14.3-14.4, 16.1-16.2, 16.7).

The promises: ``t_end`` and ``dt`` are checked once (numbers, not bools; finite; > 0; ``dt <= t_end``;
a bounded grid) and a run ends exactly at ``t_end`` or is not "success"; a torque callable is
checked at t = 0 and its failures later end the run "failed" the same way under both methods;
every maneuver segment, however short, is integrated; a run that stops early keeps its samples and
a stall is detected within a bounded number of law evaluations.
"""

import math

import measures  # the runs docs/reliability.md quotes
import numpy as np
import pytest
from conftest import _Broken, fuzz_examples
from hypothesis import given, settings
from hypothesis import strategies as st
from measures import LateChatter

import qpsteer
from qpsteer import simulate
from qpsteer.campaign.progress import RunTimeoutError, time_limit
from qpsteer.errors import (
    MagnitudeError,
    NonFiniteError,
    ParameterError,
    QpsteerError,
    ShapeError,
    SignatureError,
    TorqueRequestError,
    UnknownNameError,
)
from qpsteer.maneuvers import MAX_SAMPLES, Maneuver, Segment
from qpsteer.sim.sampled import Run, assemble
from qpsteer.sim.simulator import STALL_EVALUATIONS

METHODS = ("continuous", "sampled")
ARRAY = qpsteer.pyramid()


def hang_guard(seconds: float):
    """Fail (RunTimeoutError escapes) instead of hanging when the block runs longer than ``seconds``."""
    return time_limit(seconds)


def _finite(traj):
    for name in traj._ARRAYS:
        arr = np.asarray(getattr(traj, name))
        if arr.dtype.kind == "f":
            assert np.all(np.isfinite(arr)), name


# -- 14.3: t_end and dt ---------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("t_end", [np.int64(1), np.float32(1.0), np.float64(1.0), 1])
def test_numpy_scalar_times_are_accepted(method, t_end):
    traj = simulate(ARRAY, "mp", [0.1, 0.0, 0.0], t_end, dt=np.float32(0.25), method=method)
    assert traj.status == "success"
    assert traj.t[-1] == float(t_end)
    # Zero-order hold over 0.25 s steps has a first-order error (4e-5 here); DOP853 is exact.
    np.testing.assert_allclose(traj.h[-1], [0.1, 0.0, 0.0], atol=1e-4 if method == "sampled" else 1e-8)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    ("t_end", "dt"),
    [(True, 0.01), (1.0, True), (np.bool_(True), 0.01), ("1.0", 0.01), (1.0, "0.01"), (None, 0.01),
     (math.nan, 0.01), (math.inf, 0.01), (1.0, math.nan), (-1.0, 0.01), (1.0, 0.0), (1.0, -0.01),
     (0.0, 0.01), ([1.0], 0.01), (1.0, 1 + 0j)],
)  # fmt: skip
def test_bad_times_are_named_errors(method, t_end, dt):
    with pytest.raises(ParameterError):
        simulate(ARRAY, "mp", [0.1, 0.0, 0.0], t_end, dt=dt, method=method)


@pytest.mark.parametrize("method", METHODS)
def test_dt_larger_than_t_end_is_refused(method):
    # Before: a single sample at t = 0 and status "success".
    with pytest.raises(ParameterError, match="dt must be <= t_end"):
        simulate(ARRAY, "mp", [1.0, 0.0, 0.0], 0.005, dt=0.01, method=method)


@pytest.mark.parametrize("method", METHODS)
def test_t_end_not_a_multiple_of_dt_ends_exactly_at_t_end(method):
    # Before, the sampled method stopped at 0.01 and said "success".
    traj = simulate(ARRAY, "mp", [1.0, 0.0, 0.0], 0.015, dt=0.01, method=method)
    assert traj.status == "success"
    np.testing.assert_array_equal(traj.t, [0.0, 0.01, 0.015])
    np.testing.assert_allclose(traj.h[-1, 0], 0.015, rtol=1e-3 if method == "sampled" else 1e-9)
    if method == "sampled":  # the last, shorter step holds the rates for 5 ms
        np.testing.assert_allclose(traj.theta[2], traj.theta[1] + 0.005 * traj.theta_dot[1], atol=1e-15)


@settings(max_examples=fuzz_examples(25))
@given(
    dt=st.floats(1e-3, 0.2),
    steps=st.floats(1.0, 30.0),
    method=st.sampled_from(METHODS),
)
def test_fuzz_every_grid_ends_at_t_end(dt, steps, method):
    t_end = dt * steps
    traj = simulate(ARRAY, "mp", [0.2, -0.1, 0.05], t_end, dt=dt, method=method)
    assert traj.status == "success"
    assert traj.t[-1] == t_end
    widths = np.diff(traj.t)
    assert np.all(widths > 0) and np.all(widths <= dt * (1 + 1e-9))
    # The pseudoinverse is exact: h = t hdot (the sampled method to its first-order error).
    tol = 1e-6 if method == "continuous" else 2e-3 * t_end
    np.testing.assert_allclose(traj.h[-1], t_end * np.array([0.2, -0.1, 0.05]), atol=tol)
    _finite(traj)


def test_a_run_whose_last_sample_is_not_t_end_is_never_success():
    law = qpsteer.laws.get("mp")
    step = law.rates(ARRAY, np.zeros(4), [1.0, 0.0, 0.0])
    run = Run()
    run.add(0.0, np.zeros(4), np.array([1.0, 0.0, 0.0]), step)
    run.add(0.01, 0.01 * step.theta_dot, np.array([1.0, 0.0, 0.0]), step)
    traj = assemble(ARRAY, "mp", run.end("success", "mp: reached t_end"), t_end=0.015)
    assert traj.status == "failed" and "not at t_end" in traj.message
    assert assemble(ARRAY, "mp", run, t_end=0.01).status == "success"


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    "keyword", [{"max_rate": True}, {"max_rate": 0.0}, {"rtol": -1.0}, {"atol": math.nan}, {"atol": "1e-9"},
                {"progress": 3}],
)  # fmt: skip
def test_bad_settings_are_named_errors(method, keyword):
    with pytest.raises(ParameterError):
        simulate(ARRAY, "mp", [1.0, 0.0, 0.0], 0.1, method=method, **keyword)


def test_numpy_scalar_settings_are_accepted():
    traj = simulate(ARRAY, "mp", [1.0, 0.0, 0.0], 0.1, max_rate=np.float32(50), rtol=np.float64(1e-8))
    assert traj.status == "success"


@pytest.mark.parametrize("method", [["continuous"], None, 3])
def test_method_that_is_not_a_string_is_a_named_error(method):
    with pytest.raises(UnknownNameError):
        simulate(ARRAY, "mp", [1.0, 0.0, 0.0], 0.1, method=method)


# -- 16.7: the grid size bound --------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    ("t_end", "dt"), [(1e300, 0.01), (1.0, 1e-12), (1e300, 1e-300), (MAX_SAMPLES * 0.02, 0.01)]
)
def test_grid_beyond_max_samples_is_refused_before_allocation(method, t_end, dt):
    # Before: the grid was built until memory ran out (MemoryError after 12-37 s), or a 1e302-step loop.
    with hang_guard(20.0), pytest.raises(ParameterError, match="MAX_SAMPLES") as info:
        simulate(ARRAY, "mp", [1.0, 0.0, 0.0], t_end, dt=dt, method=method)
    assert "samples" in str(info.value)


# -- 14.4: torque callables -----------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    "request_", [lambda: [1.0, 0, 0], lambda t, u: [1.0, 0, 0], lambda *, t: [1.0, 0, 0]]
)
def test_callable_with_the_wrong_signature(method, request_):
    with pytest.raises(SignatureError, match=r"hdot\(t\)") as info:
        simulate(ARRAY, "mp", request_, 0.1, method=method)
    assert isinstance(info.value, TypeError) and isinstance(info.value, QpsteerError)


@pytest.mark.parametrize("method", METHODS)
def test_callable_with_defaults_or_varargs_is_fine(method):
    for request_ in (lambda t, scale=1.0: [scale, 0, 0], lambda *args: [1.0, 0, 0]):
        assert simulate(ARRAY, "mp", request_, 0.1, method=method).status == "success"


@pytest.mark.parametrize("method", METHODS)
def test_callable_checked_at_t0(method):
    with pytest.raises(ShapeError, match=r"hdot\(0\)"):
        simulate(ARRAY, "mp", lambda t: [1.0, 0.0], 0.1, method=method)
    with pytest.raises(NonFiniteError):
        simulate(ARRAY, "mp", lambda t: [math.nan, 0.0, 0.0], 0.1, method=method)

    def boom(t):
        raise KeyError("no table entry")

    with pytest.raises(TorqueRequestError, match="KeyError") as info:
        simulate(ARRAY, "mp", boom, 0.1, method=method)
    assert isinstance(info.value.__cause__, KeyError)
    assert isinstance(info.value, RuntimeError)


class _Late(Exception):
    pass


@pytest.mark.parametrize("method", METHODS)
def test_callable_raising_during_the_run_fails_the_same_way_under_both_methods(method):
    # Before: the user's exception escaped (both methods), losing the samples.
    cause = _Late("table ends at 0.2 s")

    def request_(t):
        if t >= 0.2:
            raise cause
        return [1.0, 0.0, 0.0]

    traj = simulate(ARRAY, "mp", request_, 0.5, method=method)
    assert traj.status == "failed"
    assert "_Late" in traj.message and "table ends at 0.2 s" in traj.message
    assert isinstance(traj.error, TorqueRequestError)
    assert traj.error.__cause__ is cause
    assert 0.19 <= traj.t[-1] < 0.2  # the samples before the failure are kept
    np.testing.assert_allclose(traj.h[:, 0], traj.t, atol=1e-3 if method == "sampled" else 1e-8)
    _finite(traj)


@pytest.mark.parametrize("method", METHODS)
def test_callable_returning_nan_during_the_run(method):
    traj = simulate(ARRAY, "mp", lambda t: [1.0 if t < 0.3 else math.inf, 0.0, 0.0], 0.5, method=method)
    assert traj.status == "failed" and isinstance(traj.error, NonFiniteError)
    assert 0.29 <= traj.t[-1] < 0.3
    _finite(traj)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("alarm", [TimeoutError, RunTimeoutError])
def test_time_limit_alarm_passes_through(method, alarm):
    def request_(t):
        if t > 0.1:
            raise alarm("the caller's time limit")
        return [1.0, 0.0, 0.0]

    with pytest.raises(alarm, match="time limit"):
        simulate(ARRAY, "mp", request_, 0.5, method=method)


@pytest.mark.parametrize("method", METHODS)
def test_callable_refilling_one_buffer_is_recorded_correctly(method):
    # Before, the continuous method saw the same array object and reused a stale evaluation.
    buffer = np.zeros(3)

    def request_(t):
        buffer[:] = [1.0 if t < 0.25 else 0.0, 0.0 if t < 0.25 else 1.0, 0.0]
        return buffer

    traj = simulate(ARRAY, "mp", request_, 0.5, dt=0.05, method=method)
    expected = np.where(traj.t[:, None] < 0.25, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(traj.hdot, expected)
    if method == "continuous":
        np.testing.assert_allclose(traj.h[-1], [0.25, 0.25, 0.0], atol=1e-6)


@pytest.mark.parametrize("method", METHODS)
def test_law_arithmetic_failure_is_a_failed_run_under_both_methods(method):
    # Before, the sampled method let the law's FloatingPointError escape.
    traj = simulate(ARRAY, _Broken(), [1.0, 0.0, 0.0], 1.0, method=method)
    assert traj.status == "failed" and "overflow in the test law" in traj.message
    assert isinstance(traj.error, FloatingPointError)
    assert traj.t[-1] > 0.1
    _finite(traj)


@pytest.mark.parametrize("method", METHODS)
def test_law_named_error_after_t0_is_a_failed_run(method):
    # A request beyond the closed-form laws' physical range from t = 0.2 s on: the law's
    # MagnitudeError ends the run "failed" with its samples (it used to escape and lose them).
    traj = simulate(ARRAY, "mp", lambda t: [1.0 if t < 0.2 else 1e15, 0.0, 0.0], 0.5, method=method)
    assert traj.status == "failed" and "MagnitudeError" in traj.message
    assert isinstance(traj.error, MagnitudeError)
    assert 0.19 <= traj.t[-1] < 0.2
    _finite(traj)


@pytest.mark.parametrize("method", METHODS)
def test_time_limit_inside_the_law_passes_through(method):
    class Expiring(qpsteer.laws.PseudoInverse):
        def _step(self, array, theta, hdot):
            if abs(float(theta[0])) > 0.05:
                raise RunTimeoutError("stopped after the time limit")
            return super()._step(array, theta, hdot)

    with pytest.raises(RunTimeoutError):
        simulate(ARRAY, Expiring(), [1.0, 0.0, 0.0], 1.0, method=method)


def test_maneuver_segment_beyond_the_physical_range_is_refused_up_front():
    man = _pulses([(0.0, 0.01, [1.0, 0, 0]), (0.01, 0.02, [1e15, 0, 0])])
    with pytest.raises(MagnitudeError):
        simulate(ARRAY, "qp-sr", man)


_FAULTS = st.sampled_from([KeyError, ValueError, TypeError, ZeroDivisionError, IndexError, RuntimeError])


@settings(max_examples=fuzz_examples(30))
@given(t_fail=st.floats(0.0, 0.3), fault=_FAULTS, method=st.sampled_from(METHODS), bad=st.integers(0, 3))
def test_fuzz_failing_callables_never_escape_raw(t_fail, fault, method, bad):
    """A callable that raises, or returns junk, from ``t_fail`` on: a named error at t = 0, else "failed"."""
    junk = [None, [1.0, 0.0], [math.nan, 0.0, 0.0], "x"]

    def request_(t):
        if t >= t_fail:
            if bad == 0:
                raise fault("injected")
            return junk[bad]
        return np.array([0.5, 0.2, 0.0])

    try:
        traj = simulate(ARRAY, "sr", request_, 0.3, method=method)
    except QpsteerError as exc:
        assert t_fail == 0.0
        assert isinstance(exc, (TorqueRequestError, ShapeError, NonFiniteError))
        return
    if t_fail > 0.3:
        assert traj.status == "success"
        return
    assert traj.status == "failed"
    assert isinstance(traj.error, (TorqueRequestError, ShapeError, NonFiniteError))
    assert traj.t[-1] < t_fail
    _finite(traj)


# -- 16.1: short torque segments ------------------------------------------------------------------


def _pulses(segments, t_end=0.05, dt=0.01, as_lists=False):
    segs = tuple(Segment(a, b, list(h) if as_lists else np.asarray(h, dtype=float)) for a, b, h in segments)
    return Maneuver("pulses", ARRAY, np.zeros(4), t_end, dt, segs)


@pytest.mark.parametrize("as_lists", [False, True])
def test_segments_shorter_than_dt_are_each_integrated(as_lists):
    # Before: AttributeError 'list' object has no attribute 'tolist' (the CLI exited 1).
    man = _pulses([(0.0, 0.013, [1.0, 0, 0]), (0.013, 0.017, [0, 1.0, 0])], as_lists=as_lists)
    traj = simulate(ARRAY, "mp", man)
    assert traj.status == "success" and traj.t[-1] == 0.05
    np.testing.assert_allclose(traj.h[-1], [0.013, 0.004, 0.0], atol=1e-9)
    # Against a ten times finer run of either method (the sampled one sees the pulses at 1 ms).
    fine = simulate(ARRAY, "mp", man, dt=0.001)
    np.testing.assert_allclose(fine.h[-1], traj.h[-1], atol=1e-9)
    zoh = simulate(ARRAY, "mp", man, dt=0.001, method="sampled")
    np.testing.assert_allclose(zoh.h[-1], traj.h[-1], atol=1e-4)
    sampled = simulate(ARRAY, "mp", man, method="sampled")
    assert sampled.status == "success"


@settings(max_examples=fuzz_examples(25))
@given(
    lengths=st.lists(st.sampled_from([1e-13, 1e-9, 1e-6, 1e-4, 0.003, 0.007, 0.01, 0.012]), min_size=1,
                     max_size=8),
    gaps=st.lists(st.booleans(), min_size=8, max_size=8),
    as_lists=st.booleans(),
)  # fmt: skip
def test_fuzz_pulse_trains_integrate_every_pulse(lengths, gaps, as_lists):
    rng = np.random.default_rng(len(lengths))
    segments, t, expected = [], 0.0, np.zeros(3)
    for length, gap in zip(lengths, gaps):
        if gap:
            t += 0.002
        hdot = rng.uniform(-1.0, 1.0, 3)
        segments.append((t, t + length, hdot))
        expected += length * hdot
        t += length
    man = _pulses(segments, t_end=0.1, as_lists=as_lists)
    traj = simulate(ARRAY, "mp", man)
    assert traj.status == "success" and traj.t[-1] == 0.1
    np.testing.assert_allclose(traj.h[-1], expected, atol=1e-8)
    _finite(traj)


def test_maneuver_run_past_or_short_of_its_end():
    # Before: a run past the maneuver's end held its last request (h = 1.5, not 1), and a shorter
    # one integrated backwards over an edge beyond t_end.
    man = Maneuver.constant([1.0, 0.0, 0.0], 1.0)
    longer = simulate(ARRAY, "mp", man, t_end=1.5)
    assert longer.status == "success" and longer.t[-1] == 1.5
    np.testing.assert_allclose(longer.h[-1], [1.0, 0.0, 0.0], atol=1e-8)
    corner = _pulses([(0.0, 1.0, [1.0, 0, 0]), (1.0, 3.0, [0, 1.0, 0])], t_end=3.0)
    shorter = simulate(ARRAY, "mp", corner, t_end=0.5)
    assert shorter.status == "success" and shorter.t[-1] == 0.5
    np.testing.assert_allclose(shorter.h[-1], [0.5, 0.0, 0.0], atol=1e-8)


def test_bad_maneuver_segments_are_named_errors():
    with pytest.raises(ShapeError, match=r"segments\[1\]\.hdot"):
        simulate(ARRAY, "mp", _pulses([(0.0, 0.01, [1.0, 0, 0]), (0.01, 0.02, [1.0, 0])], as_lists=True))
    with pytest.raises(ParameterError, match=r"segments\[0\]"):
        simulate(ARRAY, "mp", _pulses([(0.02, 0.01, [1.0, 0, 0])]))


# -- 16.2 and the stall budget --------------------------------------------------------------------


def test_stalled_run_keeps_every_sample_it_computed():
    traj = simulate(ARRAY, LateChatter(), [0.0, 0.0, 0.0], 1.0, theta0=[0.3, 0, 0, 0])
    assert traj.status == "failed" and "stalled" in traj.message
    assert 0.28 <= traj.t[-1] < 0.32  # reaches the stall
    assert (
        traj.meta["stalled_at"] == pytest.approx(0.3, abs=1e-3)
        and f"{traj.meta['stalled_at']:.4f}" in traj.message
    )
    assert traj.t.size >= 29
    np.testing.assert_allclose(traj.theta[:, 0], 0.3 - traj.t, atol=1e-9)
    _finite(traj)
    sampled = simulate(ARRAY, LateChatter(), [0.0, 0.0, 0.0], 1.0, theta0=[0.3, 0, 0, 0], method="sampled")
    assert sampled.status == "success" and sampled.t[-1] == 1.0
    assert np.abs(sampled.theta[30:, 0]).max() <= 0.01 + 1e-12  # ZOH chatters within one step


def test_stall_is_detected_within_a_bounded_number_of_evaluations():
    # Before: the budget was 500 evaluations per dt over the whole run, spent in the stuck interval:
    # about 5 million law evaluations (minutes) for a 100 s request.
    with hang_guard(60.0):
        traj = simulate(ARRAY, LateChatter(), [0.0, 0.0, 0.0], 100.0, theta0=[0.3, 0, 0, 0])
    assert traj.status == "failed" and "inside one output interval" in traj.message
    assert traj.meta["integrator_evaluations"] <= STALL_EVALUATIONS + 12 * 40 * 31
    assert 0.28 <= traj.t[-1] < 0.32


@pytest.mark.slow  # every case of docs/reliability.md's table, run to its stall
def test_the_documented_stall_cases_stall_within_the_budget():
    """docs/reliability.md's table: each case ends "failed" at its stall, in a few thousand evaluations."""
    for case in measures.STALL_CASES:
        traj = measures.stall_run(case)
        assert traj.status == "failed" and "stalled" in traj.message, case
        assert traj.meta["integrator_evaluations"] <= STALL_EVALUATIONS + 12 * 40 * 31, case
    assert measures.busiest_interval() < STALL_EVALUATIONS / 4  # the paper runs: far below it


def test_paper_runs_stay_far_below_the_stall_budget():
    # The stall budget must not change the paper runs: their busiest output interval.
    for name in ("x_axis", "corner"):
        man = qpsteer.load_maneuver(name)
        for law in ("mp", "sr+null"):
            traj = simulate(man.array, qpsteer.laws.get(law, **man.params_for(law)), man)
            assert traj.status != "failed"
            assert traj.meta["max_interval_evaluations"] < STALL_EVALUATIONS / 4
