"""BatchState's two construction paths, and huge gimbal angles in the batched laws."""

from __future__ import annotations

import numpy as np
import pytest

import qpsteer
from qpsteer.model.kinematics_batch import SMALL_BATCH, BatchState


@pytest.mark.parametrize("name", ["mp", "sr", "null", "sr+null"])
def test_batched_laws_equal_rates_with_huge_angles(name):
    """Angles of 2e5 to 1e12 rad (libm's cos and sin reduce them exactly) give the per-state rates."""
    array = qpsteer.pyramid(h0=2.5)
    rng = np.random.default_rng(9)
    theta = rng.uniform(-np.pi, np.pi, (60, 4))
    hdot = rng.normal(size=(60, 3)) * 2.5
    theta[:40] += rng.choice([2e5, -1e7, 1e12], size=(40, 4)) * rng.uniform(1, 2, (40, 4))
    theta[40:50] += 2 * np.pi * 1e4
    law = qpsteer.laws.get(name)
    out = law.rates_batch(array, theta, hdot)
    for i in range(len(theta)):
        st = law.rates(array, theta[i], hdot[i])
        scale = max(np.max(np.abs(st.theta_dot)), np.max(np.abs(st.null)), np.max(np.abs(st.particular)))
        for f in ("theta_dot", "particular", "null"):
            assert np.max(np.abs(getattr(out, f)[i] - getattr(st, f))) <= 1e-12 * scale, (i, f)
        for f in ("m", "k", "lam"):
            assert abs(getattr(out, f)[i] - getattr(st, f)) <= 1e-12 * abs(getattr(st, f)), (i, f)
        assert out.singular[i] == st.singular


def test_small_and_column_paths_are_bitwise_equal():
    """BatchState of a few states (whole-block calls) equals the column-at-a-time path bit for bit."""
    array = qpsteer.pyramid(h0=1.7)
    theta = np.random.default_rng(2).uniform(-4, 4, (3 * SMALL_BATCH, 4))
    big = BatchState(array, theta)
    for start in range(0, len(theta), 700):
        part = BatchState(array, theta[start : start + 700])
        sl = slice(start, start + 700)
        for r in range(3):
            np.testing.assert_array_equal(part.rows[r], big.rows[r][:, sl])
        for a, b in zip(part.A, big.A):
            np.testing.assert_array_equal(a, b[sl])
        np.testing.assert_array_equal(part.cofactor, big.cofactor[:, sl])
        np.testing.assert_array_equal(part.m, big.m[sl])
