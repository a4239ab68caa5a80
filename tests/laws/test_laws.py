import math

import numpy as np
import pytest
from conftest import elliptic_angles, six_cmg_array

import qpsteer
from qpsteer import laws
from qpsteer.errors import (
    NonFiniteError,
    ParameterError,
    QpsteerError,
    ShapeError,
    UnknownKeywordError,
    UnknownNameError,
)
from qpsteer.laws import NondirectionalNull, PseudoInverse, SRInverse, sr_gain
from qpsteer.model.singularity import null_vector, singularity_measure


def test_registry_names():
    names = laws.available()
    for name in ("mp", "sr", "null", "sr+null", "qp-sr", "qp-sr+null", "extended-jacobian"):
        assert name in names
    for name in ("mp", "sr", "null", "sr+null"):
        assert laws.get(name).name == name


def test_unknown_law_lists_valid_names():
    with pytest.raises(UnknownNameError, match="sr\\+null") as info:
        laws.get("sr-null")
    assert isinstance(info.value, ValueError)


def test_misspelled_parameter():
    with pytest.raises(UnknownKeywordError, match="k_max"):
        laws.get("sr", kmax=0.3)
    with pytest.raises(TypeError):
        laws.get("null", lam=2.0)


@pytest.mark.parametrize(
    "kwargs", [{"k0": -0.1}, {"k_max": 0.0}, {"k_max": float("nan")}, {"m_cr": -1.0}, {"k0": "a"}]
)
def test_bad_sr_parameters(kwargs):
    with pytest.raises(ParameterError):
        SRInverse(**kwargs)


@pytest.mark.parametrize(
    ("name", "key", "largest"), [("o-dsr", "lam0", 1e12), ("extended-jacobian", "correction", 1e12)]
)
def test_a_gain_whose_products_would_overflow_is_refused_and_the_largest_accepted_stays_finite(
    pyr, name, key, largest
):
    # 1e308 gave numpy's LinAlgError (o-dsr: J W J^T overflowed) or NaN rates (the extended Jacobian)
    with pytest.raises(ParameterError, match=rf"{key} must be <= 1e\+12"):
        laws.get(name, **{key: 1e308})
    with pytest.raises(ParameterError, match=key):
        laws.get(name, **{key: 2e12})
    law = laws.get(name, **{key: largest})
    for theta, hdot in [(np.zeros(4), [0.3, 0.2, 0.1]), (np.array([0.5, -1.0, 2.0, 0.1]), [1.0, 0.0, 0.0])]:
        assert np.all(np.isfinite(law.rates(pyr, theta, np.array(hdot)).theta_dot))


def test_an_extended_jacobian_rcond_of_1_or_more_is_refused(pyr):
    # every singular value is below rcond times the largest: it returned zero rates on every state
    for rcond in (1.0, 1e12, 1e308):
        with pytest.raises(ParameterError, match=r"rcond must be < 1"):
            laws.get("extended-jacobian", rcond=rcond)
    step = laws.get("extended-jacobian", rcond=0.5).rates(
        pyr, np.array([0.5, -1.0, 2.0, 0.1]), np.array([1.0, 0, 0])
    )
    assert np.all(np.isfinite(step.theta_dot))


def test_bad_null_parameters():
    with pytest.raises(ParameterError):
        NondirectionalNull(lam_max=0.0)
    with pytest.raises(ParameterError):
        PseudoInverse(null="yes")


