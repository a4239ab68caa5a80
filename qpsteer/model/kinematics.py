r"""One gimbal state's kinematics: :class:`ArrayState`, and the same quantities for a batch of states.

Everything a steering law, the singularity tools, the QP formulation and the figures need at one
state :math:`\theta` is computed here, once:

- the Jacobian :math:`J` (3 x n, N m s / rad) and :math:`A = J J^T`;
- the singularity measure :math:`m = \sqrt{\det(J J^T)}` (N^3 m^3 s^3);
- for n = 4 the cofactor null vector :math:`C_i = (-1)^{i+1} \det J_i` of eq. (5), with
  :math:`J C = 0` and :math:`\langle C, C \rangle = \det(J J^T) = m^2` (eq. (6), Binet-Cauchy);
  for n > 4 an orthonormal basis of the null space (from the SVD);
- the damped solve :math:`J^T (J J^T + k I)^{-1} b` (the SR inverse, the pseudoinverse at k = 0) and
  the truncated-SVD least-squares solve for exactly singular states.

Build an :class:`ArrayState` with :meth:`qpsteer.CMGArray.state`. Per-step work for n = 4 is a few
dozen flops, so the state is computed in plain Python floats (numpy's per-call overhead, about 1 us,
would dominate a 3 x 4 problem). The module functions (:func:`measure`, :func:`cofactor`,
:func:`null_basis`) are the general numpy path, vectorised over a leading batch axis; the tests hold
the plain-float path to them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import H0_MAX, FloatArray, real_array
from qpsteer.errors import MagnitudeError, NonFiniteError, ShapeError

__all__ = [
    "PINV_SVD_SWITCH",
    "SINGULAR_RCOND",
    "ArrayGeometry",
    "ArrayState",
    "as_jacobian",
    "cofactor",
    "cofactor4",
    "cramer3",
    "det3",
    "measure",
    "null_basis",
]

#: Singular values below ``SINGULAR_RCOND * sigma_max`` count as zero: the Jacobian is singular.
SINGULAR_RCOND = 1e-12
#: Below this m (relative to ``max(h0)**3``) the pseudoinverse is computed from the SVD of J rather
#: than from J J^T.
PINV_SVD_SWITCH = 1e-3

#: Signs of the cofactor vector, ``(-1)^(i+1)`` for i = 1..4.
_COFACTOR_SIGNS = np.array([1.0, -1.0, 1.0, -1.0])


def as_jacobian(J: ArrayLike) -> FloatArray:
    """``J`` as a finite float array of shape (3, n) or (..., 3, n) with n >= 3.

    Raises:
        InputTypeError: ``J`` is not real numbers.
        ShapeError: ``J`` has another shape (or is ragged).
        NonFiniteError: ``J`` has a NaN or an infinity (no measure, null vector or SVD exists then).
        MagnitudeError: An entry exceeds ``H0_MAX`` (1e12 N m s / rad), more than any array of
            accepted rotor momenta has; beyond it ``m^2 ~ |J|^6`` could overflow into NaN.
    """
    arr = real_array(J, "J", "shape (3, n) or (..., 3, n)")
    if arr.ndim < 2 or arr.shape[-2] != 3 or arr.shape[-1] < 3:
        raise ShapeError(f"J must have shape (3, n) or (..., 3, n) with n >= 3, got {arr.shape}")
    if arr.size:
        peak = float(np.max(np.abs(arr)))
        if not np.isfinite(peak):
            raise NonFiniteError("J must be finite (no NaN or inf)")
        if peak > H0_MAX:
            raise MagnitudeError(f"J entries must be <= {H0_MAX:g} N m s / rad in magnitude, got {peak:.6g}")
    return arr


def measure(J: ArrayLike) -> FloatArray:
    r""":math:`m = \sqrt{\det(J J^T)}` for a Jacobian (3, n) or a batch (..., 3, n); never NaN.

    For n = 4 it is the norm of the cofactor vector (Binet-Cauchy: never negative, and accurate near
    m = 0, where the determinant of :math:`J J^T` loses half its digits); otherwise the determinant,
    with a round-off negative value clipped to 0.
    """
    arr = as_jacobian(J)
    if arr.shape[-1] == 4:
        return np.sqrt(np.sum(cofactor(arr) ** 2, axis=-1))
    d = np.linalg.det(arr @ np.swapaxes(arr, -1, -2))
    return np.sqrt(np.maximum(d, 0.0))


def cofactor(J: ArrayLike) -> FloatArray:
    r"""The cofactor null vector of eq. (5), :math:`C_i = (-1)^{i+1} \det J_i`, shape (..., 4).

    :math:`J_i` is J without column i (1-based): C is the generalised cross product of the three
    rows of J, so :math:`J C = 0` and :math:`|C| = m`. Batched over leading axes.

    Raises:
        ShapeError: J is not (..., 3, 4).
    """
    arr = as_jacobian(J)
    if arr.shape[-1] != 4:
        raise ShapeError(f"the cofactor null vector needs n = 4 CMGs, J has shape {arr.shape}")
    r = np.moveaxis(arr, (-2, -1), (0, 1))  # (3, 4, ...): rows, then their entries
    return np.stack(cofactor4(r[0], r[1], r[2]), axis=-1)


def null_basis(J: ArrayLike) -> FloatArray:
    """An orthonormal basis of the null space of one Jacobian (3, n), shape (n, n - 3), from the SVD.

    Away from singular states the null space has dimension n - 3; at a singular state the basis
    returned still has n - 3 columns (the right singular vectors of the n - 3 zero singular values
    that always exist, not the extra one). For n = 3 the result has shape (3, 0).
    """
    arr = as_jacobian(J)
    if arr.ndim != 2:
        raise ShapeError(f"null_basis takes one Jacobian of shape (3, n), got {arr.shape}")
    _, _, vt = np.linalg.svd(arr)
    return np.ascontiguousarray(vt[3:].T)


class ArrayGeometry(Protocol):
    """What an :class:`ArrayState` reads of its array (a :class:`qpsteer.CMGArray`)."""

    @property
    def n(self) -> int:
        """Number of CMGs."""

    @property
    def float_rows(self) -> tuple[tuple[list[float], ...], tuple[list[float], ...]]:
        """The rows of the scaled rotor and torque columns R and T (3 x n each), as plain floats."""

    @property
    def h_ref(self) -> float:
        """The largest rotor momentum, N m s."""

    def momentum(self, theta: ArrayLike) -> FloatArray:
        """The array momentum at ``theta``, N m s."""


def cofactor4(r0: Sequence[Any], r1: Sequence[Any], r2: Sequence[Any]) -> list[Any]:
    r"""The cofactor null vector of a 3 x 4 J from its rows: :math:`C_i = (-1)^{i+1} \det J_i`.

    The one form of this formula: the per-state path (:class:`ArrayState`) gives it lists of floats,
    the batched one (:class:`~qpsteer.model.kinematics_batch.BatchState`) rows of arrays, codegen
    (:mod:`qpsteer.codegen.canon_linalg`) CasADi expressions, with the same operations in the same
    order. (The C form is ``qps_cofactor4`` in ``qpsteer/native/steer_core.h``; tests hold them equal.)

    Args:
        r0: The first row of J, four entries (floats, arrays of one shape, or expressions).
        r1: The second row, of the same kind.
        r2: The third row, of the same kind.

    Returns:
        ``[C0, C1, C2, C3]``: the generalised cross product of the rows, ``J C = 0`` and ``|C| = m``.
    """
    a0, a1, a2, a3 = r0
    b0, b1, b2, b3 = r1
    c0, c1, c2, c3 = r2
    # 2 x 2 minors of rows 1 and 2: p_ij = b_i c_j - b_j c_i.
    p01 = b0 * c1 - b1 * c0
    p02 = b0 * c2 - b2 * c0
    p03 = b0 * c3 - b3 * c0
    p12 = b1 * c2 - b2 * c1
    p13 = b1 * c3 - b3 * c1
    p23 = b2 * c3 - b3 * c2
    return [
        a1 * p23 - a2 * p13 + a3 * p12,
        a2 * p03 - a0 * p23 - a3 * p02,
        a0 * p13 - a1 * p03 + a3 * p01,
        a1 * p02 - a0 * p12 - a2 * p01,
    ]


def det3(A: Sequence[Any]) -> Any:
    """The determinant of a symmetric 3 x 3 ``A = (a00, a01, a02, a11, a12, a22)`` (any arithmetic).

    The one form of it (the C form is ``qps_det3`` in ``qpsteer/native/steer_core.h``).
    """
    a00, a01, a02, a11, a12, a22 = A
    return a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)


def cramer3(A: Any, b: Any, reciprocal: Callable[[Any], Any] | None = None) -> tuple[Any, Any, Any]:
    r""":math:`A^{-1} b` for a symmetric 3 x 3 A by Cramer's rule: the adjugate over the determinant.

    The one form of this solve: the per-state path (:meth:`ArrayState.solve_damped`) gives it
    floats, the batched one (:func:`qpsteer.model.kinematics_batch.solve_sym3`) arrays of one shape,
    codegen CasADi expressions, with the same operations in the same order. (The C form is
    ``qps_solve3`` in ``qpsteer/native/steer_core.h``; tests hold them equal.)

    Args:
        A: ``(a00, a01, a02, a11, a12, a22)``, floats, arrays or expressions.
        b: ``(b0, b1, b2)``, of the same kind.
        reciprocal: How ``1 / det`` is formed (default ``1.0 / det``). CasADi rewrites
            ``x * (1 / det)`` as ``x / det`` (another rounding) unless it is written ``2 / (2 det)``,
            the same bits.

    Returns:
        ``(y0, y1, y2)``. A singular A divides by zero: ZeroDivisionError for floats (the callers
        switch to the SVD before), inf or NaN for arrays (the batched caller masks them).
    """
    a00, a01, a02, a11, a12, a22 = A
    b0, b1, b2 = b
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv = 1.0 / det if reciprocal is None else reciprocal(det)
    return (
        (c00 * b0 + c01 * b1 + c02 * b2) * inv,
        (c01 * b0 + c11 * b1 + c12 * b2) * inv,
        (c02 * b0 + c12 * b1 + c22 * b2) * inv,
    )


class ArrayState:
    r"""The kinematics of one CMG array at one gimbal state (build with :meth:`CMGArray.state`).

    Attributes:
        array: The CMG array.
        theta: Gimbal angles, rad, shape (n,).
        n: Number of CMGs.
        rows: The three rows of J, each a list of n floats (N m s / rad).
        A: ``J J^T`` as nested tuples (3 x 3, symmetric).
        m: ``sqrt(det(J J^T))``.
        scale3: ``max(h0)**3``, the scale of m.
        cofactor: For n = 4 the cofactor null vector (a list of 4 floats, ``|cofactor| = m``), else
            None.
    """

    __slots__ = ("A", "array", "cofactor", "m", "n", "rows", "scale3", "theta")

    def __init__(self, array: ArrayGeometry, theta: FloatArray) -> None:
        self.array = array
        n = array.n
        th = theta.tolist()
        (R0, R1, R2), (T0, T1, T2) = array.float_rows
        if n == 4:
            t0, t1, t2, t3 = th
            c0, c1, c2, c3 = math.cos(t0), math.cos(t1), math.cos(t2), math.cos(t3)
            s0, s1, s2, s3 = math.sin(t0), math.sin(t1), math.sin(t2), math.sin(t3)
            r0 = [
                T0[0] * c0 - R0[0] * s0,
                T0[1] * c1 - R0[1] * s1,
                T0[2] * c2 - R0[2] * s2,
                T0[3] * c3 - R0[3] * s3,
            ]
            r1 = [
                T1[0] * c0 - R1[0] * s0,
                T1[1] * c1 - R1[1] * s1,
                T1[2] * c2 - R1[2] * s2,
                T1[3] * c3 - R1[3] * s3,
            ]
            r2 = [
                T2[0] * c0 - R2[0] * s0,
                T2[1] * c1 - R2[1] * s1,
                T2[2] * c2 - R2[2] * s2,
                T2[3] * c3 - R2[3] * s3,
            ]
        else:
            c = list(map(math.cos, th))
            s = list(map(math.sin, th))
            r0 = [tt * cc - rr * ss for tt, rr, cc, ss in zip(T0, R0, c, s)]
            r1 = [tt * cc - rr * ss for tt, rr, cc, ss in zip(T1, R1, c, s)]
            r2 = [tt * cc - rr * ss for tt, rr, cc, ss in zip(T2, R2, c, s)]
        self.rows = (r0, r1, r2)
        self.theta = theta
        self.n = n
        self.scale3 = array.h_ref**3
        if n == 4:
            a0, a1, a2, a3 = r0
            b0, b1, b2, b3 = r1
            c0, c1, c2, c3 = r2
            a01 = a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3
            a02 = a0 * c0 + a1 * c1 + a2 * c2 + a3 * c3
            a12 = b0 * c0 + b1 * c1 + b2 * c2 + b3 * c3
            self.A = (
                (a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3, a01, a02),
                (a01, b0 * b0 + b1 * b1 + b2 * b2 + b3 * b3, a12),
                (a02, a12, c0 * c0 + c1 * c1 + c2 * c2 + c3 * c3),
            )
            cof = cofactor4(r0, r1, r2)
            self.cofactor: list[float] | None = cof
            k0, k1, k2, k3 = cof
            # Binet-Cauchy: det(J J^T) = sum of squared 3 x 3 minors, never negative.
            self.m = math.sqrt(k0 * k0 + k1 * k1 + k2 * k2 + k3 * k3)
        else:
            a01, a02, a12 = _dot(r0, r1), _dot(r0, r2), _dot(r1, r2)
            self.A = (
                (_dot(r0, r0), a01, a02),
                (a01, _dot(r1, r1), a12),
                (a02, a12, _dot(r2, r2)),
            )
            self.cofactor = None
            self.m = math.sqrt(max(det3((self.A[0][0], a01, a02, self.A[1][1], a12, self.A[2][2])), 0.0))

    def __repr__(self) -> str:
        return f"ArrayState(n={self.n}, theta={self.theta.tolist()}, m={self.m:.6g})"

    def jacobian(self) -> FloatArray:
        """J as a numpy array, shape (3, n), N m s / rad."""
        return np.array(self.rows)

    def gram(self) -> FloatArray:
        """``J J^T`` as a numpy array, shape (3, 3)."""
        return np.array(self.A)

    def momentum(self) -> FloatArray:
        """The array momentum ``f(theta)``, N m s, shape (3,)."""
        return self.array.momentum(self.theta)

    def null_vector(self) -> FloatArray:
        """The cofactor null vector (n = 4, shape (4,)) or an orthonormal null basis (n > 4, (n, n - 3))."""
        if self.cofactor is not None:
            return np.array(self.cofactor)
        return null_basis(self.jacobian())

    def apply(self, x: list[float]) -> list[float]:
        """``J x`` for a list of n floats."""
        return [_dot(r, x) for r in self.rows]

    def apply_transpose(self, y: Sequence[float]) -> list[float]:
        """``J^T y`` for a list of 3 floats."""
        r0, r1, r2 = self.rows
        y0, y1, y2 = y
        return [a * y0 + b * y1 + c * y2 for a, b, c in zip(r0, r1, r2)]

    def solve_damped(self, b: list[float], k: float) -> list[float] | None:
        """``J^T (J J^T + k I)^{-1} b`` by Cramer's rule on the 3 x 3 system.

        Returns None when the system is too ill-conditioned for it (k = 0 and m below
        ``PINV_SVD_SWITCH * max(h0)**3``); the caller then uses :meth:`pinv_svd`.
        """
        if k == 0.0 and self.m < PINV_SVD_SWITCH * self.scale3:
            return None
        (a00, a01, a02), (_, a11, a12), (_, _, a22) = self.A
        return self.apply_transpose(cramer3((a00 + k, a01, a02, a11 + k, a12, a22 + k), b))

    def pinv_svd(self, b: list[float]) -> tuple[list[float], bool]:
        """Minimum-norm least-squares ``J^+ b`` from the SVD, truncated at ``SINGULAR_RCOND``.

        Returns the rates and whether J is singular to working precision.
        """
        u, sv, vt = np.linalg.svd(self.jacobian(), full_matrices=False)
        cutoff = SINGULAR_RCOND * sv[0]
        keep = sv > cutoff
        coeff = np.where(keep, (u.T @ np.asarray(b)) / np.where(keep, sv, 1.0), 0.0)
        return (vt.T @ coeff).tolist(), not bool(keep.all())

    def solve(self, b: list[float], k: float) -> tuple[list[float], bool]:
        """The damped solve, or the truncated SVD where it is too ill-conditioned; and ``singular``."""
        x = self.solve_damped(b, k)
        if x is None:
            return self.pinv_svd(b)
        return x, False

    def null_part(self, x: list[float]) -> list[float]:
        """The projection of rates ``x`` onto the null space of J (``J null = 0`` to round-off)."""
        cof = self.cofactor
        if cof is not None:
            m2 = self.m * self.m
            if m2 <= 1e-24 * self.scale3 * self.scale3:
                return [0.0] * self.n
            s = sum([c * v for c, v in zip(cof, x)]) / m2
            return [s * c for c in cof]
        xa = np.array(x)
        J = self.jacobian()
        return (xa - np.linalg.pinv(J) @ (J @ xa)).tolist()


def _dot(a: list[float], b: list[float]) -> float:
    return sum([x * y for x, y in zip(a, b)])
