"""The steering-law canon: time in the protocol, GSR, o-DSR, SDA, local gradient, weights, normalisation.

Each law is checked against a direct numpy transcription of its published formula (at random states,
times and requests), against finite differences, or against a property the mathematics guarantees.
"""

import math

import numpy as np
import pytest
from conftest import elliptic_angles, six_cmg_array

import qpsteer
from qpsteer import laws
from qpsteer.errors import ParameterError, ShapeError
from qpsteer.laws import GradientNull, SteeringLaw, Step
from qpsteer.laws.base import finish_step

NEW_LAWS = ("gsr", "o-dsr", "sda", "lg", "sr+lg")
CLOSED_FORM = ("mp", "sr", "null", "sr+null", *NEW_LAWS)


def cone6(h0: float) -> qpsteer.CMGArray:
    """The six-CMG array of ``six_cmg_array()`` with rotor momentum ``h0``."""
    base = six_cmg_array()
    return qpsteer.CMGArray(base.gimbal_axes, base.rotor_axes, h0)


def random_states(rng, n, count=20):
    return [rng.uniform(-math.pi, math.pi, n) for _ in range(count)]


def wie_E(t, eps0=0.01, omega=math.pi / 2, phases=(0.0, math.pi / 2, math.pi)):
    e1, e2, e3 = (eps0 * math.sin(omega * t + p) for p in phases)
    return np.array([[1.0, e3, e2], [e3, 1.0, e1], [e2, e1, 1.0]])


def rel_close(a, b, tol=1e-12):
    scale = max(float(np.linalg.norm(b)), 1e-300)
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b))) <= tol * scale


# --- 1. time in the protocol -------------------------------------------------------------------


class Clock(SteeringLaw):
    """A timed test law: gimbal 1 turns at cos(t), the others rest; it records every t it sees."""

    timed = True

    def __init__(self):
        self.seen = []

    def _step(self, array, theta, hdot):
        return self._step_at(array, theta, hdot, 0.0)

    def _step_at(self, array, theta, hdot, t):
        self.seen.append(t)
        rates = [math.cos(t)] + [0.0] * (array.n - 1)
        return finish_step(array.state(theta), hdot, rates, [0.0] * array.n, 0.0, 0.0, False)


def test_rates_takes_t_and_untimed_laws_ignore_it(pyr, rng):
    th, hd = rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 3)
    for name in ("mp", "sr", "null", "sr+null", "sda", "lg", "sr+lg"):
        law = laws.get(name)
        assert not law.timed
        a, b = law.rates(pyr, th, hd), law.rates(pyr, th, hd, t=12.3)
        assert np.array_equal(a.theta_dot, b.theta_dot)
    for name in ("gsr", "o-dsr"):
        assert laws.get(name).timed
    with pytest.raises(ParameterError):
        laws.get("gsr").rates(pyr, th, hd, t=float("nan"))
    with pytest.raises(ParameterError):
        laws.get("mp").rates(pyr, th, hd, t="1.0")


def test_sampled_simulation_passes_the_sample_times(pyr):
    law = Clock()
    traj = qpsteer.simulate(pyr, law, [0.0, 0.0, 0.0], 0.5, dt=0.05, method="sampled")
    assert traj.status == "success"
    assert np.allclose(law.seen, traj.t, rtol=0, atol=1e-15)
    # Zero-order hold of cos(t): theta_1(t_k) = dt * sum_{j<k} cos(t_j).
    expected = np.concatenate([[0.0], np.cumsum(0.05 * np.cos(traj.t[:-1]))])
    assert np.allclose(traj.theta[:, 0], expected, rtol=0, atol=1e-12)


def test_continuous_simulation_passes_the_stage_times(pyr):
    law = Clock()
    traj = qpsteer.simulate(pyr, law, [0.0, 0.0, 0.0], 2.0, dt=0.1, rtol=1e-10, atol=1e-12)
    assert traj.status == "success"
    # The integrator saw times other than the outputs (its stages), all inside [0, t_end] ...
    seen = np.array(law.seen)
    assert seen.min() >= 0.0 and seen.max() <= 2.0
    assert len(np.unique(seen)) > len(traj.t)
    # ... and integrated theta_1' = cos(t): theta_1(t) = sin(t), which only holds if t is the stage time.
    assert np.allclose(traj.theta[:, 0], np.sin(traj.t), rtol=0, atol=1e-8)


