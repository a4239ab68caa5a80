r"""Unit quaternions for attitude: scalar first, body-to-inertial.

Conventions (every function of :mod:`qpsteer.attitude` uses them):

- **Scalar first**: :math:`q = (q_0, q_1, q_2, q_3) = (\cos\frac{\phi}{2}, \hat e \sin\frac{\phi}{2})`,
  a rotation by :math:`\phi` (rad) about the unit axis :math:`\hat e`.
- **Body to inertial**: ``q`` is the attitude of the body frame B relative to the inertial frame I and
  rotates body-frame components into inertial ones, :math:`v_I = q \otimes (0, v_B) \otimes q^*`
  (:func:`rotate`, :func:`to_matrix`).
- **Hamilton product** :math:`p \otimes q` (:func:`multiply`), so that composing rotations reads
  left to right from the outer frame: :math:`q_{IB} = q_{IR} \otimes q_{RB}`.
- **Kinematics** with the body rate :math:`\omega` (rad/s, body frame):
  :math:`\dot q = \tfrac12\, q \otimes (0, \omega)` (:func:`derivative`).
- **Error quaternion** (:func:`error`): :math:`q_e = q_{ref}^* \otimes q`, the attitude of the body
  relative to the reference frame, its vector part in body (= reference, to first order)
  components, with the sign chosen so that :math:`q_{e,0} \ge 0`: the shortest rotation, angle in
  [0, pi]. :func:`error_angle` is :math:`2\,\mathrm{atan2}(|q_{e,vec}|, |q_{e,0}|)`.

The integrators renormalise after every step (:func:`normalize`); a quaternion of zero or non-finite
norm raises :class:`~qpsteer.errors.NonFiniteError` there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_vector, float_list
from qpsteer.errors import NonFiniteError, ParameterError

__all__ = [
    "IDENTITY", "as_quaternion", "axis_angle", "axis_angle_list", "conjugate", "derivative", "error",
    "error_angle", "error_list", "from_axis_angle", "multiply", "multiply_list", "normalize", "rotate",
    "rotate_list", "to_matrix",
]  # fmt: skip

#: The identity rotation, scalar first.
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def as_quaternion(value: Any, name: str = "q") -> FloatArray:
    """``value`` as a unit quaternion (4,), scalar first, renormalised.

    Raises:
        InputTypeError, ShapeError, NonFiniteError: Not a finite real (4,) vector.
        ParameterError: Its norm differs from 1 by more than 1e-6 (a unit quaternion is expected;
            a zero or unnormalised vector is a mistake, not an attitude).
    """
    q = as_vector(value, 4, name)
    norm = math.sqrt(float(q @ q))
    if abs(norm - 1.0) > 1e-6:
        raise ParameterError(
            f"{name} must be a unit quaternion (scalar first, |q| = 1 to 1e-6), "
            f"got {q.tolist()} (|q| = {norm:.6g})"
        )
    return q / norm


def multiply(p: FloatArray, q: FloatArray) -> FloatArray:
    """Hamilton product ``p (x) q`` of two quaternions (4,), scalar first."""
    return np.array(multiply_list(float_list(p), float_list(q)))


def multiply_list(p: Sequence[Any], q: Sequence[Any]) -> list[Any]:
    """:func:`multiply` on two sequences of four floats, as a list (the scalar arithmetic of one step).

    Four columns of N rows each give the N products' columns: the same operations, the same bits.
    """
    p0, p1, p2, p3 = p
    q0, q1, q2, q3 = q
    return [
        p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
        p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
        p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
        p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0,
    ]


def conjugate(q: FloatArray) -> FloatArray:
    """The conjugate ``(q0, -q_vec)``: the inverse rotation of a unit quaternion."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def normalize(q: FloatArray) -> FloatArray:
    """``q / |q|``.

    Raises:
        NonFiniteError: ``|q|`` is zero (below 1e-12) or not finite.
    """
    norm = math.sqrt(float(q @ q))
    if not (math.isfinite(norm) and norm > 1e-12):
        raise NonFiniteError(f"the attitude quaternion has norm {norm!r}; cannot renormalise it")
    return q / norm


def derivative(q: FloatArray, omega: FloatArray) -> FloatArray:
    """``q_dot = 1/2 q (x) (0, omega)``, 1/s: q (4,) body to inertial, omega (3,) rad/s in the body frame."""
    q0, q1, q2, q3 = q
    w1, w2, w3 = omega
    return 0.5 * np.array(
        [
            -q1 * w1 - q2 * w2 - q3 * w3,
            q0 * w1 + q2 * w3 - q3 * w2,
            q0 * w2 - q1 * w3 + q3 * w1,
            q0 * w3 + q1 * w2 - q2 * w1,
        ]
    )


