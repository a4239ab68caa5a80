import math

import numpy as np
import pytest
from conftest import BETA, fd_jacobian, six_cmg_array

import qpsteer
from qpsteer.errors import (
    GeometryError,
    LockedGimbalError,
    NonFiniteError,
    ParameterError,
    QpsteerError,
    ShapeError,
)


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
    from qpsteer.model.singularity import singularity_measure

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


# --- Failed (locked) gimbals: CMGArray.with_locked ---------------------------------------------------

LOCK_CASES = [
    (qpsteer.pyramid(), [3], [0.0]),
    (qpsteer.pyramid(h0=3.0), [1], [0.7]),
    (six_cmg_array(), [0, 4], [1.2, -2.5]),
    (qpsteer.cone(5, 65.0, [1.0, 2.0, 3.0, 4.0, 5.0]), [4, 1], [0.3, -0.9]),
]


@pytest.mark.parametrize(("full", "idx", "angles"), LOCK_CASES)
def test_locked_momentum_equals_full_momentum(full, idx, angles, rng):
    arr = full.with_locked(idx, angles)
    free = [i for i in range(full.n) if i not in idx]
    assert arr.n == len(free)
    assert arr.parent is full
    assert arr.locked == tuple(sorted(idx))
    assert arr.free == tuple(free)
    order = np.argsort(idx)
    np.testing.assert_array_equal(arr.locked_angles, np.asarray(angles)[order])
    for _ in range(10):
        th = rng.uniform(-np.pi, np.pi, full.n)
        th[idx] = angles
        np.testing.assert_allclose(arr.momentum(th[free]), full.momentum(th), atol=1e-14)
        np.testing.assert_allclose(arr.expand(th[free]), th, rtol=0, atol=0)
        # J is the full J without the locked columns; h_L is the sum of the locked rotors' momenta.
        np.testing.assert_allclose(arr.jacobian(th[free]), full.jacobian(th)[:, free], atol=1e-15)
        np.testing.assert_allclose(
            arr.locked_momentum, full.rotor_momenta(th)[:, idx].sum(axis=1), atol=1e-14
        )
        np.testing.assert_allclose(arr.rotor_momenta(th[free]), full.rotor_momenta(th)[:, free], atol=1e-15)
    batch = rng.uniform(-np.pi, np.pi, (6, arr.n))
    full_batch = arr.expand(batch)
    assert full_batch.shape == (6, full.n)
    np.testing.assert_allclose(arr.momentum(batch), full.momentum(full_batch), atol=1e-14)


@pytest.mark.parametrize(("full", "idx", "angles"), LOCK_CASES)
def test_locked_jacobian_finite_differences_and_state(full, idx, angles, rng):
    arr = full.with_locked(idx, angles)
    from qpsteer.model.singularity import det_gradient

    for _ in range(10):
        th = rng.uniform(-np.pi, np.pi, arr.n)
        np.testing.assert_allclose(arr.jacobian(th), fd_jacobian(arr, th), atol=1e-8 * arr.h_ref)
        st = arr.state(th)
        J = arr.jacobian(th)
        np.testing.assert_allclose(st.jacobian(), J, atol=1e-14 * arr.h_ref)
        assert st.m == pytest.approx(math.sqrt(max(np.linalg.det(J @ J.T), 0.0)), rel=1e-9)
        np.testing.assert_allclose(st.momentum(), full.momentum(arr.expand(th)), atol=1e-13 * arr.h_ref)
        h, J2 = arr.momentum_and_jacobian(th)
        np.testing.assert_allclose(h, arr.momentum(th), atol=1e-14 * arr.h_ref)
        np.testing.assert_allclose(J2, J, atol=0)
        # The gradient of det(J J^T) (which reads rotor_momenta as -dJ/dtheta) by central differences.
        eps = 1e-6
        fd = [
            (np.linalg.det(arr.jacobian(th + e) @ arr.jacobian(th + e).T)
             - np.linalg.det(arr.jacobian(th - e) @ arr.jacobian(th - e).T)) / (2 * eps)
            for e in np.eye(arr.n) * eps
        ]  # fmt: skip
        np.testing.assert_allclose(det_gradient(arr, th), fd, atol=1e-6 * arr.h_ref**6)


@pytest.mark.parametrize(("full", "idx", "angles"), LOCK_CASES)
def test_locked_envelope_is_shifted_support(full, idx, angles, rng):
    arr = full.with_locked(idx, angles)
    for _ in range(10):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        best = np.arctan2(arr.torque_axes @ d, arr.rotor_axes @ d)  # each free rotor turned onto d
        assert arr.envelope_radius(d) == pytest.approx(float(d @ arr.momentum(best)), rel=1e-12, abs=1e-12)
        assert (
            float(np.max(arr.momentum(rng.uniform(-4, 4, (300, arr.n))) @ d))
            <= arr.envelope_radius(d) + 1e-12
        )


def test_lock_again_locks_more_of_the_same_parent(rng):
    full = six_cmg_array()
    # The second call numbers the 5 free gimbals (0, 1, 2, 3, 5): its 0 and 3 are gimbals 0 and 3.
    once = full.with_locked([4], [0.5]).with_locked([0, 3], [-1.0, 2.0])
    direct = full.with_locked([0, 3, 4], [-1.0, 2.0, 0.5])
    assert once.parent is full and once.locked == (0, 3, 4) and once.free == (1, 2, 5)
    np.testing.assert_array_equal(once.locked_angles, [-1.0, 2.0, 0.5])
    th = rng.uniform(-3, 3, 3)
    np.testing.assert_allclose(once.momentum(th), direct.momentum(th), atol=1e-15)
    np.testing.assert_allclose(once.locked_momentum, direct.locked_momentum, atol=1e-15)


