import math

import numpy as np
import pytest

import qpsteer
from qpsteer.errors import GeometryError, NonFiniteError, QpsteerError, ShapeError
from tests.conftest import BETA, fd_jacobian, six_cmg_array


def test_single_cmg_momentum_formula(pyr):
    sb, cb = math.sin(BETA), math.cos(BETA)
    g = pyr.gimbal_axes
    np.testing.assert_allclose(g, [[sb, 0, cb], [0, sb, cb], [-sb, 0, cb], [0, -sb, cb]], atol=1e-15)
    np.testing.assert_allclose(pyr.rotor_axes, [[0, 1, 0], [-1, 0, 0], [0, -1, 0], [1, 0, 0]])
    for t1 in (-2.0, 0.3, 1.9):
        th = np.array([t1, 0.0, 0.0, 0.0])
        # The other three rotors at zero angle point -x, -y, +x: together -y.
        expected = np.array([-cb * math.sin(t1), math.cos(t1) - 1.0, sb * math.sin(t1)])
        np.testing.assert_allclose(pyr.momentum(th), expected, atol=1e-12)


def test_momentum_zero_at_zero_angles(pyr):
    np.testing.assert_allclose(pyr.momentum(np.zeros(4)), 0.0, atol=1e-15)


def test_jacobian_matches_finite_differences(pyr, rng):
    for _ in range(20):
        th = rng.uniform(-np.pi, np.pi, 4)
        np.testing.assert_allclose(pyr.jacobian(th), fd_jacobian(pyr, th), atol=1e-8)


def test_jacobian_general_array_finite_differences(rng):
    arr = six_cmg_array()
    th = rng.uniform(-3, 3, 6)
    np.testing.assert_allclose(arr.jacobian(th), fd_jacobian(arr, th), atol=1e-8)


def test_batched_matches_single(pyr, rng):
    th = rng.uniform(-3, 3, (7, 4))
    H = pyr.momentum(th)
    J = pyr.jacobian(th)
    assert H.shape == (7, 3)
    assert J.shape == (7, 3, 4)
    for i in range(7):
        np.testing.assert_allclose(H[i], pyr.momentum(th[i]), atol=1e-14)
        np.testing.assert_allclose(J[i], pyr.jacobian(th[i]), atol=1e-14)
        np.testing.assert_allclose(J[i], fd_jacobian(pyr, th[i]), atol=1e-8)


def test_h0_scales_momentum(rng):
    th = rng.uniform(-3, 3, 4)
    np.testing.assert_allclose(qpsteer.pyramid(h0=2.5).momentum(th), 2.5 * qpsteer.pyramid().momentum(th))
    arr = qpsteer.CMGArray(qpsteer.pyramid().gimbal_axes, qpsteer.pyramid().rotor_axes, [1, 2, 3, 4])
    np.testing.assert_allclose(arr.jacobian(th), fd_jacobian(arr, th), atol=1e-8)


def test_envelope_along_x(pyr, rng):
    radius = pyr.envelope_radius([1, 0, 0])
    assert radius == pytest.approx(2 + 2 * math.cos(BETA), abs=1e-12)
    # No gimbal configuration exceeds it: random angles, and a local maximisation of h_x.
    th = rng.uniform(-np.pi, np.pi, (20000, 4))
    assert pyr.momentum(th)[:, 0].max() <= radius + 1e-12
    # Gradient ascent on h_x from a generic start reaches the envelope and never passes it.
    best = rng.uniform(-np.pi, np.pi, 4)
    for _ in range(500):
        best = best + 0.2 * pyr.jacobian(best)[0]
    assert pyr.momentum(best)[0] == pytest.approx(radius, abs=1e-6)
    assert pyr.momentum(best)[0] <= radius + 1e-12


def test_ascent_from_zero_stalls_at_elliptic_singularity(pyr):
    # The paper's elliptic internal singularity along X at h_x = 2 cos(beta): steepest ascent of h_x
    # from zero gimbal angles (the pseudoinverse's direction) stalls there, well inside the envelope.
    th = np.zeros(4)
    for _ in range(2000):
        th = th + 0.05 * pyr.jacobian(th)[0]
    assert pyr.momentum(th)[0] == pytest.approx(2 * math.cos(BETA), abs=1e-6)
    from qpsteer.singularity import singularity_measure

    assert singularity_measure(pyr.jacobian(th)) < 1e-3


@pytest.mark.parametrize(
    ("gimbal", "rotor", "h0", "error", "match"),
    [
        (np.eye(3)[:2], np.eye(3)[:2], 1.0, ShapeError, r"\(n, 3\)"),
        (np.eye(3), np.eye(4)[:, :3], 1.0, ShapeError, "rotor_axes"),
        (np.eye(3), np.roll(np.eye(3), 1, 0), [1.0, 2.0], ShapeError, "h0"),
        (np.eye(3) * 2, np.roll(np.eye(3), 1, 0), 1.0, GeometryError, "unit vector"),
        (np.eye(3), np.eye(3), 1.0, GeometryError, "perpendicular"),
        (np.eye(3), np.roll(np.eye(3), 1, 0), 0.0, GeometryError, "h0 must be > 0"),
        (np.eye(3), np.roll(np.eye(3), 1, 0), -1.0, GeometryError, "h0"),
        (np.full((3, 3), np.nan), np.roll(np.eye(3), 1, 0), 1.0, NonFiniteError, "finite"),
    ],
)
def test_bad_geometry(gimbal, rotor, h0, error, match):
    with pytest.raises(error, match=match) as info:
        qpsteer.CMGArray(gimbal, rotor, h0)
    assert isinstance(info.value, QpsteerError)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("beta", [0.0, 90.0, -5.0, float("nan"), "54"])
def test_bad_pyramid_skew(beta):
    with pytest.raises(GeometryError, match="beta_deg"):
        qpsteer.pyramid(beta)


def test_bad_theta(pyr):
    with pytest.raises(ShapeError, match=r"\(4,\)"):
        pyr.momentum(np.zeros(3))
    with pytest.raises(ShapeError):
        pyr.jacobian(np.zeros((2, 2, 4)))
    with pytest.raises(NonFiniteError):
        pyr.jacobian([0.0, np.inf, 0.0, 0.0])
    with pytest.raises(NonFiniteError):
        pyr.momentum([[0.0, np.nan, 0.0, 0.0]])
