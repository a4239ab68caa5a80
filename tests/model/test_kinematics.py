"""ArrayState (the one source of per-state kinematics) against the general numpy path and the math."""

import math

import numpy as np
import pytest
from conftest import BETA, fd_jacobian, six_cmg_array

import qpsteer
from qpsteer.errors import NonFiniteError, ShapeError
from qpsteer.model import kinematics, singularity
from qpsteer.model.kinematics import ArrayState

ARRAYS = [qpsteer.pyramid(), qpsteer.pyramid(30.0, h0=3.0), six_cmg_array()]


def _minors(J: np.ndarray) -> np.ndarray:
    """The cofactor vector written from its definition, (-1)^(i+1) det(J without column i)."""
    return np.array([(-1) ** i * np.linalg.det(np.delete(J, i, axis=1)) for i in range(J.shape[1])])


@pytest.mark.parametrize("array", ARRAYS, ids=["pyramid", "pyramid30-h3", "six"])
def test_state_matches_the_general_path(array, rng):
    for _ in range(100):
        th = rng.uniform(-np.pi, np.pi, array.n)
        st = array.state(th)
        J = array.jacobian(th)
        np.testing.assert_allclose(st.jacobian(), J, rtol=0, atol=1e-14 * array.h_ref)
        np.testing.assert_allclose(st.jacobian(), fd_jacobian(array, th), atol=1e-8 * array.h_ref)
        np.testing.assert_allclose(st.gram(), J @ J.T, atol=1e-13 * array.h_ref**2)
        det = np.linalg.det(J @ J.T)
        assert st.m == pytest.approx(math.sqrt(max(det, 0.0)), rel=1e-9, abs=1e-12 * array.h_ref**3)
        assert st.m == pytest.approx(float(kinematics.measure(J)), rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(st.momentum(), array.momentum(th), atol=1e-15 * array.h_ref)
        if array.n == 4:
            np.testing.assert_allclose(st.null_vector(), _minors(J), atol=1e-13 * array.h_ref**3)
            np.testing.assert_allclose(st.null_vector(), singularity.null_vector(J), atol=1e-15)
        else:
            N = st.null_vector()
            assert N.shape == (array.n, array.n - 3)
            np.testing.assert_allclose(J @ N, 0.0, atol=1e-12)
            np.testing.assert_allclose(N.T @ N, np.eye(array.n - 3), atol=1e-12)


def test_pyramid_values_at_zero(pyr):
    st = pyr.state(np.zeros(4))
    assert st.m == pytest.approx(4 * math.cos(BETA) ** 2 * math.sin(BETA), rel=1e-12)
    n = st.null_vector()
    np.testing.assert_allclose(st.jacobian() @ n, 0.0, atol=1e-15)
    assert n @ n == pytest.approx(st.m**2, rel=1e-12)


@pytest.mark.parametrize("k", [0.0, 0.05, 0.2])
def test_damped_solve_is_the_sr_inverse(pyr, rng, k):
    for _ in range(50):
        st = pyr.state(rng.uniform(-np.pi, np.pi, 4))
        b = rng.normal(size=3)
        J = st.jacobian()
        expected = J.T @ np.linalg.solve(J @ J.T + k * np.eye(3), b)
        x, singular = st.solve(b.tolist(), k)
        assert not singular
        np.testing.assert_allclose(x, expected, rtol=1e-9, atol=1e-12)


def test_truncated_svd_at_an_exact_singular_state(pyr):
    th = np.array([-math.pi / 2, 0.0, math.pi / 2, 0.0])  # h = (2 cos beta, 0, 0): elliptic
    st = pyr.state(th)
    assert st.m < 1e-12
    assert st.solve_damped([1.0, 0.0, 0.0], 0.0) is None
    x, singular = st.solve([1.0, 0.0, 0.0], 0.0)
    assert singular
    assert np.all(np.isfinite(x))


def test_null_part_projects_onto_the_null_space(pyr, rng):
    for array in (pyr, six_cmg_array()):
        st = array.state(rng.uniform(-np.pi, np.pi, array.n))
        x = rng.normal(size=array.n)
        null = np.array(st.null_part(x.tolist()))
        np.testing.assert_allclose(st.jacobian() @ null, 0.0, atol=1e-12)
        # The rest lies in the row space: orthogonal to the null part.
        assert (x - null) @ null == pytest.approx(0.0, abs=1e-12)


def test_batched_cofactor_equals_single(pyr, rng):
    th = rng.uniform(-np.pi, np.pi, (20, 4))
    J = pyr.jacobian(th)
    batch = kinematics.cofactor(J)
    for i in range(20):
        np.testing.assert_allclose(batch[i], pyr.state(th[i]).null_vector(), atol=1e-15)


def test_batched_singularity_tools_equal_single(pyr, rng):
    th = rng.uniform(-np.pi, np.pi, (30, 4))
    th[0] = [-math.pi / 2, 0.0, math.pi / 2, 0.0]  # exactly singular: gradient 0, finite
    J = pyr.jacobian(th)
    grads = singularity.measure_gradient(pyr, th)
    proj = singularity.null_projections(grads, J)
    for i in range(30):
        np.testing.assert_allclose(grads[i], singularity.measure_gradient(pyr, th[i]), atol=1e-14)
        assert proj[i] == pytest.approx(singularity.null_projection(grads[i], J[i]), abs=1e-14)
    assert np.all(np.isfinite(grads))


def test_state_validates_input(pyr):
    with pytest.raises(ShapeError):
        pyr.state(np.zeros(3))
    with pytest.raises(NonFiniteError):
        pyr.state([0.0, np.nan, 0.0, 0.0])
    assert isinstance(pyr.state([0, 0, 0, 0]), ArrayState)


def test_cofactor_needs_four(rng):
    with pytest.raises(ShapeError, match="n = 4"):
        kinematics.cofactor(six_cmg_array().jacobian(rng.uniform(-1, 1, 6)))
