"""The array builders against their published geometry: axes, envelope, m and rank at known states."""

import math

import numpy as np
import pytest
from conftest import six_cmg_array

import qpsteer
from qpsteer.errors import GeometryError, ShapeError
from qpsteer.model.builders import ORTHOGONAL_ROOF_DEG


def _support(array: qpsteer.CMGArray, d: np.ndarray) -> float:
    """max d . h over the gimbal angles, from the optimal angle of each rotor: atan2(d . t_i, d . r_i)."""
    theta = np.arctan2(array.torque_axes @ d, array.rotor_axes @ d)
    return float(d @ array.momentum(theta))


def _cone_axes(n: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
    phi = 2 * np.pi * np.arange(n) / n
    g = np.stack([np.sin(beta) * np.cos(phi), np.sin(beta) * np.sin(phi), np.full(n, np.cos(beta))], axis=1)
    r = np.stack([-np.sin(phi), np.cos(phi), np.zeros(n)], axis=1)
    return g, r


@pytest.mark.parametrize("beta_deg", [54.73, 30.0, 75.0])
@pytest.mark.parametrize("h0", [1.0, 7.5])
def test_cone_of_four_is_the_pyramid_exactly(beta_deg, h0):
    c, p = qpsteer.cone(4, beta_deg, h0), qpsteer.pyramid(beta_deg, h0)
    for a, b in ((c.gimbal_axes, p.gimbal_axes), (c.rotor_axes, p.rotor_axes), (c.R, p.R), (c.T, p.T)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(c.h0, p.h0)


@pytest.mark.parametrize("n", [3, 4, 5, 6, 8])
@pytest.mark.parametrize("beta_deg", [40.0, 54.73, 70.0])
def test_cone_geometry_and_known_values(n, beta_deg):
    beta = math.radians(beta_deg)
    arr = qpsteer.cone(n, beta_deg)
    g, r = _cone_axes(n, beta)
    np.testing.assert_allclose(arr.gimbal_axes, g, atol=1e-15)
    np.testing.assert_allclose(arr.rotor_axes, r, atol=1e-15)
    np.testing.assert_allclose(arr.momentum(np.zeros(n)), 0.0, atol=1e-14)
    # J J^T = diag(n c^2 / 2, n c^2 / 2, n s^2) at zero angles: m = (n c^2 / 2) sqrt(n) s.
    sb, cb = math.sin(beta), math.cos(beta)
    assert arr.state(np.zeros(n)).m == pytest.approx(n * cb**2 / 2 * math.sqrt(n) * sb, rel=1e-12)
    assert np.linalg.matrix_rank(arr.jacobian(np.zeros(n))) == 3
    # Every rotor circle is tilted beta from the XY plane: n sin(beta) along Z.
    assert arr.envelope_radius([0, 0, 1]) == pytest.approx(n * sb, rel=1e-12)


def test_six_cmg_cone_is_the_six_cmg_pyramid():
    np.testing.assert_allclose(qpsteer.cone(6, 60.0).gimbal_axes, six_cmg_array().gimbal_axes, atol=1e-15)
    np.testing.assert_allclose(qpsteer.cone(6, 60.0).rotor_axes, six_cmg_array().rotor_axes, atol=1e-15)


@pytest.mark.parametrize(
    "array",
    [
        qpsteer.pyramid(),
        qpsteer.cone(6),
        qpsteer.cone(5, 65.0, [1, 2, 3, 4, 5]),
        qpsteer.roof(2),
        qpsteer.roof(3, 50.0),
        qpsteer.box(2.0),
    ],
)
def test_envelope_radius_is_the_support_function(array, rng):
    for _ in range(20):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        assert array.envelope_radius(d) == pytest.approx(_support(array, d), rel=1e-12, abs=1e-12)
        # No gimbal state reaches beyond it.
        h = array.momentum(rng.uniform(-np.pi, np.pi, (200, array.n)))
        assert float(np.max(h @ d)) <= array.envelope_radius(d) + 1e-12


@pytest.mark.parametrize("beta_deg", [30.0, 45.0, 60.0])
def test_roof_two_pairs(beta_deg):
    beta = math.radians(beta_deg)
    sb, cb = math.sin(beta), math.cos(beta)
    arr = qpsteer.roof(2, beta_deg)
    g = [(0, -sb, cb), (0, -sb, cb), (0, sb, cb), (0, sb, cb)]
    np.testing.assert_allclose(arr.gimbal_axes, g, atol=1e-15)
    np.testing.assert_allclose(arr.rotor_axes, [(1, 0, 0), (-1, 0, 0), (-1, 0, 0), (1, 0, 0)], atol=1e-15)
    # Every gimbal axis is perpendicular to the ridge X: each rotor sweeps the whole of X.
    assert arr.envelope_radius([1, 0, 0]) == pytest.approx(4.0, rel=1e-14)
    assert arr.envelope_radius([0, 1, 0]) == pytest.approx(4 * cb, rel=1e-14)
    assert arr.envelope_radius([0, 0, 1]) == pytest.approx(4 * sb, rel=1e-14)
    # Zero angles: zero momentum, torque axes +-t_0, +-t_1 only (rank 2, m = 0).
    np.testing.assert_allclose(arr.momentum(np.zeros(4)), 0.0, atol=1e-15)
    assert np.linalg.matrix_rank(arr.jacobian(np.zeros(4))) == 2
    assert arr.state(np.zeros(4)).m == pytest.approx(0.0, abs=1e-15)
    # (pi/4, 3pi/4) per pair: pair momenta +-sqrt(2) X cancel; J J^T = diag(2, 2 c^2, 2 s^2).
    th = np.array([1, 3, 1, 3]) * np.pi / 4
    np.testing.assert_allclose(arr.momentum(th), 0.0, atol=1e-15)
    J = arr.jacobian(th)
    np.testing.assert_allclose(J @ J.T, np.diag([2, 2 * cb**2, 2 * sb**2]), atol=1e-14)
    assert arr.state(th).m == pytest.approx(math.sqrt(2) * math.sin(2 * beta), rel=1e-12)


def test_roof_three_pairs():
    arr = qpsteer.roof(3)
    dirs = arr.gimbal_axes[::2]
    np.testing.assert_array_equal(arr.gimbal_axes[1::2], dirs)  # pairs share their gimbal axis
    np.testing.assert_allclose(arr.rotor_axes[1::2], -arr.rotor_axes[::2])  # scissored at zero
    np.testing.assert_allclose(dirs @ dirs.T, np.eye(3), atol=1e-15)  # default: orthogonal axes
    np.testing.assert_allclose(dirs[:, 2], 1 / math.sqrt(3), rtol=1e-15)
    assert ORTHOGONAL_ROOF_DEG[3] == pytest.approx(math.degrees(math.acos(1 / math.sqrt(3))))
    # Azimuths -90, 30, 150 deg.
    az = np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0]))
    np.testing.assert_allclose(az, [-90.0, 30.0, 150.0], atol=1e-12)
    # Zero angles: torque axes +-t_k of three independent t_k: rank 3, m = 3 sqrt(6) c^2 s (= 2 here).
    sb, cb = math.sqrt(2 / 3), math.sqrt(1 / 3)
    assert np.linalg.matrix_rank(arr.jacobian(np.zeros(6))) == 3
    assert arr.state(np.zeros(6)).m == pytest.approx(3 * math.sqrt(6) * cb**2 * sb, rel=1e-12)
    assert arr.envelope_radius([0, 0, 1]) == pytest.approx(6 * sb, rel=1e-12)


