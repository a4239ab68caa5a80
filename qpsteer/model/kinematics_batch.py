r"""The kinematics of one array at N gimbal states at once: :class:`BatchState`.

The batched counterpart of :class:`qpsteer.model.kinematics.ArrayState`, for ``law.rates_batch``: the same
quantities, from the same scaled columns ``array.R``, ``array.T``
(:math:`J_{:,i} = T_{:,i} \cos\theta_i - R_{:,i} \sin\theta_i`), written with the same explicit
component formulas in the same order of operations, each over a trailing batch axis of N states:

- J as three row blocks of shape (n, N) (row r, column i, state j is ``rows[r][i, j]``);
- :math:`A = J J^T` as its six distinct entries, each (N,);
- :math:`m = \sqrt{\det(J J^T)}` (N,): for n = 4 the norm of the cofactor null vector (4, N), else the
  3 x 3 determinant clipped at 0;
- the damped solve :math:`J^T (J J^T + k I)^{-1} b` by Cramer's rule (the closed-form 3 x 3 inverse,
  no ``np.linalg`` per row), the truncated-SVD solve (``np.linalg.svd`` on the few rows below
  ``PINV_SVD_SWITCH`` only) and the projection onto the null space.

Below ``SMALL_BATCH`` states (n = 4) the same formulas run in whole (3, n, N) numpy calls (fewer
calls: per-call overhead dominates a small batch), above it a column at a time (no large
temporaries); the two give the same bits.

Elementwise numpy arithmetic is IEEE arithmetic, so each row equals the per-state path to round-off
(bitwise where the operations are the same; the tests hold them to 1e-12 relative). Work per state
is a few dozen flops, so the batch costs about as much as a few dozen passes over N floats.
"""

from __future__ import annotations

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.model.kinematics import PINV_SVD_SWITCH, SINGULAR_RCOND, ArrayGeometry, cofactor4, cramer3, det3

__all__ = ["SMALL_BATCH", "BatchState", "solve_sym3", "trig"]

#: The six distinct entries of a symmetric 3 x 3 matrix per state: (a00, a01, a02, a11, a12, a22).
Sym3 = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]


def trig(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(cos(theta), sin(theta))``, elementwise: the one source of the batched paths' trigonometry.

    :class:`BatchState` and the native kernel (:mod:`qpsteer.native`, which computes no sine of its
    own) both take their cosines and sines from here, so the two agree bit for bit on any CPU,
    whichever implementation (libm or numpy's SIMD code) numpy's ``cos`` and ``sin`` run.

    Args:
        theta: Gimbal angles, rad, any shape (a contiguous array).
    """
    return np.cos(theta), np.sin(theta)


def solve_sym3(A: Sym3, b: tuple[FloatArray, FloatArray, FloatArray]) -> tuple[FloatArray, ...]:
    r""":math:`A^{-1} b` for N symmetric 3 x 3 systems: :func:`~qpsteer.model.kinematics.cramer3` on arrays.

    Args:
        A: The six entries ``(a00, a01, a02, a11, a12, a22)``, each shape (N,) (or scalars).
        b: The right-hand side, three arrays of shape (N,).

    Returns:
        ``(y0, y1, y2)``, each (N,); a singular A gives inf or NaN rows (the caller masks them).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return cramer3(A, b)


#: Below this many states (n = 4) :class:`BatchState` builds in whole (3, n, N) blocks; above it a
#: column at a time, which keeps every temporary of a block in the cache (and below glibc's mmap
#: threshold: a fresh 256 kB array costs its page faults).
SMALL_BATCH = 1024
#: The six (a, b) row pairs of J J^T: (0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2).
_A_LEFT, _A_RIGHT = np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 2, 2])
#: The 2 x 2 minors p_ij (i < j) of rows 1, 2 of J: 01, 02, 03, 12, 13, 23.
_P_I, _P_J = np.array([0, 0, 0, 1, 1, 2]), np.array([1, 2, 3, 2, 3, 3])
# The cofactor null vector, entry k = x1 p_y1 - x2 p_y2 +- x3 p_y3 (x: columns of row 0, y: minors):
# cof0 = a1 p23 - a2 p13 + a3 p12, cof1 = a2 p03 - a0 p23 - a3 p02,
# cof2 = a0 p13 - a1 p03 + a3 p01, cof3 = a1 p02 - a0 p12 - a2 p01 (the order of ArrayState).
_X1, _Y1 = np.array([1, 2, 0, 1]), np.array([5, 2, 4, 1])
_X2, _Y2 = np.array([2, 0, 1, 0]), np.array([4, 5, 2, 3])
_X3, _Y3 = np.array([3, 3, 3, 2]), np.array([3, 1, 0, 0])