def to_matrix(q: FloatArray) -> FloatArray:
    """The rotation matrix R(q) (3, 3) of a unit quaternion, body to inertial: ``v_I = R(q) @ v_B``."""
    q0, q1, q2, q3 = q
    return np.array(
        [
            [1 - 2 * (q2 * q2 + q3 * q3), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
            [2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1 * q1 + q3 * q3), 2 * (q2 * q3 - q0 * q1)],
            [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2)],
        ]
    )


def rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    """Body-frame vectors ``v`` (3,) or (N, 3) in inertial components: ``q (x) (0, v) (x) q*``.

    ``q`` is one quaternion (4,) or one per row (N, 4) (then ``v`` is (N, 3)).
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    if q.shape == (4,) and v.shape == (3,):  # one vector (every control step): scalar arithmetic
        return np.array(rotate_list(q.tolist(), v.tolist()))
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def error(q: FloatArray, q_ref: FloatArray) -> FloatArray:
    """The error quaternion ``q_e = q_ref* (x) q`` (4,), sign chosen so that ``q_e[0] >= 0``.

    Args:
        q: Body attitude, body to inertial, (4,), unit.
        q_ref: Reference attitude, reference frame to inertial, (4,), unit.

    Returns:
        The body's attitude relative to the reference frame, the shortest of the two equivalent
        rotations; for a small error its vector part is half the rotation vector (rad).
    """
    return np.array(error_list(float_list(q), float_list(q_ref)))


def error_list(q: Sequence[Any], q_ref: Sequence[Any]) -> list[Any]:
    """:func:`error` on two sequences of four floats, as a list (or of four columns of N rows)."""
    r0, r1, r2, r3 = q_ref
    qe = multiply_list((r0, -r1, -r2, -r3), q)
    sign = (
        np.where(qe[0] < 0.0, -1.0, 1.0) if isinstance(qe[0], np.ndarray) else (-1.0 if qe[0] < 0.0 else 1.0)
    )
    return [v * sign for v in qe]  # times -1.0 or 1.0: exactly -v or v


def rotate_list(q: Sequence[Any], v: Sequence[Any]) -> list[Any]:
    """:func:`rotate` of one vector: ``q`` four floats, ``v`` three; the result as a list.

    The operations of the batched form's two cross products, in their order: the same bits.
    Columns of N rows work as the floats do.
    """
    w, x, y, z = q
    a, b, c = v
    t0, t1, t2 = 2.0 * (y * c - z * b), 2.0 * (z * a - x * c), 2.0 * (x * b - y * a)
    return [a + w * t0 + (y * t2 - z * t1), b + w * t1 + (z * t0 - x * t2), c + w * t2 + (x * t1 - y * t0)]


def error_angle(q: FloatArray, q_ref: FloatArray) -> FloatArray | float:
    """The angle (rad, in [0, pi]) of the rotation from ``q_ref`` to ``q``: one pair (4,) or rows (N, 4)."""
    q = np.asarray(q, dtype=float)
    q_ref = np.asarray(q_ref, dtype=float)
    scalar = np.abs(np.sum(q * q_ref, axis=-1))
    qe_vec = q_ref[..., :1] * q[..., 1:] - q[..., :1] * q_ref[..., 1:] - np.cross(q_ref[..., 1:], q[..., 1:])
    angle = 2.0 * np.arctan2(np.linalg.norm(qe_vec, axis=-1), scalar)
    return float(angle) if np.ndim(angle) == 0 else angle


def from_axis_angle(axis: Any, angle: float) -> FloatArray:
    """The quaternion of a rotation by ``angle`` (rad) about ``axis`` (3,), normalised here.

    Raises:
        InputTypeError, ShapeError, NonFiniteError: ``axis`` is not a finite real (3,) vector.
        NonFiniteError: ``axis`` is zero.
    """
    e = as_vector(axis, 3, "axis")
    norm = math.sqrt(float(e @ e))
    if norm < 1e-12:
        raise NonFiniteError(f"axis must be a nonzero vector, got {e.tolist()}")
    return axis_angle(e, norm, angle)


def axis_angle(axis: FloatArray, norm: float, angle: float) -> FloatArray:
    """:func:`from_axis_angle` of a checked float ``axis`` (3,) whose norm is ``norm`` (> 0): no checks.

    For a caller that turns about one axis many times (:class:`~qpsteer.attitude.EigenaxisSlew`).
    """
    return np.array(axis_angle_list(axis.tolist(), norm, angle))


def axis_angle_list(axis: Sequence[float], norm: float, angle: float) -> list[float]:
    """:func:`axis_angle` of an axis given as three floats, as a list."""
    half = 0.5 * float(angle)
    s = math.sin(half)
    a1, a2, a3 = axis
    return [math.cos(half), s * a1 / norm, s * a2 / norm, s * a3 / norm]
