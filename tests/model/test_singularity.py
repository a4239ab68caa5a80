import math

import numpy as np
import pytest
from conftest import BETA, six_cmg_array

from qpsteer.errors import ShapeError
from qpsteer.model.singularity import (
    det_gradient,
    measure_gradient,
    null_projection,
    null_vector,
    singular_direction,
    singularity_measure,
    torque_projection,
)


def test_measure_at_zero_angles(pyr):
    assert singularity_measure(pyr.jacobian(np.zeros(4))) == pytest.approx(
        4 * math.cos(BETA) ** 2 * math.sin(BETA), rel=1e-12
    )


@pytest.mark.parametrize("beta_deg", [30.0, 54.73, 70.0])
def test_measure_at_zero_angles_any_skew(beta_deg):
    import qpsteer

    b = math.radians(beta_deg)
    m = singularity_measure(qpsteer.pyramid(beta_deg).jacobian(np.zeros(4)))
    assert m == pytest.approx(4 * math.cos(b) ** 2 * math.sin(b), rel=1e-12)


def test_null_vector_properties(pyr, rng):
    for _ in range(50):
        th = rng.uniform(-np.pi, np.pi, 4)
        J = pyr.jacobian(th)
        n = null_vector(J)
        np.testing.assert_allclose(J @ n, 0.0, atol=1e-13)
        assert n @ n == pytest.approx(np.linalg.det(J @ J.T), abs=1e-12)
        assert math.sqrt(n @ n) == pytest.approx(singularity_measure(J), abs=1e-12)


def test_null_vector_cofactor_signs(pyr, rng):
    J = pyr.jacobian(rng.uniform(-3, 3, 4))
    n = null_vector(J)
    for i in range(4):
        minor = np.linalg.det(np.delete(J, i, axis=1))
        assert n[i] == pytest.approx((-1) ** i * minor, abs=1e-14)  # C_i = (-1)^(i+1) M_i, 1-based


def test_null_vector_batched(pyr, rng):
    th = rng.uniform(-3, 3, (5, 4))
    J = pyr.jacobian(th)
    nb = null_vector(J)
    assert nb.shape == (5, 4)
    for i in range(5):
        np.testing.assert_allclose(nb[i], null_vector(J[i]), atol=1e-15)


def test_null_basis_for_six_cmgs(rng):
    arr = six_cmg_array()
    J = arr.jacobian(rng.uniform(-3, 3, 6))
    N = null_vector(J)
    assert N.shape == (6, 3)
    np.testing.assert_allclose(J @ N, 0.0, atol=1e-12)
    np.testing.assert_allclose(N.T @ N, np.eye(3), atol=1e-12)


def test_measure_gradient_finite_differences(pyr, rng):
    eps = 1e-6
    for _ in range(20):
        th = rng.uniform(-np.pi, np.pi, 4)
        g = measure_gradient(pyr, th)
        fd = np.array(
            [
                (
                    singularity_measure(pyr.jacobian(th + eps * e))
                    - singularity_measure(pyr.jacobian(th - eps * e))
                )
                / (2 * eps)
                for e in np.eye(4)
            ]
        )
        np.testing.assert_allclose(g, fd, atol=1e-7)
        d = det_gradient(pyr, th)
        fd_d = np.array(
            [
                (np.linalg.det(pyr.jacobian(th + eps * e) @ pyr.jacobian(th + eps * e).T)
                 - np.linalg.det(pyr.jacobian(th - eps * e) @ pyr.jacobian(th - eps * e).T)) / (2 * eps)
                for e in np.eye(4)
            ]
        )  # fmt: skip
        np.testing.assert_allclose(d, fd_d, atol=1e-7)


def test_measure_gradient_general_array(rng):
    arr = six_cmg_array()
    th = rng.uniform(-3, 3, 6)
    eps = 1e-6
    fd = [
        (singularity_measure(arr.jacobian(th + eps * e)) - singularity_measure(arr.jacobian(th - eps * e)))
        / (2 * eps)
        for e in np.eye(6)
    ]
    np.testing.assert_allclose(measure_gradient(arr, th), fd, atol=1e-7)


def _elliptic_singular_angles(pyr):
    th = np.zeros(4)
    for _ in range(3000):
        th = th + 0.05 * pyr.jacobian(th)[0]
    return th


def test_singular_direction_at_elliptic_singularity(pyr):
    th = _elliptic_singular_angles(pyr)
    J = pyr.jacobian(th)
    assert singularity_measure(J) < 1e-4
    d = singular_direction(J)
    # The singular direction of the elliptic singularity along X is X itself.
    np.testing.assert_allclose(d, [1.0, 0.0, 0.0], atol=1e-4)
    assert np.linalg.norm(d.T @ J) < 1e-4
    # Finite everywhere, including at the singular state.
    assert np.all(np.isfinite(measure_gradient(pyr, th)))


def test_singular_direction_is_unit_least_gain(pyr, rng):
    J = pyr.jacobian(rng.uniform(-3, 3, 4))
    d = singular_direction(J)
    assert np.linalg.norm(d) == pytest.approx(1.0)
    sv = np.linalg.svd(J, compute_uv=False)
    assert np.linalg.norm(d @ J) == pytest.approx(sv[-1], rel=1e-10)
    assert d[np.argmax(np.abs(d))] > 0


def test_projections(pyr, rng):
    th = rng.uniform(-3, 3, 4)
    J = pyr.jacobian(th)
    g = measure_gradient(pyr, th)
    assert null_projection(g, J) == pytest.approx(g @ null_vector(J))
    x = rng.normal(size=4)
    assert torque_projection(g, x) == pytest.approx(g @ x)
    # The null projection is the rate of change of m along n.
    eps = 1e-6
    n = null_vector(J)
    dm = (
        singularity_measure(pyr.jacobian(th + eps * n)) - singularity_measure(pyr.jacobian(th - eps * n))
    ) / (2 * eps)
    assert null_projection(g, J) == pytest.approx(dm, abs=1e-7)


def test_projection_six_cmgs_nonnegative(rng):
    arr = six_cmg_array()
    th = rng.uniform(-3, 3, 6)
    assert null_projection(measure_gradient(arr, th), arr.jacobian(th)) >= 0.0


def test_shape_errors():
    with pytest.raises(ShapeError):
        singularity_measure(np.zeros((2, 4)))
    with pytest.raises(ShapeError):
        null_vector(np.zeros(4))
    with pytest.raises(ShapeError):
        singular_direction(np.zeros((2, 3, 4)))