def test_pinv_matches_numpy(pyr, rng):
    law = PseudoInverse()
    for _ in range(30):
        th = rng.uniform(-3, 3, 4)
        hd = rng.normal(size=3)
        step = law.rates(pyr, th, hd)
        J = pyr.jacobian(th)
        np.testing.assert_allclose(step.theta_dot, np.linalg.pinv(J) @ hd, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(step.torque_error, 0.0, atol=1e-12)
        assert step.k == 0.0 and not step.singular


def test_sr_matches_formula(pyr, rng):
    law = SRInverse()
    for _ in range(30):
        th = rng.uniform(-3, 3, 4)
        hd = rng.normal(size=3)
        J = pyr.jacobian(th)
        m = singularity_measure(J)
        k = 0.0 if m > 1.0 else min(0.1 / m, 0.2)
        step = law.rates(pyr, th, hd)
        assert step.k == pytest.approx(k)
        expected = J.T @ np.linalg.solve(J @ J.T + k * np.eye(3), hd)
        np.testing.assert_allclose(step.theta_dot, expected, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(step.torque_error, hd - J @ step.theta_dot, atol=1e-12)
        # SR torque error is k (J J^T + k I)^-1 hdot.
        np.testing.assert_allclose(
            step.torque_error, k * np.linalg.solve(J @ J.T + k * np.eye(3), hd), atol=1e-12
        )


def test_sr_schedule():
    assert sr_gain(1.5) == 0.0
    assert sr_gain(1.0) == pytest.approx(0.1)  # k0 / m at m = m_cr (m > m_cr is strict)
    assert sr_gain(0.6) == pytest.approx(0.1 / 0.6)
    assert sr_gain(0.5) == pytest.approx(0.2)
    assert sr_gain(0.1) == 0.2
    assert sr_gain(0.0) == 0.2


def test_null_gain_schedule():
    null = NondirectionalNull(3.0)
    assert null.gain(1.0) == 1.0
    assert null.gain(1.1) == pytest.approx(1.1**6)
    assert null.gain(1.25) == 3.0  # 1.25^6 = 3.8 capped
    assert null.gain(0.9) == pytest.approx(0.9**-6)
    assert null.gain(0.5) == 3.0
    assert null.gain(1e-200) == 3.0
    assert null.gain(0.0) == 3.0


@pytest.mark.parametrize("normalize", [False, True])
def test_null_law_is_eq5(pyr, rng, normalize):
    # eq. (5) as printed: lambda(m) n with |n| = m (default); normalize=True: lambda(m) n / m.
    law = laws.get("null", normalize=normalize)
    assert law.null.normalize is normalize
    for _ in range(20):
        th = rng.uniform(-3, 3, 4)
        hd = rng.normal(size=3)
        J = pyr.jacobian(th)
        n = null_vector(J)
        m = singularity_measure(J)
        lam = min(m**6 if m >= 1 else m**-6, 3.0)
        step = law.rates(pyr, th, hd)
        assert np.linalg.norm(n) == pytest.approx(m)
        np.testing.assert_allclose(step.null, lam * n / m if normalize else lam * n, atol=1e-12)
        np.testing.assert_allclose(step.particular, np.linalg.pinv(J) @ hd, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(J @ step.null, 0.0, atol=1e-12)
        np.testing.assert_allclose(J @ step.theta_dot, hd, atol=1e-12)  # the request, exactly
        assert np.linalg.norm(step.null) == pytest.approx(lam if normalize else lam * m)
        assert step.lam == pytest.approx(lam)


def test_sr_null_combines(pyr, rng):
    th = rng.uniform(-3, 3, 4)
    hd = rng.normal(size=3)
    a = laws.get("sr+null").rates(pyr, th, hd)
    b = laws.get("sr").rates(pyr, th, hd)
    c = laws.get("null").rates(pyr, th, hd)
    np.testing.assert_allclose(a.particular, b.particular)
    np.testing.assert_allclose(a.null, c.null)


def test_pinv_at_exact_singularity_is_finite_and_flagged(pyr):
    th = elliptic_angles(pyr)
    # Make it exactly singular to working precision: move onto the singular surface.
    law = PseudoInverse()
    step = law.rates(pyr, th, [1.0, 0.0, 0.0])
    assert np.all(np.isfinite(step.theta_dot))
    # The request is along the singular direction: either flagged or huge-but-finite.
    assert step.singular or np.max(np.abs(step.theta_dot)) > 10
    # A rank-deficient array (all gimbal axes equal to z, so no torque along z).
    flat = qpsteer.CMGArray(np.tile([0, 0, 1.0], (4, 1)), [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    s2 = law.rates(flat, np.zeros(4), [0.0, 0.0, 1.0])
    assert s2.singular
    assert np.all(np.isfinite(s2.theta_dot))
    np.testing.assert_allclose(s2.torque_error, [0, 0, 1.0], atol=1e-12)
    s3 = laws.get("sr+null").rates(flat, np.zeros(4), [1.0, 0.0, 1.0])
    assert np.all(np.isfinite(s3.theta_dot)) and s3.m == 0.0 and s3.k == 0.2


def test_sr_at_singularity_trapped_along_singular_direction(pyr):
    # Eq. (11): with the request along the singular direction the SR rates are sigma/(sigma^2+k) v, ~0.
    th = elliptic_angles(pyr)
    J = pyr.jacobian(th)
    u, s, _ = np.linalg.svd(J)
    step = SRInverse().rates(pyr, th, u[:, -1])
    assert np.linalg.norm(step.theta_dot) == pytest.approx(s[-1] / (s[-1] ** 2 + 0.2), rel=1e-6)
    assert np.linalg.norm(step.theta_dot) < 1e-3


def test_null_needs_four_cmgs(rng):
    arr = six_cmg_array()
    with pytest.raises(ParameterError, match="4 CMGs"):
        laws.get("null").rates(arr, np.zeros(6), [1.0, 0, 0])
    step = laws.get("sr").rates(arr, rng.uniform(-1, 1, 6), [1.0, 0, 0])
    assert step.theta_dot.shape == (6,)
    J = arr.jacobian(np.zeros(6))
    step = laws.get("mp").rates(arr, np.zeros(6), [0.3, 0.2, 0.1])
    np.testing.assert_allclose(step.theta_dot, np.linalg.pinv(J) @ [0.3, 0.2, 0.1], atol=1e-12)


@pytest.mark.parametrize("name", ["mp", "sr", "null", "sr+null"])
def test_bad_inputs(pyr, name):
    law = laws.get(name)
    with pytest.raises(ShapeError, match=r"\(4,\)"):
        law.rates(pyr, np.zeros(3), [1.0, 0, 0])
    with pytest.raises(ShapeError, match=r"\(3,\)"):
        law.rates(pyr, np.zeros(4), [1.0, 0])
    with pytest.raises(NonFiniteError):
        law.rates(pyr, np.zeros(4), [np.nan, 0, 0])
    with pytest.raises(NonFiniteError):
        law.rates(pyr, [0, 0, np.inf, 0], [1.0, 0, 0])
    with pytest.raises(ShapeError):
        law.rates(pyr, np.zeros(4), "x")
    with pytest.raises(QpsteerError):
        law.rates(pyr, np.zeros(4), [1.0, 0, -np.inf])


def test_step_is_frozen(pyr):
    step = laws.get("sr").rates(pyr, np.zeros(4), [1.0, 0, 0])
    with pytest.raises(AttributeError):
        step.m = 3.0  # type: ignore[misc]
    assert step.status == "closed-form" and step.fallback is False
    assert math.isclose(step.m, 4 * math.cos(math.radians(54.73)) ** 2 * math.sin(math.radians(54.73)))


def test_register_and_unregister_give_back_what_was_there():
    assert "a-test-law" not in laws.available()
    assert laws.register("a-test-law", laws.PseudoInverse) is None
    assert type(laws.get("a-test-law")) is laws.PseudoInverse
    previous = laws.register("sr", laws.PseudoInverse)
    assert previous is not None and type(laws.get("sr")) is laws.PseudoInverse
    laws.unregister("sr", previous)
    assert type(laws.get("sr")) is laws.SRInverse
    laws.unregister("a-test-law")
    assert "a-test-law" not in laws.available()
    with pytest.raises(qpsteer.errors.UnknownNameError, match="valid: mp"):
        laws.unregister("a-test-law")
