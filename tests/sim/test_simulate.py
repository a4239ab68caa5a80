import math

import numpy as np
import pytest
from conftest import BETA

import qpsteer
from qpsteer import simulate
from qpsteer.errors import (
    MethodError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    UnknownKeywordError,
    UnknownNameError,
)

H_ELLIPTIC = 2 * math.cos(BETA)  # 1.1547...


@pytest.fixture(scope="module")
def x_axis():
    return qpsteer.load_maneuver("x_axis")


@pytest.fixture(scope="module")
def x_runs(x_axis):
    return {
        name: simulate(x_axis.array, qpsteer.laws.get(name, **x_axis.params_for(name)), x_axis)
        for name in ("mp", "sr", "null", "sr+null")
    }


def _finite(traj):
    for name in traj._ARRAYS:
        arr = np.asarray(getattr(traj, name))
        if arr.dtype.kind == "f":
            assert np.all(np.isfinite(arr)), name


def test_pseudoinverse_reaches_elliptic_singularity(x_runs):
    traj = x_runs["mp"]
    assert traj.status == "singular"
    assert "stopped at t = 1.15" in traj.message
    # Unit torque along X: h_x = t, and the run stops where h_x = 2 cos(beta).
    assert traj.t[-1] == pytest.approx(H_ELLIPTIC, abs=5e-3)
    assert traj.h[-1, 0] == pytest.approx(H_ELLIPTIC, abs=5e-3)
    assert traj.m[-1] < 0.05
    np.testing.assert_allclose(traj.h[:, 0], traj.t, atol=1e-6)  # exact torque until the stop
    _finite(traj)


def test_pseudoinverse_drives_m_down_eq8(x_runs):
    # Eq. (8): the projection of the pseudoinverse solution on grad m is negative, so m falls;
    # and along this symmetric path null motion cannot change m (grad m . n = 0, eq. (7)).
    traj = x_runs["mp"]
    inner = (traj.t > 0.05) & (traj.t < traj.t[-1] - 0.01)
    assert np.all(traj.torque_projection[inner] < 0)
    assert np.all(np.diff(traj.m) <= 1e-12)
    np.testing.assert_allclose(traj.null_projection, 0.0, atol=1e-9)


def test_sr_alone_is_trapped(x_runs):
    traj = x_runs["sr"]
    assert traj.status == "success"
    assert traj.h[:, 0].max() < H_ELLIPTIC + 1e-3  # never passes the elliptic singularity
    assert traj.h[-1, 0] == pytest.approx(H_ELLIPTIC, abs=2e-3)
    late = traj.t > 1.5
    assert np.all(np.diff(traj.m[late]) < 0)  # m decays towards 0 ...
    assert traj.m[-1] < 0.02
    assert np.all(np.diff(traj.max_rate[late]) < 0)  # ... and the rates fall
    assert traj.max_rate[-1] < 0.1
    # All SR torque error is in the commanded direction (paper, Fig. 3 discussion).
    err = traj.torque_error[traj.t > 1.2]
    assert np.abs(err[:, 1:]).max() < 0.05 * np.abs(err[:, 0]).max()
    _finite(traj)


def test_null_law_avoids_singularity_but_exceeds_limit(x_runs):
    traj = x_runs["null"]
    assert traj.status == "success"
    assert traj.m.min() > 0.3  # well away from 0 for the whole 3 s
    assert traj.h[-1, 0] == pytest.approx(3.0, abs=1e-6)  # exact torque
    assert traj.max_rate.max() > 2.0  # ... but above the 2 rad/s limit (the paper: about 3)
    assert 2.5 < traj.max_rate.max() < 3.5
    assert traj.time_above(2.0) > 0.0
    _finite(traj)


def test_sr_null_keeps_m_away_with_less_rate(x_runs):
    traj = x_runs["sr+null"]
    assert traj.status == "success"
    assert traj.m.min() > 0.3
    assert traj.max_rate.max() < x_runs["null"].max_rate.max()
    assert traj.h[-1, 0] > 2.5  # passes the elliptic singularity, with some torque error
    assert traj.integrated_torque_error() > 0.0


def test_trajectory_consistency(x_runs, x_axis):
    for traj in x_runs.values():
        J = x_axis.array.jacobian(traj.theta)
        produced = np.einsum("nij,nj->ni", J, traj.theta_dot)
        np.testing.assert_allclose(traj.torque_error, traj.hdot - produced, atol=1e-10)
        np.testing.assert_allclose(
            traj.theta_dot, traj.theta_dot_particular + traj.theta_dot_null, atol=1e-12
        )
        np.testing.assert_allclose(np.einsum("nij,nj->ni", J, traj.theta_dot_null), 0.0, atol=1e-10)
        np.testing.assert_allclose(traj.h, x_axis.array.momentum(traj.theta), atol=1e-12)
        dt = np.diff(traj.t)
        assert np.all(dt > 0) and np.all(dt <= 0.01 + 1e-12)


