r"""Singularity tools: the measure m, null vector, gradient of m, singular direction, projections.

All functions take a Jacobian ``J`` of shape (3, n) (N m s / rad) and accept a batch (..., 3, n)
where noted. Bad input raises a named error, never a numpy one: a ``J`` of strings or bools
(:class:`~qpsteer.errors.InputTypeError`), of the wrong shape (``ShapeError``), with NaN or inf
(``NonFiniteError``: no measure, null vector or SVD exists), or with entries beyond 1e12
(``MagnitudeError``). For the four-CMG pyramid at zero gimbal angles :math:`m = 4 \cos^2\beta \sin\beta`.
The measure and the null vector are those of :mod:`qpsteer.model.kinematics` (one definition, used by
every law as well).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, check_finite, real_array
from qpsteer.errors import ShapeError
from qpsteer.model.array import CMGArray, check_array
from qpsteer.model.atlas import (
    Envelope,
    SingularSurfaces,
    envelope,
    fibonacci_sphere,
    sign_sets,
    singular_surfaces,
)
from qpsteer.model.kinematics import as_jacobian, cofactor, measure, null_basis

__all__ = [
    "Envelope",
    "SingularSurfaces",
    "adjugate3",
    "det_gradient",
    "envelope",
    "fibonacci_sphere",
    "measure_gradient",
    "null_projection",
    "null_projections",
    "null_vector",
    "sign_sets",
    "singular_direction",
    "singular_surfaces",
    "singularity_measure",
    "torque_projection",
]

#: Below this m, :func:`measure_gradient` returns 0: m is not differentiable where it vanishes.
M_GRADIENT_FLOOR = 1e-12


def singularity_measure(J: ArrayLike) -> FloatArray | float:
    r"""Singularity measure :math:`m = \sqrt{\det(J J^T)}` (0 at a singular state).

    Args:
        J: Jacobian, shape (3, n) or a batch (..., 3, n).

    Returns:
        A float, or an array of shape (...) for a batch. Never NaN: a round-off negative
        determinant is clipped to 0.
    """
    arr = as_jacobian(J)
    m = measure(arr)
    return float(m) if arr.ndim == 2 else m


def null_vector(J: ArrayLike) -> FloatArray:
    r"""Jacobian null vector (n = 4) or an orthonormal null-space basis (n > 4).

    For n = 4 this is the cofactor vector of eq. (5), :math:`C_i = (-1)^{i+1} \det(J_i)` with
    :math:`J_i` the Jacobian without column i (1-based), the generalised cross product of the rows
    of J. It satisfies :math:`J C = 0` and :math:`\langle C, C \rangle = \det(J J^T) = m^2`
    (Binet-Cauchy, eq. (6)), so it vanishes at a singular state and must be normalised before use.

    For n > 4 the null space has dimension n - 3 (away from singular states) and no cofactor vector
    exists; an orthonormal basis of shape (n, n - 3) is returned, from the SVD. For n = 3 the
    result has shape (3, 0).

    Args:
        J: Jacobian, shape (3, n); for n = 4 also a batch (..., 3, 4).
    """
    arr = as_jacobian(J)
    if arr.shape[-1] == 4:
        return cofactor(arr)
    if arr.ndim != 2:
        raise ShapeError(f"a batched J is supported for n = 4 only, got shape {arr.shape}")
    return null_basis(arr)


def adjugate3(A: FloatArray) -> FloatArray:
    """Adjugate of a 3 x 3 matrix (``adj(A) A = det(A) I``), defined also where A is singular."""
    a = np.asarray(A, dtype=float)
    c0 = np.cross(a[..., 1, :], a[..., 2, :])
    c1 = np.cross(a[..., 2, :], a[..., 0, :])
    c2 = np.cross(a[..., 0, :], a[..., 1, :])
    return np.swapaxes(np.stack([c0, c1, c2], axis=-2), -1, -2)


def det_gradient(array: CMGArray, theta: ArrayLike) -> FloatArray:
    r"""Gradient of :math:`m^2 = \det(J J^T)` with respect to the gimbal angles, shape (n,).

    With :math:`\partial J / \partial \theta_j = -h_j e_j^T` (the second derivative of a rotor's
    momentum is minus itself), Jacobi's formula gives
    :math:`\partial \det(A) / \partial \theta_j = -2\, J_j^T \operatorname{adj}(A)\, h_j`, with
    :math:`A = J J^T`. This is smooth everywhere, including at singular states.

    Args:
        array: The CMG array.
        theta: Gimbal angles, rad, shape (n,) or a batch (N, n) (then the result is (N, n)).
    """
    th = _angles(array, theta)
    J = array.jacobian(th)
    H = array.rotor_momenta(th)
    adj = adjugate3(J @ np.swapaxes(J, -1, -2))
    return -2.0 * np.einsum("...ij,...ik,...kj->...j", J, adj, H)


def measure_gradient(array: CMGArray, theta: ArrayLike) -> FloatArray:
    r"""Gradient :math:`\partial m / \partial \theta` of the singularity measure, 1/rad, shape (n,).

    Computed as :func:`det_gradient` divided by :math:`2m`. Where :math:`m <` ``M_GRADIENT_FLOOR``
    the measure is not differentiable (it behaves like a distance to the singular surface) and
    zeros are returned, so the output is always finite. ``theta`` may be a batch (N, n).
    """
    th = _angles(array, theta)
    m = np.asarray(measure(array.jacobian(th)))
    ok = m >= M_GRADIENT_FLOOR
    grad = det_gradient(array, th) / (2.0 * np.where(ok, m, 1.0))[..., None]
    return np.where(ok[..., None], grad, 0.0)


def singular_direction(J: ArrayLike) -> FloatArray:
    """Unit momentum direction of least gain: the left singular vector of the smallest singular value.

    At a singular state no gimbal rate produces torque along it. The sign is fixed so that the
    component of largest magnitude is positive. Shape (3,).
    """
    arr = as_jacobian(J)
    if arr.ndim != 2:
        raise ShapeError(f"J must have shape (3, n), got {arr.shape}")
    u, _, _ = np.linalg.svd(arr)
    d = u[:, -1]
    return d if d[np.argmax(np.abs(d))] >= 0 else -d


def null_projection(grad_m: ArrayLike, J: ArrayLike) -> float:
    r"""Null projection :math:`\nabla m \cdot n` plotted in Figs. 2-7 (MAG = abs, DIR = sign).

    For n = 4, ``n`` is the cofactor null vector of :func:`null_vector` (as in the paper, not
    normalised). For n > 4 there is no single null direction: the norm of the projection of
    :math:`\nabla m` onto the null space is returned instead (non-negative). Zero means the gimbals
    are not locally redistributable, eq. (7).
    """
    nv = null_vector(J)
    g = _row(grad_m, nv.shape[0], "grad_m")
    if nv.ndim == 1:
        return float(g @ nv)
    return float(np.linalg.norm(g @ nv))


def null_projections(grad_m: ArrayLike, J: ArrayLike) -> FloatArray:
    """:func:`null_projection` for a batch: ``grad_m`` (N, n) and ``J`` (N, 3, n), shape (N,)."""
    arr = as_jacobian(J)
    g = real_array(grad_m, "grad_m", f"shape (N, {arr.shape[-1]})")
    if g.shape != arr.shape[:-2] + arr.shape[-1:]:
        raise ShapeError(
            f"grad_m must have shape {arr.shape[:-2] + arr.shape[-1:]} to match J, got {g.shape}"
        )
    check_finite(g, "grad_m")
    if arr.shape[-1] == 4:
        return np.einsum("...i,...i->...", g, cofactor(arr))
    return np.array([null_projection(gi, Ji) for gi, Ji in zip(g, arr)])


def torque_projection(grad_m: ArrayLike, particular: ArrayLike) -> float:
    r"""Torque projection :math:`\nabla m \cdot \dot\theta_P` of the torque-producing rates, eq. (8).

    Negative values mean the particular solution itself is driving the array towards a singular
    state (the mechanism by which the pseudoinverse becomes singular).
    """
    g = real_array(grad_m, "grad_m", "shape (n,)")
    if g.ndim != 1:
        raise ShapeError(f"grad_m must have shape (n,), got {g.shape}")
    check_finite(g, "grad_m")
    return float(g @ _row(particular, g.shape[0], "particular"))


def _angles(array: CMGArray, theta: ArrayLike) -> FloatArray:
    check_array(array)
    return real_array(theta, "theta", f"shape ({array.n},) or (N, {array.n}) rad")


def _row(value: ArrayLike, n: int, name: str) -> FloatArray:
    v = real_array(value, name, f"shape ({n},)")
    if v.shape != (n,):
        raise ShapeError(f"{name} must have shape ({n},), got {v.shape}")
    check_finite(v, name)
    return v