def test_box_array():
    arr = qpsteer.box()
    np.testing.assert_array_equal(arr.gimbal_axes, [[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    np.testing.assert_array_equal(arr.torque_axes, np.tile([0.0, 0.0, 1.0], (4, 1)))
    assert np.linalg.matrix_rank(arr.jacobian(np.zeros(4))) == 1
    assert arr.envelope_radius([1, 0, 0]) == pytest.approx(2.0, rel=1e-15)
    assert arr.envelope_radius([0, 0, 1]) == pytest.approx(4.0, rel=1e-15)
    assert arr.envelope_radius([1, 1, 0]) == pytest.approx(2 * math.sqrt(2), rel=1e-15)
    th = np.array([1, -1, 1, -1]) * np.pi / 4
    np.testing.assert_allclose(arr.momentum(th), 0.0, atol=1e-15)
    J = arr.jacobian(th)
    np.testing.assert_allclose(J @ J.T, np.diag([1.0, 1.0, 2.0]), atol=1e-15)
    assert arr.state(th).m == pytest.approx(math.sqrt(2), rel=1e-14)


def test_box_is_the_orthogonal_roof_rotated(rng):
    # Both are two pairs of parallel gimbal axes in orthogonal directions: a rotation Q taking the
    # roof's gimbal directions (and ridge) onto the box's makes their envelopes equal.
    roof, box = qpsteer.roof(2), qpsteer.box()
    src = np.stack([roof.gimbal_axes[0], roof.gimbal_axes[2], [1.0, 0.0, 0.0]], axis=1)
    dst = np.stack([[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]], axis=1)
    Q = dst @ np.linalg.inv(src)
    np.testing.assert_allclose(Q @ Q.T, np.eye(3), atol=1e-15)
    for _ in range(20):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        assert box.envelope_radius(Q @ d) == pytest.approx(roof.envelope_radius(d), rel=1e-12)


def test_custom_is_cmgarray():
    p = qpsteer.pyramid()
    arr = qpsteer.custom(p.gimbal_axes, p.rotor_axes, [1.0, 2.0, 3.0, 4.0])
    assert isinstance(arr, qpsteer.CMGArray)
    np.testing.assert_array_equal(arr.h0, [1, 2, 3, 4])
    np.testing.assert_array_equal(arr.R, p.R * [1, 2, 3, 4])
    assert arr.label == "custom 4-CMG array"


@pytest.mark.parametrize("axes", [None, 1.0, "x", {"a": 1}, complex(1, 1)], ids=repr)
def test_custom_refuses_axes_that_are_no_array_as_cmgarray_does(axes: object) -> None:
    # (it used to take len() of the axes first: a TypeError from numpy, not qpsteer's)
    with pytest.raises(ShapeError, match="gimbal_axes") as exc:
        qpsteer.custom(axes, axes)  # type: ignore[arg-type]
    with pytest.raises(type(exc.value)):
        qpsteer.CMGArray(axes, axes)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("build", "error", "match"),
    [
        (lambda: qpsteer.cone(2), GeometryError, "n must be an int in 3..1000"),
        (lambda: qpsteer.cone(10**22), GeometryError, "n must be an int in 3..1000"),  # was a MemoryError
        (lambda: qpsteer.CMGArray(np.ones((1001, 3)), np.ones((1001, 3))), ShapeError, "3 <= n <= 1000"),
        (lambda: qpsteer.cone(4.0), GeometryError, "n must be an int"),
        (lambda: qpsteer.cone(True), GeometryError, "n must be an int"),
        (lambda: qpsteer.cone(6, 0.0), GeometryError, "beta_deg"),
        (lambda: qpsteer.cone(6, 95.0), GeometryError, "beta_deg"),
        (lambda: qpsteer.cone(6, float("nan")), GeometryError, "beta_deg"),
        (lambda: qpsteer.cone(6, "60"), GeometryError, "beta_deg"),
        (lambda: qpsteer.cone(6, 60.0, [1.0, 2.0]), ShapeError, "h0"),
        (lambda: qpsteer.roof(4), GeometryError, "pairs must be an int 2 or 3"),
        (lambda: qpsteer.roof(2, 90.0), GeometryError, "beta_deg"),
        (lambda: qpsteer.box(-1.0), GeometryError, "h0"),
    ],
)
def test_bad_builder_arguments(build, error, match):
    with pytest.raises(error, match=match):
        build()