def test_nothing_locked_is_a_plain_array(pyr, rng):
    arr = pyr.with_locked([], [])
    assert arr.parent is None and arr.locked == () and arr.n == 4
    th = rng.uniform(-3, 3, 4)
    np.testing.assert_array_equal(arr.momentum(th), pyr.momentum(th))
    np.testing.assert_array_equal(pyr.expand(th), th)
    np.testing.assert_array_equal(pyr.locked_momentum, np.zeros(3))
    assert "locked" in repr(pyr.with_locked([0], [1.0]))


@pytest.mark.parametrize(
    ("idx", "angles", "error", "match"),
    [
        ([1, 1], [0.0, 0.0], LockedGimbalError, "twice"),
        ([4], [0.0], LockedGimbalError, r"outside \[0, 4\)"),
        ([-1], [0.0], LockedGimbalError, "outside"),
        ([True], [0.0], LockedGimbalError, "integer"),
        ([1.0], [0.0], LockedGimbalError, "integer"),
        ("1", [0.0], LockedGimbalError, "sequence"),
        (3, [0.0], LockedGimbalError, "sequence"),
        ([0, 1], [0.0, 0.0], LockedGimbalError, "leaves 2 free"),
        ([1], [0.0, 0.0], ShapeError, r"\(1,\)"),
        ([1], [], ShapeError, r"\(1,\)"),
        ([1], [np.nan], NonFiniteError, "finite"),
        ([1], ["0"], ShapeError, "angles"),
    ],
)
def test_bad_lock(pyr, idx, angles, error, match):
    with pytest.raises(error, match=match) as info:
        pyr.with_locked(idx, angles)
    assert isinstance(info.value, QpsteerError) and isinstance(info.value, ValueError)


def test_locked_pyramid_keeps_the_elliptic_singularity():
    # CMG 4 locked at 0: the pyramid's X singular state (t1, t3) = (-pi/2, pi/2), t2 = t4 = 0 has
    # h = 2 cos(beta) X and m = 0; on the locked array it is the free angles (-pi/2, 0, pi/2).
    arr = qpsteer.pyramid().with_locked([3], [0.0])
    th = np.array([-np.pi / 2, 0.0, np.pi / 2])
    np.testing.assert_allclose(arr.momentum(th), [2 * math.cos(BETA), 0, 0], atol=1e-15)
    assert arr.state(th).m == pytest.approx(0.0, abs=1e-15)
    # At zero angles the three free torque axes give m = |det J| = 2 cos^2(beta) sin(beta).
    assert arr.state(np.zeros(3)).m == pytest.approx(2 * math.cos(BETA) ** 2 * math.sin(BETA), rel=1e-12)


def test_laws_steer_a_pyramid_with_one_locked_cmg(rng):
    arr = qpsteer.pyramid().with_locked([3], [0.0])
    mp, sr = qpsteer.laws.get("mp"), qpsteer.laws.get("sr")
    for _ in range(10):
        th = rng.uniform(-np.pi, np.pi, 3)
        hdot = rng.normal(size=3)
        J = arr.jacobian(th)
        # No redundancy: the pseudoinverse is J^-1; SR is J^T (J J^T + k I)^-1 with the paper's k.
        np.testing.assert_allclose(mp.rates(arr, th, hdot).theta_dot, np.linalg.solve(J, hdot), rtol=1e-9)
        m = math.sqrt(max(np.linalg.det(J @ J.T), 0.0))
        k = 0.0 if m >= 1.0 else min(0.1 / m, 0.2)
        expected = J.T @ np.linalg.solve(J @ J.T + k * np.eye(3), hdot)
        np.testing.assert_allclose(sr.rates(arr, th, hdot).theta_dot, expected, rtol=1e-9, atol=1e-12)
    # The x_axis request: mp tracks it exactly until the elliptic singularity at h_x = 2 cos(beta),
    # where it stops ("singular"); sr runs the whole 3 s with finite rates and stays trapped there.
    run = qpsteer.simulate(arr, mp, [1.0, 0.0, 0.0], 3.0)
    assert run.status == "singular"
    inside = run.t < 2 * math.cos(BETA) - 0.05
    np.testing.assert_allclose(run.h[inside], run.t[inside, None] * [1.0, 0.0, 0.0], atol=1e-9)
    assert run.h[-1][0] == pytest.approx(2 * math.cos(BETA), abs=0.01)
    run = qpsteer.simulate(arr, sr, [1.0, 0.0, 0.0], 3.0)
    assert run.status == "success"
    assert np.all(np.isfinite(run.theta_dot))
    assert run.h[-1][0] == pytest.approx(2 * math.cos(BETA), abs=0.01)
    np.testing.assert_allclose(run.h, arr.parent.momentum(arr.expand(run.theta)), atol=1e-13)


def test_null_law_on_three_free_gimbals_raises():
    arr = qpsteer.pyramid().with_locked([3], [0.0])
    with pytest.raises(ParameterError, match="needs an array of 4 CMGs"):
        qpsteer.laws.get("null").rates(arr, np.zeros(3), [1.0, 0.0, 0.0])
