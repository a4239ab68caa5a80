"""DSEA (Valk, Berry and Vallery 2018, Sec. V, Algorithms 1 and 2) against the published formulas.

The reference formulas here are transcribed from the paper and the authors' MATLAB with numpy's
dense linear algebra (an explicit 3 x 3 inverse, brute-force sign enumeration), independently of
the law's SVD-based kernel. Published values: sigma_min = 0.25, sigma_acc = 0.75, beta = 10,
d0 = 3 rad/s, k_tau = 0.5, tauref_max = 10 N m and tauref_min = 1e-3 N m on Mu = 10 N m s.
"""

import itertools
import math
import pickle

import numpy as np
import pytest
from conftest import assert_rates_split

import qpsteer
from qpsteer.errors import MagnitudeError, ParameterError
from qpsteer.laws.dsea import DSEA

SIGMA_MIN, SIGMA_ACC, BETA = 0.25, 0.75, 10.0
D0, KTAU = 3.0, 0.5
MU = 0.02 * 500.0  # J_W_h * Omega, N m s
TAU_MAX, TAU_MIN = 10.0 / MU, 1e-3 / MU  # 1/s, normalised by the rotor momentum


def alpha_of(sigma_m):
    return SIGMA_MIN**2 * math.exp(BETA * (SIGMA_MIN**2 - sigma_m**2))


def a_circ(A):
    """A° = A^T (A A^T + alpha u_m u_m^T)^-1, with an explicit inverse."""
    U, s, _ = np.linalg.svd(A)
    um = U[:, 2]
    return A.T @ np.linalg.inv(A @ A.T + alpha_of(s[2]) * np.outer(um, um))


def random_states(rng, count, n=4):
    return [rng.uniform(-np.pi, np.pi, n) for _ in range(count)]


def random_request(rng, size=None):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v) * (rng.uniform(0.2, 1.5) if size is None else size)


def unit_rotors(array, theta):
    return (array.R * np.cos(theta) + array.T * np.sin(theta)) / array.h0


def magnitudes(array, theta, hdot):
    """Valk's perturbation magnitude |gamma_dot_d,i| (zero for the saturated gimbals)."""
    tau = np.asarray(hdot) / array.h_ref
    A = array.jacobian(theta) / array.h_ref
    U, s, _ = np.linalg.svd(A)
    kappa = SIGMA_ACC**2 * np.exp(BETA * (SIGMA_ACC**2 - s**2))
    Z = np.diag(s**2 / (s**2 + kappa))
    M = U @ (np.eye(3) - Z) @ (np.eye(3) - Z) @ U.T
    H = unit_rotors(array, theta)
    nt = np.linalg.norm(tau)
    out = np.zeros(array.n)
    for i in range(array.n):
        hi = H[:, i] @ tau
        out[i] = (
            D0 * (nt / TAU_MAX) ** KTAU / (nt**3 + TAU_MIN**3) * min(hi, 0.0) ** 2 * math.sqrt(tau @ M @ tau)
        )
    return out


def escape_cost(array, theta, hdot, signs):
    """Algorithm 1's cost: the escape torque at the nearest reference-aligned singularity."""
    tau = np.asarray(hdot) / array.h_ref
    H = unit_rotors(array, theta)
    nt = np.linalg.norm(tau)
    total = np.zeros(3)
    for i in range(array.n):
        if H[:, i] @ tau < 0.0:
            g = array.gimbal_axes[i]
            f = -np.cross(g, tau)
            f = f / np.linalg.norm(f)
            delta = D0 * (nt / TAU_MAX) ** KTAU * nt / (nt**3 + TAU_MIN**3) * (tau @ tau - (g @ tau) ** 2)
            total += signs[i] * delta * f * array.h0[i] / array.h_ref
    return float(np.linalg.norm(total))


def elliptic_x_angles(array):
    """Gimbal angles of the elliptic singular state h = (2 cos beta, 0, 0): signs (+, -, +, +) along X."""
    u = np.array([1.0, 0.0, 0.0])
    theta = np.zeros(4)
    for i, eps in enumerate((1.0, -1.0, 1.0, 1.0)):
        g, r = array.gimbal_axes[i], array.rotor_axes[i]
        h = eps * np.cross(np.cross(g, u), g)
        h /= np.linalg.norm(h)
        theta[i] = math.atan2(h @ np.cross(g, r), h @ r)
    return theta


def test_published_defaults():
    law = DSEA()
    assert law.params() == {
        "d0": D0, "ktau": KTAU, "tauref_max": TAU_MAX, "tauref_min": TAU_MIN,
        "sigma_min": SIGMA_MIN, "sigma_acc": SIGMA_ACC, "beta": BETA,
    }  # fmt: skip
    assert law.stateful and not law.exact
    assert law.name == "dsea"