# --- 2. GSR --------------------------------------------------------------------------------------


def gsr_direct(J, hdot, t, h_ref, lam0=0.01, mu=10.0):
    Jn, hn = J / h_ref, hdot / h_ref
    lam = lam0 * math.exp(-mu * np.linalg.det(Jn @ Jn.T))
    return Jn.T @ np.linalg.inv(Jn @ Jn.T + lam * wie_E(t)) @ hn


@pytest.mark.parametrize("array", [qpsteer.pyramid(), qpsteer.pyramid(70.0, h0=3.7), six_cmg_array()])
def test_gsr_equals_the_published_formula(array, rng):
    law = laws.get("gsr")
    for th in random_states(rng, array.n):
        t = float(rng.uniform(0.0, 20.0))
        hd = rng.uniform(-1, 1, 3) * array.h_ref
        got = law.rates(array, th, hd, t=t).theta_dot
        assert rel_close(got, gsr_direct(array.jacobian(th), hd, t, array.h_ref))


def test_gsr_at_an_exact_singular_state_gives_finite_rates_and_torque(pyr):
    th = elliptic_angles(pyr)
    assert pyr.state(th).m < 1e-12
    law = laws.get("gsr")
    for t in np.linspace(0.0, 4.0, 9):
        step = law.rates(pyr, th, [1.0, 0.0, 0.0], t=float(t))
        assert np.all(np.isfinite(step.theta_dot))
        # The dither turns a request along the singular direction into torque across it.
        assert np.linalg.norm(pyr.jacobian(th) @ step.theta_dot) > 1e-3
    # The plain SR inverse at the same state produces (almost) none.
    sr = laws.get("sr").rates(pyr, th, [1.0, 0.0, 0.0])
    assert np.linalg.norm(pyr.jacobian(th) @ sr.theta_dot) < 1e-10


def test_gsr_leaves_the_x_axis_elliptic_singularity_where_sr_stays():
    man = qpsteer.load_maneuver("x_axis")
    sr = qpsteer.simulate(man.array, laws.get("sr"), man)
    gsr = qpsteer.simulate(man.array, laws.get("gsr"), man)
    h_sing = 2 * math.cos(math.radians(54.73))
    assert sr.status == gsr.status == "success"
    assert abs(sr.h[-1, 0] - h_sing) < 1e-3
    assert gsr.h[-1, 0] > h_sing + 0.2


def test_gsr_rejects_bad_parameters():
    for bad in ({"lam0": 0.0}, {"mu": -1.0}, {"eps0": 0.5}, {"omega": float("inf")}, {"phases": (0.0, 1.0)}):
        with pytest.raises(ParameterError):
            laws.get("gsr", **bad)


# --- 3. o-DSR ------------------------------------------------------------------------------------


def odsr_direct(J, hdot, t, h_ref, weights, lam0=0.01, mu=10.0):
    Jn, hn = J / h_ref, hdot / h_ref
    n = J.shape[1]
    lam = lam0 * math.exp(-mu * np.linalg.det(Jn @ Jn.T))
    W = np.diag(weights) + lam * (np.ones((n, n)) - np.eye(n))
    return W @ Jn.T @ np.linalg.inv(Jn @ W @ Jn.T + lam * wie_E(t)) @ hn


@pytest.mark.parametrize("weights", [None, (0.001, 0.1, 0.1, 0.1), "random"])
def test_odsr_equals_the_published_formula(weights, rng):
    array = qpsteer.pyramid(h0=2.5)
    w = tuple(rng.uniform(0.2, 2.0, 4)) if weights == "random" else weights
    law = laws.get("o-dsr", weights=w)
    for th in random_states(rng, 4):
        t = float(rng.uniform(0.0, 20.0))
        hd = rng.uniform(-1, 1, 3) * array.h_ref
        step = law.rates(array, th, hd, t=t)
        assert not step.fallback
        direct = odsr_direct(array.jacobian(th), hd, t, array.h_ref, (1.0,) * 4 if w is None else w)
        assert rel_close(step.theta_dot, direct)