def test_sampled_method_matches_continuous_for_sr_null(x_axis, x_runs):
    traj = simulate(x_axis.array, "sr+null", x_axis, method="sampled", dt=0.001)
    ref = x_runs["sr+null"]
    assert traj.method == "sampled"
    assert traj.status == "success"
    assert traj.m.min() == pytest.approx(ref.m.min(), abs=0.02)
    assert traj.max_rate.max() == pytest.approx(ref.max_rate.max(), abs=0.05)


def test_sampled_pseudoinverse_also_stops(x_axis):
    traj = simulate(x_axis.array, "mp", x_axis, method="zoh")
    assert traj.status == "singular"
    assert traj.h[:, 0].max() < H_ELLIPTIC + 0.01
    _finite(traj)


def test_corner_switch_is_exact():
    man = qpsteer.load_maneuver("corner")
    # The null law has no torque error; the rate cut-off is raised past the switch-time spike (Fig. 6).
    traj = simulate(man.array, "null", man, max_rate=1e4)
    assert traj.status == "success"
    s = 1 / math.sqrt(2)
    i = np.searchsorted(traj.t, 0.8 - 1e-12)
    assert traj.t[i] == pytest.approx(0.8)
    np.testing.assert_allclose(traj.hdot[:i], [[s, s, 0]] * i, rtol=1e-15)
    np.testing.assert_allclose(traj.hdot[i:], [[-s, s, 0]] * (traj.t.size - i), rtol=1e-15)
    # Exact torque: h follows the corner path.
    t = traj.t[:, None]
    expected = np.where(t < 0.8, t * [s, s, 0], 0.8 * np.array([s, s, 0]) + (t - 0.8) * [-s, s, 0])
    np.testing.assert_allclose(traj.h, expected, atol=1e-6)


def test_xy_singularity_orthogonal_to_request_keeps_rates_bounded():
    # Fig. 5's point: a singular state whose singular direction is orthogonal to the request is
    # passed with well-behaved rates. In our reproduction the pseudoinverse shows it along XY
    # (the paper shows it under the null law at t = 0.8 s; see the README on this difference).
    from qpsteer.model.singularity import singular_direction

    man = qpsteer.load_maneuver("xy_axis")
    traj = simulate(man.array, "mp", man)
    assert traj.status == "success"
    i = int(np.argmin(traj.m))
    assert traj.m[i] < 0.01
    assert traj.max_rate.max() < 2.0
    d = singular_direction(man.array.jacobian(traj.theta[i]))
    assert abs(d @ traj.hdot[i]) < 0.1
    np.testing.assert_allclose(traj.h[-1], 3.0 * np.array([1, 1, 0]) / math.sqrt(2), atol=1e-6)


def test_callable_and_constant_requests(pyr):
    a = simulate(pyr, "sr", [0.0, 0.5, 0.0], t_end=0.5)
    b = simulate(pyr, "sr", lambda t: np.array([0.0, 0.5, 0.0]), t_end=0.5)
    np.testing.assert_allclose(a.theta, b.theta, atol=1e-8)
    np.testing.assert_allclose(a.h[-1], [0, 0.25, 0], atol=1e-8)


def test_outputs(tmp_path, x_runs):
    traj = x_runs["mp"]
    csv_path = traj.to_csv(tmp_path / "mp.csv")
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("# law=mp")
    assert lines[1].split(",")[:2] == ["t", "theta_1"]
    assert len(lines) == traj.t.size + 2
    data = np.load(traj.to_npz(tmp_path / "mp.npz"))
    np.testing.assert_array_equal(data["theta"], traj.theta)
    assert str(data["status"]) == "singular"
    s = traj.summary()
    assert s["status"] == "singular" and s["min_m"] == pytest.approx(traj.m.min())