def test_equals_pseudoinverse_away_from_singularities_without_perturbation():
    """(a) d0 = 0: theta_dot = A° tau, and within alpha / (sigma_m^2 + alpha) of J^+ hdot."""
    rng = np.random.default_rng(1)
    array = qpsteer.pyramid()
    law = DSEA(d0=0.0)
    checked = 0
    for theta in random_states(rng, 400):
        A = array.jacobian(theta)
        s = np.linalg.svd(A, compute_uv=False)
        if s[2] < 0.9:
            continue
        hdot = random_request(rng)
        step = law.rates(array, theta, hdot)
        np.testing.assert_allclose(step.theta_dot, a_circ(A) @ hdot, rtol=1e-10, atol=1e-12)
        mp = np.linalg.pinv(A) @ hdot
        a = alpha_of(s[2])
        assert a < 5e-5
        assert np.linalg.norm(step.theta_dot - mp) <= a / (s[2] ** 2 + a) * np.linalg.norm(mp) * (1 + 1e-9)
        np.testing.assert_array_equal(step.null, 0.0)
        checked += 1
    assert checked > 30


def test_no_unsaturated_gimbal_means_no_perturbation():
    """(a) published d0: at zero angles every rotor is horizontal, so a Z request perturbs nothing."""
    array = qpsteer.pyramid()
    step = DSEA().rates(array, np.zeros(4), [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(step.extras["perturbation"], 0.0)
    np.testing.assert_allclose(
        step.theta_dot, a_circ(array.jacobian(np.zeros(4))) @ [0.0, 0.0, 1.0], atol=1e-12
    )


def test_rates_are_the_published_formula_with_perturbation():
    """theta_dot = A° tau + (I - A° A) gamma_dot_d, with |gamma_dot_d,i| Valk's magnitude."""
    rng = np.random.default_rng(2)
    array = qpsteer.pyramid()
    for theta in random_states(rng, 200):
        law = DSEA()
        hdot = random_request(rng)
        step = law.rates(array, theta, hdot)
        A = array.jacobian(theta)
        Ac = a_circ(A)
        d = step.extras["perturbation"]
        np.testing.assert_allclose(np.abs(d), magnitudes(array, theta, hdot), rtol=1e-10, atol=1e-14)
        expected = Ac @ hdot + (np.eye(4) - Ac @ A) @ d
        np.testing.assert_allclose(step.theta_dot, expected, rtol=1e-9, atol=1e-11)
        assert_rates_split(A, step)
        np.testing.assert_allclose(A @ step.null, 0.0, atol=1e-10)


def test_torque_error_lies_along_the_weakest_direction():
    """(b) U^T (hdot - J theta_dot) = (0, 0, alpha/(sigma_m^2+alpha) (u_m.tau - sigma_m v_m.d))."""
    rng = np.random.default_rng(3)
    array = qpsteer.pyramid(h0=2.5)
    for theta in random_states(rng, 200):
        law = DSEA()
        hdot = random_request(rng) * array.h_ref
        step = law.rates(array, theta, hdot)
        U, s, Vt = np.linalg.svd(array.jacobian(theta) / array.h_ref)
        err_u = U.T @ step.torque_error
        np.testing.assert_allclose(err_u[:2], 0.0, atol=1e-12 * array.h_ref)
        a = alpha_of(s[2])
        tau = hdot / array.h_ref
        expected = (
            array.h_ref * a / (s[2] ** 2 + a) * (U[:, 2] @ tau - s[2] * Vt[2] @ step.extras["perturbation"])
        )
        np.testing.assert_allclose(err_u[2], expected, rtol=1e-9, atol=1e-12 * array.h_ref)
        np.testing.assert_allclose(
            step.torque_error, hdot - array.jacobian(theta) @ step.theta_dot, atol=1e-12
        )


def unequal_pyramid():
    """The pyramid's axes with unequal rotors: the escape torques are weighted by h0_i / h_ref."""
    pyr = qpsteer.pyramid()
    return qpsteer.CMGArray(pyr.gimbal_axes, pyr.rotor_axes, [2.0, 0.5, 1.2, 0.8])


@pytest.mark.parametrize("array", [qpsteer.pyramid(), unequal_pyramid()], ids=["pyramid", "unequal-h0"])
def test_algorithm_1_minimises_the_escape_cost(array):
    """The first step's signs minimise the escape error over every sign set of the unsaturated gimbals."""
    rng = np.random.default_rng(4)
    for theta in random_states(rng, 200):
        hdot = random_request(rng) * array.h_ref
        step = DSEA().rates(array, theta, hdot)
        d = step.extras["perturbation"]
        unsat = [i for i in range(4) if unit_rotors(array, theta)[:, i] @ hdot < 0.0]
        signs = np.sign(d)
        assert [i for i in range(4) if signs[i] != 0] == unsat
        best = min(
            escape_cost(array, theta, hdot, dict(zip(unsat, combo)))
            for combo in itertools.product((-1.0, 1.0), repeat=len(unsat))
        )
        assert escape_cost(array, theta, hdot, signs) <= best + 1e-12


def test_algorithm_2_keeps_or_flips_relative_to_the_previous_perturbation():
    """Same unsaturated set and a cost change below tauref_min: the signs stay; else the closer of +-s."""
    rng = np.random.default_rng(5)
    array = qpsteer.pyramid()
    kept = switched = 0
    for theta in random_states(rng, 150):
        hdot = random_request(rng)
        law = DSEA()
        first = law.rates(array, theta, hdot).extras["perturbation"]
        theta2 = theta + rng.normal(scale=0.3, size=4)
        hdot2 = hdot + rng.normal(scale=0.3, size=3)
        second = law.rates(array, theta2, hdot2).extras["perturbation"]
        H2 = unit_rotors(array, theta2)
        unsat2 = [i for i in range(4) if H2[:, i] @ hdot2 < 0.0]
        if not unsat2:
            np.testing.assert_array_equal(second, 0.0)
            continue
        prev_signs = np.sign(first)
        combos = [dict(zip(unsat2, c)) for c in itertools.product((-1.0, 1.0), repeat=len(unsat2))]
        costs = [escape_cost(array, theta2, hdot2, c) for c in combos]
        best_cost = min(costs)
        same_set = [i for i in range(4) if prev_signs[i] != 0] == unsat2
        prev_cost = escape_cost(array, theta2, hdot2, prev_signs)
        if same_set and abs(best_cost - prev_cost) < TAU_MIN:
            np.testing.assert_array_equal(np.sign(second), prev_signs)
            kept += 1
        else:
            assert escape_cost(array, theta2, hdot2, np.sign(second)) <= best_cost + 1e-12
            np.testing.assert_allclose(
                np.abs(second), magnitudes(array, theta2, hdot2), rtol=1e-10, atol=1e-14
            )
            assert np.linalg.norm(second - first) <= np.linalg.norm(second + first) + 1e-15
            switched += 1
    assert kept > 5 and switched > 5


def test_repeated_state_keeps_its_directions_and_reset_forgets_them():
    array = qpsteer.pyramid()
    theta, hdot = np.array([0.3, -1.2, 2.0, 0.7]), np.array([0.2, -0.9, 0.4])
    law = DSEA()
    first = law.rates(array, theta, hdot)
    again = law.rates(array, theta, hdot)
    np.testing.assert_array_equal(first.theta_dot, again.theta_dot)
    law.reset()
    np.testing.assert_array_equal(law.rates(array, theta, hdot).theta_dot, first.theta_dot)


def test_escapes_the_elliptic_singularity_along_x():
    """(c) Valk's Fig. 5: from zero angles under hdot = (1, 0, 0), DSEA passes h_x = 2 cos(beta); mp stops."""
    man = qpsteer.load_maneuver("x_axis")
    cb2 = 2.0 * math.cos(math.radians(54.73))
    dsea = qpsteer.simulate(man.array, DSEA(), man, method="sampled")
    mp = qpsteer.simulate(man.array, qpsteer.laws.get("mp"), man, method="sampled")
    assert mp.status == "singular"
    assert mp.h[:, 0].max() <= cb2 + 1e-3
    assert dsea.status == "success"
    assert dsea.h[:, 0].max() > cb2 + 0.5
    assert dsea.h[-1, 0] > mp.h[:, 0].max() + 0.5
    assert np.all(np.isfinite(dsea.theta_dot))


def test_stateful_law_refuses_the_continuous_method():
    man = qpsteer.load_maneuver("x_axis")
    with pytest.raises(ValueError, match="sampled"):
        qpsteer.simulate(man.array, DSEA(), man)


def test_finite_rates_at_an_exactly_singular_state():
    """(d) At the elliptic singular state along X the damping alpha >= sigma_min^2 keeps A° regular."""
    array = qpsteer.pyramid()
    theta = elliptic_x_angles(array)
    np.testing.assert_allclose(array.momentum(theta), [2 * math.cos(math.radians(54.73)), 0, 0], atol=1e-12)
    s = np.linalg.svd(array.jacobian(theta), compute_uv=False)
    assert s[2] < 1e-12 * s[0]
    for hdot in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.3, -0.2, 0.9]):
        step = DSEA().rates(array, theta, hdot)
        assert step.singular and not step.fallback
        assert np.all(np.isfinite(step.theta_dot)) and np.all(np.isfinite(step.torque_error))
        assert step.k == pytest.approx(SIGMA_MIN**2 * math.exp(BETA * SIGMA_MIN**2), rel=1e-9)
        np.testing.assert_allclose(
            step.torque_error, hdot - array.jacobian(theta) @ step.theta_dot, atol=1e-12
        )
    # Along X the request is the singular direction: some gimbal is unsaturated and is perturbed.
    assert np.any(DSEA().rates(array, theta, [1.0, 0.0, 0.0]).extras["perturbation"] != 0.0)