def test_odsr_falls_back_to_gsr_and_says_so(pyr, rng, monkeypatch):
    from qpsteer.laws import odsr

    # Every system counts as ill-conditioned: the step is then GSR's (W = I), flagged.
    monkeypatch.setattr(odsr, "RCOND_FALLBACK", 2.0)
    th, hd = rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 3)
    step = laws.get("o-dsr", weights=(0.001, 0.1, 0.1, 0.1)).rates(pyr, th, hd, t=0.3)
    assert step.fallback
    assert rel_close(step.theta_dot, gsr_direct(pyr.jacobian(th), hd, 0.3, 1.0))


def test_odsr_weights_must_match_the_array(pyr):
    with pytest.raises(ShapeError):
        laws.get("o-dsr", weights=(1.0, 1.0, 1.0)).rates(pyr, np.zeros(4), [1.0, 0.0, 0.0])
    with pytest.raises(ParameterError):
        laws.get("o-dsr", weights=(1.0, -1.0, 1.0, 1.0))


# --- 4. SDA --------------------------------------------------------------------------------------


@pytest.mark.parametrize("array", [qpsteer.pyramid(), qpsteer.pyramid(h0=4.0), six_cmg_array()])
def test_sda_differs_from_mp_only_along_the_smallest_singular_direction(array, rng):
    sda, mp = laws.get("sda"), laws.get("mp")
    for th in random_states(rng, array.n):
        hd = rng.uniform(-1, 1, 3) * array.h_ref
        J = array.jacobian(th)
        U, s, Vt = np.linalg.svd(J)
        diff = Vt @ (sda.rates(array, th, hd).theta_dot - mp.rates(array, th, hd).theta_dot)
        scale = np.linalg.norm(hd) / s[2]
        assert np.all(np.abs(np.delete(diff, 2)) <= 1e-10 * scale)
        # The third component: (s3 / (s3^2 + lam h^2) - 1 / s3) u3 . hdot.
        lam = 0.01 * array.h_ref**2
        expected = (s[2] / (s[2] ** 2 + lam) - 1.0 / s[2]) * (U[:, 2] @ hd)
        assert abs(diff[2] - expected) <= 1e-10 * scale


def test_sda_at_an_exact_singular_state(pyr):
    th = elliptic_angles(pyr)
    step = laws.get("sda").rates(pyr, th, [1.0, 0.3, -0.2])
    assert np.all(np.isfinite(step.theta_dot))
    # The request's components across the singular direction (x) are met; along it there is none.
    torque = pyr.jacobian(th) @ step.theta_dot
    assert np.allclose(torque[1:], [0.3, -0.2], atol=1e-9)
    assert abs(torque[0]) < 1e-9


# --- 5. local gradient null motion ---------------------------------------------------------------


def m_norm(array, th):
    J = array.jacobian(th) / array.h_ref
    return math.sqrt(max(np.linalg.det(J @ J.T), 0.0))