def test_bad_simulation_inputs(pyr):
    with pytest.raises(UnknownNameError, match="continuous"):
        simulate(pyr, "sr", [1.0, 0, 0], t_end=1.0, method="euler")
    with pytest.raises(ParameterError):
        simulate(pyr, "sr", [1.0, 0, 0], t_end=-1.0)
    with pytest.raises(ParameterError):
        simulate(pyr, "sr", [1.0, 0, 0])
    with pytest.raises(ParameterError):
        simulate(pyr, "sr", [1.0, 0, 0], t_end=1.0, dt=0.0)
    with pytest.raises(ShapeError):
        simulate(pyr, "sr", [1.0, 0, 0], t_end=1.0, theta0=[0.0, 0.0])
    with pytest.raises(NonFiniteError):
        simulate(pyr, "sr", [np.nan, 0, 0], t_end=1.0)
    with pytest.raises(UnknownKeywordError, match="max_rate"):
        simulate(pyr, "sr", [1.0, 0, 0], t_end=1.0, max_rat=3.0)
    with pytest.raises(UnknownNameError):
        simulate(pyr, "nope", [1.0, 0, 0], t_end=1.0)
    with pytest.raises(NonFiniteError):
        simulate(pyr, "sr", lambda t: np.array([np.inf, 0, 0]), t_end=1.0)


class _Chatter(qpsteer.laws.SteeringLaw):
    """Bang-bang rates about theta_1 = 0: a sliding mode no adaptive integrator can step over."""

    name = "chatter"

    def _step(self, array, theta, hdot):
        from qpsteer.laws.protocol import Step

        x = np.zeros(array.n)
        x[0] = -1.0 if theta[0] > 0 else 1.0
        return Step(x, x, np.zeros(array.n), 1.0, 0.0, np.zeros(3))


def test_chattering_law_ends_as_failed_not_hang(pyr):
    traj = simulate(pyr, _Chatter(), [0.0, 0.0, 0.0], t_end=1.0, theta0=[0.05, 0, 0, 0])
    assert traj.status == "failed"
    assert "stalled" in traj.message
    assert traj.t[-1] < 1.0
    _finite(traj)


def test_sampled_trajectory_records_the_applied_rates(pyr):
    # Zero-order hold: theta_{k+1} = theta_k + dt * theta_dot_k with the rates that were commanded,
    # also for a stateful law (an acceleration-limited QP law remembers its previous rates).
    from qpsteer.laws import QPSteering

    law = QPSteering(rate_limit=2.0, accel_limit=5.0, dt=0.01)
    traj = simulate(pyr, law, [1.0, 0.5, 0.0], t_end=0.5, method="sampled")
    np.testing.assert_allclose(traj.theta[1:], traj.theta[:-1] + 0.01 * traj.theta_dot[:-1], atol=1e-14)
    assert np.abs(np.diff(traj.theta_dot[:-1], axis=0)).max() <= 5.0 * 0.01 + 1e-9


def test_continuous_run_does_not_evaluate_a_state_twice(pyr):
    # The stop event is checked at each step's end, where DOP853 has already evaluated the law:
    # the simulator reuses that Step instead of calling the law again on the same state.
    seen: list[bytes] = []

    class Recording(qpsteer.laws.SRInverse):
        def _step(self, array, theta, hdot):
            seen.append(theta.tobytes())
            return super()._step(array, theta, hdot)

    simulate(pyr, Recording(), [1.0, 0.0, 0.0], t_end=0.5)
    assert len(seen) > 500
    # Only the initial state repeats (the start check, the integrator, the t = 0 output).
    assert len(seen) - len(set(seen)) <= 5