def test_rank_one_jacobian_falls_back_with_finite_rates():
    """Gimbal axes z, z, x, x with rotors along +-x, +-z: every torque axis is along y at zero angles."""
    g = [[0, 0, 1], [0, 0, 1], [1, 0, 0], [1, 0, 0]]
    r = [[1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]]
    array = qpsteer.CMGArray(g, r, 1.0)
    assert np.linalg.matrix_rank(array.jacobian(np.zeros(4))) == 1
    for hdot in ([0.0, 1.0, 0.0], [1.0, 0.5, -0.3]):
        step = DSEA().rates(array, np.zeros(4), hdot)
        assert step.fallback and step.singular
        assert np.all(np.isfinite(step.theta_dot))
        assert_rates_split(array.jacobian(np.zeros(4)), step)


def test_ten_times_the_rotor_momentum_moves_the_same():
    rng = np.random.default_rng(6)
    unit, big = qpsteer.pyramid(h0=1.0), qpsteer.pyramid(h0=10.0)
    a, b = DSEA(), DSEA()
    for theta in random_states(rng, 50):
        hdot = random_request(rng)
        sa, sb = a.rates(unit, theta, hdot), b.rates(big, theta, 10.0 * hdot)
        np.testing.assert_allclose(sb.theta_dot, sa.theta_dot, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(sb.torque_error, 10.0 * sa.torque_error, rtol=1e-9, atol=1e-11)


def cone(n, beta_deg=54.73):
    beta = math.radians(beta_deg)
    az = 2 * np.pi * np.arange(n) / n
    g = np.stack([np.sin(beta) * np.cos(az), np.sin(beta) * np.sin(az), np.full(n, np.cos(beta))], axis=1)
    r = np.stack([-np.sin(az), np.cos(az), np.zeros(n)], axis=1)
    return qpsteer.CMGArray(g, r, 1.0)


def test_six_cmg_cone():
    """n = 6: the exhaustive search over 2^(k-1) sign sets still minimises the escape cost."""
    n = 6
    array = cone(n)
    rng = np.random.default_rng(7)
    for theta in random_states(rng, 40, n=6):
        hdot = random_request(rng)
        step = DSEA().rates(array, theta, hdot)
        A = array.jacobian(theta)
        Ac = a_circ(A)
        expected = Ac @ hdot + (np.eye(n) - Ac @ A) @ step.extras["perturbation"]
        np.testing.assert_allclose(step.theta_dot, expected, rtol=1e-9, atol=1e-11)
        signs = np.sign(step.extras["perturbation"])
        unsat = [i for i in range(n) if unit_rotors(array, theta)[:, i] @ hdot < 0.0]
        if unsat:
            best = min(
                escape_cost(array, theta, hdot, dict(zip(unsat, c)))
                for c in itertools.product((-1.0, 1.0), repeat=len(unsat))
            )
            assert escape_cost(array, theta, hdot, signs) <= best + 1e-12


def test_many_unsaturated_gimbals_use_the_greedy_search():
    """More than MAX_SEARCH_GIMBALS unsaturated gimbals: greedy signs, a status, finite published rates."""
    from qpsteer.laws.dsea import MAX_SEARCH_GIMBALS

    n = 2 * MAX_SEARCH_GIMBALS + 6
    array = cone(n)
    hdot = np.array([0.3, 0.2, 0.5])
    theta = np.array(
        [math.atan2(*(-hdot @ array.torque_axes[i], -hdot @ array.rotor_axes[i])) for i in range(n)]
    )
    assert sum(unit_rotors(array, theta)[:, i] @ hdot < 0.0 for i in range(n)) > MAX_SEARCH_GIMBALS
    step = DSEA().rates(array, theta, hdot)
    assert step.status == "greedy-directions" and step.fallback
    A = array.jacobian(theta)
    Ac = a_circ(A)
    expected = Ac @ hdot + (np.eye(n) - Ac @ A) @ step.extras["perturbation"]
    np.testing.assert_allclose(step.theta_dot, expected, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(
        np.abs(step.extras["perturbation"]), magnitudes(array, theta, hdot), rtol=1e-10
    )
    assert np.all(step.extras["perturbation"] != 0.0) and np.all(np.isfinite(step.theta_dot))


def test_pickles_with_its_state():
    """(e) A law in mid-run pickles (no module references in its state) and continues identically."""
    array = qpsteer.pyramid()
    law = DSEA()
    theta, hdot = np.array([0.1, 0.4, -0.3, 1.0]), np.array([0.7, -0.2, 0.1])
    law.rates(array, theta, hdot)
    copy = pickle.loads(pickle.dumps(law))
    theta2 = theta + 0.05
    np.testing.assert_array_equal(
        copy.rates(array, theta2, hdot).theta_dot, law.rates(array, theta2, hdot).theta_dot
    )
    assert repr(copy) == repr(law)


@pytest.mark.parametrize(
    ("name", "value"),
    [("d0", -1.0), ("ktau", -0.1), ("tauref_max", 0.0), ("tauref_min", 0.0), ("sigma_min", 0.0),
     ("sigma_acc", -1.0), ("beta", float("nan")), ("beta", 1e6), ("d0", "3"), ("beta", True)],
)  # fmt: skip
def test_bad_parameters_raise(name, value):
    with pytest.raises(ParameterError, match=name if name != "beta" or value != 1e6 else "overflow"):
        DSEA(**{name: value})


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"sigma_min": 1e308}, "schedules overflow"),  # was an OverflowError from sigma**2
        ({"sigma_acc": 1e200, "beta": 0.0}, "schedules overflow"),  # sigma**2 alone overflows
        ({"sigma_acc": 30.0, "beta": 0.0}, None),  # ln(900) is far from 700: accepted
        ({"tauref_min": 1e-13}, "tauref_min must be >= 1e-12"),  # its cube underflows
        ({"tauref_max": 1e-5}, "tauref_min .* must be <= tauref_max"),  # default tauref_min 1e-4
        ({"tauref_max": 1e-320}, "tauref_min .* must be <= tauref_max"),  # was NaN rates
        ({"d0": 1e308}, r"d0 \* \(1e\+12 / tauref_max\)\*\*ktau"),  # was NaN rates, then OverflowError
        ({"ktau": 1e308}, "request-size factor"),  # was an OverflowError
        ({"ktau": 12.4}, None),  # 3 * (1e12)**12.4 = 3e148: accepted
        ({"ktau": 12.6}, "perturbation at the largest request"),
        ({"d0": 0.0, "ktau": 20.0}, None),  # (1e12)**20 = 1e240 is finite, and d0 = 0 zeroes it
        ({"d0": 0.0, "ktau": 1e308}, "request-size factor"),  # the power itself overflows
    ],
)
def test_parameters_whose_formulas_would_overflow_raise(params, match):
    array = qpsteer.pyramid()
    if match is not None:
        with pytest.raises(ParameterError, match=match):
            DSEA(**params)
        return
    law = DSEA(**params)
    for theta, hdot in [(np.zeros(4), [0.3, 0.2, 0.1]), (np.array([0.5, -1.0, 2.0, 0.1]), [1e12, 0.0, 0.0])]:
        assert np.all(np.isfinite(law.rates(array, theta, hdot).theta_dot))


def test_huge_request_raises_magnitude_error():
    with pytest.raises(MagnitudeError):
        DSEA().rates(qpsteer.pyramid(), np.zeros(4), [1e13, 0.0, 0.0])


def test_zero_request():
    step = DSEA().rates(qpsteer.pyramid(), np.zeros(4), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(step.theta_dot, 0.0)


def test_alpha_is_the_published_schedule_and_negligible_away_from_singular_states():
    import measures  # what docs/laws.md quotes

    law = DSEA()
    assert law.sigma_min == 0.25 and law.beta == 10.0
    assert measures.dsea_alpha("0") == pytest.approx(0.25**2 * math.exp(10.0 * 0.25**2), rel=1e-15)
    assert measures.dsea_alpha("0.9") == pytest.approx(0.0625 * math.exp(10.0 * (0.0625 - 0.81)), rel=1e-15)
    assert measures.dsea_alpha("0.9") < 1e-3 * measures.dsea_alpha("0")  # exp(-beta 0.81) = 3e-4