@pytest.mark.parametrize("array", [qpsteer.pyramid(), qpsteer.pyramid(h0=3.0), six_cmg_array()])
def test_gradient_matches_finite_differences(array, rng):
    null = GradientNull()
    for th in random_states(rng, array.n, 10):
        g = np.array(null.gradient(array.state(th)))
        eps = 1e-6
        fd = [
            (m_norm(array, th + eps * e) - m_norm(array, th - eps * e)) / (2 * eps) for e in np.eye(array.n)
        ]
        assert np.allclose(g, fd, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("name", ["lg", "sr+lg"])
@pytest.mark.parametrize("array", [qpsteer.pyramid(), six_cmg_array()])
def test_lg_null_motion_increases_m(name, array, rng):
    law = laws.get(name)
    grown = 0
    for th in random_states(rng, array.n):
        step = law.rates(array, th, rng.uniform(-1, 1, 3))
        J = array.jacobian(th)
        assert np.linalg.norm(J @ step.null) <= 1e-12 * max(1.0, np.linalg.norm(step.null))
        grad = np.array(GradientNull().gradient(array.state(th)))
        assert grad @ step.null >= -1e-15
        size = np.linalg.norm(step.null)
        if size > 1e-6:
            h = 1e-5 / size
            assert m_norm(array, th + h * step.null) > m_norm(array, th - h * step.null)
            grown += 1
    assert grown >= 15


def test_lg_runs_on_a_six_cmg_array():
    array = six_cmg_array()
    for name in ("lg", "sr+lg"):
        traj = qpsteer.simulate(array, laws.get(name), [1.0, 0.0, 0.0], 1.0)
        assert traj.status == "success"
        assert np.all(np.isfinite(traj.theta_dot))
        assert np.max(np.linalg.norm(traj.theta_dot_null, axis=1)) > 1e-3
        # The null motion is in the null space of J along the whole run.
        J = array.jacobian(traj.theta)
        assert np.max(np.linalg.norm(np.einsum("kij,kj->ki", J, traj.theta_dot_null), axis=1)) < 1e-10


def test_lg_null_motion_is_zero_at_an_exact_singular_state(pyr):
    th = elliptic_angles(pyr)
    step = laws.get("lg").rates(pyr, th, [1.0, 0.0, 0.0])
    assert np.all(np.isfinite(step.theta_dot))
    assert np.linalg.norm(step.null) < 1e-6


def test_nondirectional_null_points_at_lg_for_other_arrays():
    with pytest.raises(ParameterError, match='"lg"'):
        laws.get("null").rates(six_cmg_array(), np.zeros(6), [1.0, 0.0, 0.0])


# --- 6. weights on the SR inverse ----------------------------------------------------------------


@pytest.mark.parametrize("array", [qpsteer.pyramid(), qpsteer.pyramid(h0=5.0), six_cmg_array()])
def test_weighted_sr_equals_the_weighted_minimum_norm_formula(array, rng):
    w = rng.uniform(0.1, 3.0, array.n)
    states = random_states(rng, array.n, 30)
    m_cr = float(np.median([m_norm(array, th) for th in states]))  # half the states get k > 0
    law = laws.get("sr", weights=tuple(w), m_cr=m_cr)
    ks = set()
    for th in states:
        hd = rng.uniform(-1, 1, 3) * array.h_ref
        J = array.jacobian(th)
        m_n = m_norm(array, th)
        k = laws.sr_gain(m_n, 0.1, 0.2, m_cr)
        ks.add(k > 0)
        W = np.diag(w)
        direct = W @ J.T @ np.linalg.solve(J @ W @ J.T + k * array.h_ref**2 * np.eye(3), hd)
        step = law.rates(array, th, hd)
        assert step.k == pytest.approx(k, rel=1e-12)  # m from the cofactor here, from det(J J^T) there
        assert rel_close(step.theta_dot, direct, 1e-11)
    assert ks == {True, False}


def test_unit_weights_are_the_unweighted_sr(pyr, rng):
    a, b = laws.get("sr", weights=(1.0,) * 4), laws.get("sr")
    for th in random_states(rng, 4, 10):
        hd = rng.uniform(-1, 1, 3)
        assert rel_close(a.rates(pyr, th, hd).theta_dot, b.rates(pyr, th, hd).theta_dot, 1e-12)


def test_weighted_pseudoinverse_at_an_exact_singular_state(pyr):
    law = laws.get("sr", weights=(1.0, 2.0, 3.0, 4.0), m_cr=0.0)
    step = law.rates(pyr, elliptic_angles(pyr), [1.0, 0.0, 0.0])
    assert np.all(np.isfinite(step.theta_dot))
    assert step.singular


def test_weights_are_checked(pyr):
    with pytest.raises(ParameterError):
        laws.get("sr", weights=(1.0, 0.0, 1.0, 1.0))
    with pytest.raises(ParameterError):
        laws.get("sr", weights="1111")
    with pytest.raises(ShapeError):
        laws.get("sr", weights=(1.0,) * 5).rates(pyr, np.zeros(4), [1.0, 0.0, 0.0])


# --- 7. normalised parameters --------------------------------------------------------------------

SCALED_VARIANTS = [(name, {}) for name in CLOSED_FORM] + [
    ("null", {"normalize": True}),
    ("sr+null", {"normalize": True}),
    ("sr", {"weights": (0.5, 1.0, 2.0, 1.5)}),
    ("o-dsr", {"weights": (0.001, 0.1, 0.1, 0.1)}),
]


@pytest.mark.parametrize(("name", "params"), SCALED_VARIANTS)
def test_ten_times_the_momentum_under_ten_times_the_request_moves_the_same(name, params, rng):
    small, big = qpsteer.pyramid(h0=1.0), qpsteer.pyramid(h0=10.0)
    law = laws.get(name, **params)
    states = random_states(rng, 4, 25)
    # Near-singular states too, where the SR schedule and the null gains act.
    states += [elliptic_angles(small) + rng.normal(0.0, 1e-2, 4) for _ in range(5)]
    for th in states:
        hd = rng.uniform(-1, 1, 3)
        t = float(rng.uniform(0.0, 10.0))
        a = law.rates(small, th, hd, t=t)
        b = law.rates(big, th, 10.0 * hd, t=t)
        assert rel_close(b.theta_dot, a.theta_dot)
        assert b.k == pytest.approx(a.k, rel=1e-12, abs=1e-300)
        assert b.lam == pytest.approx(a.lam, rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("name", ["mp", "sr", "gsr", "o-dsr", "sda", "lg", "sr+lg"])
def test_scaling_on_a_six_cmg_array(name, rng):
    law = laws.get(name)
    for th in random_states(rng, 6, 10):
        hd = rng.uniform(-1, 1, 3)
        a = law.rates(cone6(1.0), th, hd, t=0.4)
        b = law.rates(cone6(10.0), th, 10.0 * hd, t=0.4)
        assert rel_close(b.theta_dot, a.theta_dot)


def test_the_sr_schedule_acts_on_a_ten_unit_array():
    big = qpsteer.pyramid(h0=10.0)
    th = elliptic_angles(qpsteer.pyramid()) + 0.05
    step = laws.get("sr").rates(big, th, [10.0, 0.0, 0.0])
    assert step.m > 1.0  # the physical measure is above m_cr = 1 ...
    assert step.k > 0.0  # ... but the normalised one is not: the schedule acts


# --- registry --------------------------------------------------------------------------------------


def test_new_laws_are_registered_and_described():
    for name in NEW_LAWS:
        assert name in laws.available()
        assert name in laws.DESCRIPTIONS
        assert f'``"{name}"``' in laws.__doc__
        assert laws.get(name).name == name
    assert laws.parameters("gsr") == ["lam0", "mu", "eps0", "omega", "phases"]
    assert laws.parameters("o-dsr") == ["lam0", "mu", "eps0", "omega", "phases", "weights"]
    assert laws.parameters("sda") == ["lam"]
    assert laws.parameters("lg") == ["gamma"]
    assert laws.parameters("sr+lg") == ["k0", "k_max", "m_cr", "gamma"]
    assert "weights" in laws.parameters("sr")
    assert laws.COMPARISON_LAWS == ("mp", "sr", "null", "sr+null", "qp-sr", "qp-sr+null")


@pytest.mark.parametrize("name", NEW_LAWS)
def test_new_laws_are_finite_at_exact_singular_states(name, pyr, rng):
    law = laws.get(name)
    th = elliptic_angles(pyr)
    for _ in range(5):
        step = law.rates(pyr, th, rng.uniform(-1, 1, 3), t=float(rng.uniform(0, 5)))
        assert isinstance(step, Step)
        assert np.all(np.isfinite(step.theta_dot)) and np.all(np.isfinite(step.torque_error))