def _sum_products(x: FloatArray, y: FloatArray) -> FloatArray:
    """``sum_i x[i] * y[i]`` over the leading axis, left to right (the order of the per-state sums)."""
    acc = x[0] * y[0]
    for i in range(1, x.shape[0]):
        acc += x[i] * y[i]
    return acc


class BatchState:
    r"""The kinematics of one CMG array at N gimbal states: the batched ArrayState.

    Args:
        array: The CMG array (a :class:`qpsteer.CMGArray`).
        theta: Gimbal angles, rad, shape (N, n), finite (validated by the caller).

    Attributes:
        array: The CMG array.
        theta: Gimbal angles, rad, shape (N, n).
        n: Number of CMGs.
        size: Number of states N.
        rows: The three rows of J, each shape (n, N), N m s / rad.
        A: ``J J^T`` as ``(a00, a01, a02, a11, a12, a22)``, each (N,).
        m: ``sqrt(det(J J^T))``, (N,).
        scale3: ``h_ref**3``, the scale of m.
        cofactor: For n = 4 the cofactor null vectors, shape (4, N) (``|cofactor| = m``), else None.
    """

    __slots__ = ("A", "array", "cofactor", "m", "n", "rows", "scale3", "size", "theta")

    def __init__(self, array: ArrayGeometry, theta: FloatArray) -> None:
        self.array = array
        self.theta = theta
        n = array.n
        self.n = n
        self.size = int(theta.shape[0])
        c, s = trig(np.ascontiguousarray(theta.T))
        self.scale3 = array.h_ref**3
        if self.size < SMALL_BATCH and n == 4:
            self._build_small(array, c, s)
            return
        (R0, R1, R2), (T0, T1, T2) = array.float_rows
        rows = np.empty((3, n, self.size))
        for r, (Tr, Rr) in enumerate(((T0, R0), (T1, R1), (T2, R2))):
            for i in range(n):  # a column at a time: a float times (N,) is faster than broadcasting
                np.subtract(Tr[i] * c[i], Rr[i] * s[i], out=rows[r, i])
        self.rows = (rows[0], rows[1], rows[2])
        r0, r1, r2 = self.rows
        self.A: Sym3 = (
            _sum_products(r0, r0),
            _sum_products(r0, r1),
            _sum_products(r0, r2),
            _sum_products(r1, r1),
            _sum_products(r1, r2),
            _sum_products(r2, r2),
        )
        if n == 4:
            cof = np.empty((4, self.size))
            cof[0], cof[1], cof[2], cof[3] = cofactor4(r0, r1, r2)
            self.cofactor: FloatArray | None = cof
            self.m = np.sqrt(_sum_products(cof, cof))
        else:
            self.cofactor = None
            self.m = np.sqrt(np.maximum(det3(self.A), 0.0))

    def _build_small(self, array: ArrayGeometry, c: FloatArray, s: FloatArray) -> None:
        """J, J J^T, the cofactor and m of a few states (n = 4) in whole (3, n, N) numpy calls.

        A few dozen calls instead of a hundred (the per-call overhead dominates a small batch); each
        element is computed by the same operations in the same order as the column-at-a-time path
        (:func:`~qpsteer.model.kinematics.cofactor4` laid out over the six minors at once;
        ``tests/model/test_kinematics_batch.py`` holds the two paths equal bit for bit).
        """
        R, T = (np.array(x, dtype=float) for x in array.float_rows)
        rows = T[:, :, None] * c
        rows -= R[:, :, None] * s
        self.rows = (rows[0], rows[1], rows[2])
        prod = rows[_A_LEFT] * rows[_A_RIGHT]  # (6, n, N): r_a[i] r_b[i] for the six (a, b)
        acc = prod[:, 0] + prod[:, 1]
        acc += prod[:, 2]
        acc += prod[:, 3]  # left to right, as _sum_products
        self.A = (acc[0], acc[1], acc[2], acc[3], acc[4], acc[5])
        r0, r1, r2 = self.rows
        p = r1[_P_I] * r2[_P_J]
        p -= r1[_P_J] * r2[_P_I]  # p_ij = b_i c_j - b_j c_i, (6, N)
        cof = r0[_X1] * p[_Y1]
        cof -= r0[_X2] * p[_Y2]
        third = r0[_X3] * p[_Y3]
        third[1::2] *= -1.0  # (x1 y1 - x2 y2) + x3 y3 for entries 0 and 2, - x3 y3 for 1 and 3
        cof += third
        self.cofactor = cof
        sq = cof * cof
        msq = sq[0] + sq[1]
        msq += sq[2]
        msq += sq[3]
        self.m = np.sqrt(msq, out=msq)

    def jacobian(self, rows: np.ndarray | slice | None = None) -> FloatArray:
        """J of every state (or of the states ``rows``, an index array), shape (N, 3, n)."""
        stacked = np.stack(self.rows)  # (3, n, N)
        if rows is not None:
            stacked = stacked[:, :, rows]
        return np.ascontiguousarray(stacked.transpose(2, 0, 1))

    def apply(self, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``J x`` for rates ``x`` of shape (n, N): three arrays (N,), summed left to right."""
        r0, r1, r2 = self.rows
        return _sum_products(r0, x), _sum_products(r1, x), _sum_products(r2, x)

    def apply_transpose(self, y: tuple[FloatArray, ...]) -> FloatArray:
        """``J^T y`` for ``y`` three arrays (N,): shape (n, N)."""
        r0, r1, r2 = self.rows
        y0, y1, y2 = y
        return r0 * y0 + r1 * y1 + r2 * y2

    def svd_rows(self, k: FloatArray | float) -> np.ndarray:
        """The states (indices) where the damped solve with weight ``k`` switches to the truncated SVD.

        That is ``k == 0`` and ``m < PINV_SVD_SWITCH * h_ref**3``, as in
        :meth:`~qpsteer.model.kinematics.ArrayState.solve_damped`.
        """
        return np.flatnonzero((np.asarray(k) == 0.0) & (self.m < PINV_SVD_SWITCH * self.scale3))

    def solve_damped(self, b: tuple[FloatArray, FloatArray, FloatArray], k: FloatArray | float) -> FloatArray:
        r""":math:`J^T (J J^T + k I)^{-1} b` by Cramer's rule, shape (n, N); k (N,) or a scalar, on J J^T.

        The rows of :meth:`svd_rows` are not meaningful here (inf or NaN); :meth:`solve` replaces them.
        """
        a00, a01, a02, a11, a12, a22 = self.A
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            y = solve_sym3((a00 + k, a01, a02, a11 + k, a12, a22 + k), b)
            return self.apply_transpose(y)

    def pinv_svd(
        self, b: tuple[FloatArray, FloatArray, FloatArray], rows: np.ndarray
    ) -> tuple[FloatArray, np.ndarray]:
        """Minimum-norm least squares ``J^+ b`` at the states ``rows`` (SVD truncated at ``SINGULAR_RCOND``).

        Returns:
            The rates, shape (n, len(rows)), and whether each J is singular to working precision.
        """
        u, sv, vt = np.linalg.svd(self.jacobian(rows), full_matrices=False)
        keep = sv > SINGULAR_RCOND * sv[:, :1]
        rhs = np.stack([bi[rows] for bi in b], axis=1)  # (M, 3)
        proj = np.einsum("mji,mj->mi", u, rhs)
        coeff = np.where(keep, proj / np.where(keep, sv, 1.0), 0.0)
        x = np.einsum("mji,mj->im", vt, coeff)
        return x, np.asarray(~keep.all(axis=1))

    def solve(
        self, b: tuple[FloatArray, FloatArray, FloatArray], k: FloatArray | float
    ) -> tuple[FloatArray, np.ndarray]:
        """The damped solve, or the truncated SVD where it is too ill-conditioned; and ``singular`` (N,)."""
        x = self.solve_damped(b, k)
        singular = np.zeros(self.size, dtype=bool)
        rows = self.svd_rows(k)
        if rows.size:
            x[:, rows], singular[rows] = self.pinv_svd(b, rows)
        return x, singular

    def null_part(self, x: FloatArray) -> FloatArray:
        """The projection of rates ``x`` (n, N) onto the null space of J, shape (n, N)."""
        cof = self.cofactor
        if cof is not None:
            m2 = self.m * self.m
            tiny = m2 <= 1e-24 * self.scale3 * self.scale3
            with np.errstate(divide="ignore", invalid="ignore"):
                s = _sum_products(cof, x) / m2
            s[tiny] = 0.0
            return s * cof
        J = self.jacobian()
        jx = np.einsum("nri,in->nr", J, x)
        return x - np.einsum("nir,nr->in", np.linalg.pinv(J), jx)
