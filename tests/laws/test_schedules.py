"""The gain schedules: one formula, its float twin and its CasADi form give the same bits."""

from __future__ import annotations

import casadi as ca
import measures  # the share docs/paper.md quotes
import numpy as np
import pytest

from qpsteer.laws.schedules import null_gain, null_gain_batch, null_m_low, sixth_power, sr_gain, sr_gain_batch


def _measures(k0: float, k_max: float, m_cr: float, lam_max: float) -> np.ndarray:
    """Measures on a log grid plus the schedules' edges and their neighbours to a few ulps."""
    rng = np.random.default_rng(5)
    edges = [0.0, k0 / k_max, m_cr, 1.0, null_m_low(lam_max), lam_max ** (1.0 / 6.0)]
    near = [np.nextafter(e, d) for e in edges for d in (-np.inf, np.inf)]
    ulps = [e + i * np.spacing(e) for e in edges for i in range(-40, 41)]
    grid = np.concatenate([np.geomspace(1e-320, 1e6, 4000), rng.uniform(0.0, 2.0, 4000)])
    return np.unique(np.abs(np.concatenate([grid, edges, near, ulps])))


@pytest.mark.parametrize(
    ("k0", "k_max", "m_cr"),
    [(0.1, 0.2, 1.0), (0.01, 0.5, 0.3), (0.3, 0.07, 2.0), (0.0, 0.2, 0.0), (0.0, 0.2, 1.0)],
)
def test_sr_gain_float_and_batch_forms_are_bitwise_equal(k0: float, k_max: float, m_cr: float) -> None:
    m = _measures(k0, k_max, m_cr, 3.0)
    batch = sr_gain_batch(m, k0, k_max, m_cr)
    scalar = np.array([sr_gain(float(x), k0, k_max, m_cr) for x in m])
    assert np.array_equal(batch, scalar)
    # Any leading shape: the same values.
    assert np.array_equal(sr_gain_batch(m[:1000].reshape(10, 100), k0, k_max, m_cr).ravel(), batch[:1000])


def test_sr_gain_is_the_papers_schedule() -> None:
    """0 above m_cr, k0/m below it, capped at k_max (k_max at m = 0)."""
    assert sr_gain(1.5) == 0.0
    assert sr_gain(1.0) == 0.1  # k0 / m at m = m_cr (m > m_cr is strict)
    assert sr_gain(0.6) == 0.1 / 0.6
    assert sr_gain(0.5) == 0.2
    assert sr_gain(0.1) == 0.2
    assert sr_gain(0.0) == 0.2


@pytest.mark.parametrize("lam_max", [3.0, 0.5, 1.0, 40.0])
def test_null_gain_float_and_batch_forms_are_bitwise_equal(lam_max: float) -> None:
    m = _measures(0.1, 0.2, 1.0, lam_max)
    m_low = null_m_low(lam_max)
    batch = null_gain_batch(m, lam_max, m_low)
    scalar = np.array([null_gain(float(x), lam_max, m_low) for x in m])
    assert np.array_equal(batch, scalar)
    assert np.all(np.isfinite(batch)) and np.all(batch <= lam_max)


def test_null_gain_is_eq_5() -> None:
    """m^6 above 1, m^-6 below, capped; sixth_power is three products."""
    low = null_m_low(3.0)
    assert low == pytest.approx(3.0 ** (-1 / 6))
    assert null_gain(1.1, 3.0, low) == sixth_power(1.1) == (1.1 * 1.1) * (1.1 * 1.1) * (1.1 * 1.1)
    assert null_gain(0.9, 3.0, low) == 1.0 / sixth_power(0.9)
    assert null_gain(0.5, 3.0, low) == 3.0
    assert null_gain(2.0, 3.0, low) == 3.0
    assert null_gain(0.0, 3.0, low) == 3.0


def test_pow_and_the_products_differ_often_which_is_why_the_law_uses_one_of_them() -> None:
    """docs/paper.md quotes the share: pow and the products round differently on many m, so a law
    whose forms mixed them would not be bitwise equal to itself (and a run's last bits would move)."""
    share = measures.pow_differs()
    assert 10.0 < share < 90.0
    assert measures.pow_differs("1.0", "1.0", "1") == 0.0  # 1^6 is exact both ways


def test_the_casadi_forms_are_the_numpy_forms() -> None:
    """The SX expressions codegen builds evaluate to the numpy values, bit for bit."""
    x = ca.SX.sym("m")
    sr = ca.Function("sr", [x], [sr_gain_batch(x, 0.1, 0.2, 1.0, where=ca.if_else, fmin=ca.fmin)])
    sr0 = ca.Function("sr0", [x], [sr_gain_batch(x, 0.0, 0.2, 0.0, where=ca.if_else, fmin=ca.fmin)])
    low = null_m_low(3.0)
    lam = ca.Function("lam", [x], [null_gain_batch(x, 3.0, low, where=ca.if_else, fmin=ca.fmin)])
    m = _measures(0.1, 0.2, 1.0, 3.0)[::7]
    got_sr = np.array(sr.map(m.size)(m.reshape(1, -1))).ravel()
    got_lam = np.array(lam.map(m.size)(m.reshape(1, -1))).ravel()
    assert np.array_equal(got_sr, sr_gain_batch(m, 0.1, 0.2, 1.0))
    # k0 = 0: CasADi folds 0 / m to 0; k is still k_max at m = 0, as the float form says.
    assert [float(sr0(v)) for v in (0.0, 1e-300, 1.0)] == [
        sr_gain(v, 0.0, 0.2, 0.0) for v in (0.0, 1e-300, 1.0)
    ]
    assert np.array_equal(got_lam, null_gain_batch(m, 3.0, low))