class _Counting(qpsteer.laws.SRInverse):
    """The SR law, recording the state of every evaluation."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.seen: list[np.ndarray] = []

    def _step(self, array, theta, hdot):
        self.seen.append(np.array(theta, copy=True))
        return super()._step(array, theta, hdot)


@pytest.mark.parametrize("method", ["continuous", "sampled"])
def test_batched_diagnostics_equal_the_per_sample_definitions(x_axis, method):
    from qpsteer.model.singularity import measure_gradient, null_vector

    traj = simulate(
        x_axis.array, qpsteer.laws.get("sr+null", **x_axis.params_for("sr+null")), x_axis, method=method
    )
    for i in range(0, traj.t.size, 7):
        grad = measure_gradient(x_axis.array, traj.theta[i])
        cof = null_vector(x_axis.array.jacobian(traj.theta[i]))
        assert traj.null_projection[i] == pytest.approx(float(grad @ cof), rel=1e-12, abs=1e-15)
        assert traj.torque_projection[i] == pytest.approx(
            float(grad @ traj.theta_dot_particular[i]), rel=1e-12, abs=1e-15
        )
    # The recorded diagnostics are the law's own Steps at the recorded states.
    law = qpsteer.laws.get("sr+null", **x_axis.params_for("sr+null"))
    for i in range(0, traj.t.size, 29):
        step = law.rates(x_axis.array, traj.theta[i], traj.hdot[i])
        np.testing.assert_array_equal(traj.theta_dot[i], step.theta_dot)
        assert traj.m[i] == step.m and traj.k[i] == step.k and traj.lam[i] == step.lam


@pytest.mark.parametrize("request_", [[1.0, 0.0, 0.0], "maneuver"])
def test_sampled_run_evaluates_the_law_once_per_sample(x_axis, request_):
    law = _Counting(**x_axis.params_for("sr"))
    traj = simulate(
        x_axis.array, law, x_axis if request_ == "maneuver" else request_, t_end=3.0, method="sampled"
    )
    assert traj.t.size == 301
    assert len(law.seen) == traj.t.size
    np.testing.assert_array_equal(np.array(law.seen), traj.theta)


def test_sampled_run_that_stops_evaluates_the_law_once_per_sample(x_axis):
    class CountingMP(qpsteer.laws.PseudoInverse):
        calls = 0

        def _step(self, array, theta, hdot):
            CountingMP.calls += 1
            return super()._step(array, theta, hdot)

    traj = simulate(x_axis.array, CountingMP(), x_axis, method="sampled")
    assert traj.status == "singular"
    assert CountingMP.calls == traj.t.size


def test_continuous_run_reuses_the_integrator_evaluations(x_axis):
    # Every output sample is a step end, where the integrator has evaluated the law already.
    law = _Counting(**x_axis.params_for("sr"))
    traj = simulate(x_axis.array, law, x_axis)
    assert traj.status == "success"
    evaluations = traj.meta["integrator_evaluations"]
    assert evaluations > 10 * traj.t.size
    assert len(law.seen) <= evaluations + 2
    seen = {th.tobytes() for th in law.seen}
    assert all(th.tobytes() in seen for th in traj.theta)


def test_continuous_run_over_segments_reuses_the_integrator_evaluations():
    man = qpsteer.load_maneuver("corner")
    law = _Counting()
    traj = simulate(man.array, law, man)
    assert traj.status == "success"
    assert len(law.seen) <= traj.meta["integrator_evaluations"] + 2 * (len(man.breakpoints()) + 1)


def test_callable_request_is_checked_at_every_sample(pyr):
    def request(t):
        return np.zeros(3) if t < 0.2 else np.zeros(2)

    # After the check at t = 0, a bad value ends the run "failed" with the named error (both methods).
    for method in ("continuous", "sampled"):
        traj = simulate(pyr, "sr", request, t_end=0.5, method=method)
        assert traj.status == "failed" and "hdot(0.2" in traj.message
        assert isinstance(traj.error, ShapeError)
        assert 0.19 <= traj.t[-1] < 0.2


def test_law_overriding_rates_is_called_through_rates(pyr):
    class Scaled(qpsteer.laws.PseudoInverse):
        def rates(self, array, theta, hdot):
            return super().rates(array, theta, 0.5 * np.asarray(hdot))

    for method in ("continuous", "sampled"):
        traj = simulate(pyr, Scaled(), [1.0, 0.0, 0.0], t_end=0.5, method=method)
        np.testing.assert_allclose(traj.h[-1], [0.25, 0.0, 0.0], atol=1e-4)


def test_stateful_qp_law_is_refused_under_the_continuous_method(pyr):
    # An acceleration limit is a limit between control steps; inside Runge-Kutta stages it would
    # limit one stage against another.
    law = qpsteer.laws.get("qp-sr", accel_limit=10.0)
    with pytest.raises(MethodError, match='method="sampled"'):
        qpsteer.simulate(pyr, law, [1, 0, 0], 1.0, method="continuous")
    with pytest.raises(ValueError):
        qpsteer.simulate(pyr, law, [1, 0, 0], 1.0, method="dop853")
    traj = qpsteer.simulate(pyr, law, [1, 0, 0], 1.0, method="sampled")
    assert traj.status == "success"
    assert 0.5 < traj.h[-1, 0] < 1.0  # the acceleration limit delays the spin-up


def test_any_stateful_law_is_refused_under_the_continuous_method(pyr):
    class Remembering(qpsteer.laws.SRInverse):
        stateful = True

    with pytest.raises(MethodError, match="stateful"):
        simulate(pyr, Remembering(), [1.0, 0.0, 0.0], t_end=0.5)
    assert simulate(pyr, Remembering(), [1.0, 0.0, 0.0], t_end=0.5, method="sampled").success
