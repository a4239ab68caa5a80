r"""The symbolic state and the 3 x 3 linear algebra of the canon laws' CasADi step functions.

Every quantity is written in the order :class:`qpsteer.model.kinematics.ArrayState` computes it (the rows
of J, :math:`A = J J^T`, the cofactor vector, m, the Cramer solve, ``J^T y``), so the CasADi
expressions round as the Python does. J is CasADi's derivative of :func:`qpsteer.model.symbolic.momentum_expr`
(one source of the kinematics; it equals ``ArrayState``'s rows bit for bit).

CasADi's SX has no SVD that generates C, so the SVD of J is built from the eigenvectors of
:math:`A = J J^T` (:func:`sym_eig3`: cyclic Jacobi rotations, a fixed number of sweeps unrolled):
:math:`u_i` the eigenvectors, :math:`\sigma_i = |J^T u_i|` (accurate to :math:`\epsilon \sigma_1`, as
LAPACK's, where the eigenvalue of the rounded A would not be) and :math:`v_i = J^T u_i / \sigma_i`.
The steering formulas use only the products :math:`v_i\, g(\sigma_i)\, u_i^T`, in which the signs of
the singular vectors cancel, so LAPACK's sign conventions need not be copied.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca

from qpsteer.model import kinematics as kin
from qpsteer.model.array import CMGArray
from qpsteer.model.symbolic import momentum_expr

__all__ = [
    "JACOBI_SWEEPS", "Rows", "SymState", "cofactor_measure", "cramer3", "det3", "dot", "gram_svd", "lsum",
    "pinv_svd", "smallest_eigvec3", "sym_eig3",
]  # fmt: skip

#: Cyclic Jacobi sweeps on a 3 x 3 symmetric matrix. Jacobi converges quadratically: four sweeps
#: reach round-off (``|A V - V L| < 2e-15 |A|`` on the test's matrices, near-double eigenvalues
#: included: tests/codegen/test_codegen_canon.py); six are unrolled.
JACOBI_SWEEPS = 6

SX = Any  # a CasADi SX scalar or matrix (untyped here: the bodies mix SX, floats and lists)


class Rows:
    """A symbolic 3 x n matrix by rows, with its Gram matrix: J, or a column-scaled ``J W^(1/2)``.

    Attributes:
        n: Number of columns.
        rows: The three rows, each a list of n SX scalars.
        A: ``rows rows^T`` as nested tuples (3 x 3, symmetric), summed as ``ArrayState`` sums it.
    """

    def __init__(self, rows: tuple[list[SX], list[SX], list[SX]]) -> None:
        r0, r1, r2 = self.rows = rows
        self.n = len(r0)
        a01, a02, a12 = dot(r0, r1), dot(r0, r2), dot(r1, r2)
        self.A = ((dot(r0, r0), a01, a02), (a01, dot(r1, r1), a12), (a02, a12, dot(r2, r2)))

    def scaled(self, root: list[float]) -> Rows:
        """The matrix with column j multiplied by ``root[j]`` (``J * root`` in numpy)."""
        r0, r1, r2 = ([x * w for x, w in zip(row, root)] for row in self.rows)
        return Rows((r0, r1, r2))

    def apply(self, x: list[SX]) -> list[SX]:
        """``J x`` for n SX scalars."""
        return [dot(r, x) for r in self.rows]

    def apply_transpose(self, y: list[SX]) -> list[SX]:
        """``J^T y`` for 3 SX scalars, in ``ArrayState.apply_transpose``'s order."""
        r0, r1, r2 = self.rows
        y0, y1, y2 = y
        return [a * y0 + b * y1 + c * y2 for a, b, c in zip(r0, r1, r2)]

    def torque_error(self, hdot: SX, total: list[SX]) -> list[SX]:
        """``hdot - J total``, N m, in :func:`qpsteer.laws.base.finish_step`'s order (left-to-right sums)."""
        return [hdot[i] - dot(r, total) for i, r in enumerate(self.rows)]


class SymState(Rows):
    """One symbolic gimbal state's kinematics: ``SymState(array, theta)`` for an SX column theta (n, 1).

    Attributes:
        theta: The gimbal angles, an SX column (n, 1), rad.
        n: Number of CMGs.
        rows: The three rows of J, each a list of n SX scalars (N m s / rad).
        A: ``J J^T`` as nested tuples of SX scalars (3 x 3, symmetric).
        cofactor: For n = 4 the cofactor null vector (4 SX scalars), else None.
        m: ``sqrt(det(J J^T))`` (N^3 m^3 s^3), as ``ArrayState.m``.
        m2: The SX expression whose square root is m (sum of squared cofactors, or ``det(A)``).
        h_ref: ``array.h_ref``, N m s; ``scale3`` its cube.
    """

    def __init__(self, array: CMGArray, theta: SX) -> None:
        self.theta = theta
        self.n = n = array.n
        self.h_ref = array.h_ref
        self.scale3 = array.h_ref**3
        J = ca.jacobian(momentum_expr(array, theta), theta)
        r0, r1, r2 = ([J[i, j] for j in range(n)] for i in range(3))
        super().__init__((r0, r1, r2))
        self.cofactor, self.m2, self.m = cofactor_measure(self)


def cofactor_measure(state: Rows) -> tuple[list[SX] | None, SX, SX]:
    """The cofactor null vector (n = 4, else None), m^2 and m of J, as :class:`ArrayState` computes them.

    Returns:
        The cofactor vector (4 SX scalars, or None for n != 4), the SX expression whose square root is
        m (the sum of squared cofactors, or ``det(J J^T)``) and m itself (N^3 m^3 s^3).
    """
    if state.n != 4:
        m2 = det3(state.A)
        return None, m2, ca.sqrt(ca.fmax(m2, 0.0))
    cof = kin.cofactor4(*state.rows)
    k0, k1, k2, k3 = cof
    m2 = k0 * k0 + k1 * k1 + k2 * k2 + k3 * k3
    return cof, m2, ca.sqrt(m2)


def lsum(terms: list[SX]) -> SX:
    """A left-to-right sum (Python's ``sum([...])`` order)."""
    out = terms[0]
    for x in terms[1:]:
        out = out + x
    return out


def dot(a: list[SX], b: list[SX]) -> SX:
    """``sum(x * y)`` from the left, as Python's ``sum([...])``."""
    return lsum([x * y for x, y in zip(a, b)])


def det3(A: tuple[tuple[SX, ...], ...]) -> SX:
    """Determinant of the symmetric 3 x 3 A (nested rows): :func:`qpsteer.model.kinematics.det3`."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A
    return kin.det3((a00, a01, a02, a11, a12, a22))


def cramer3(A: tuple[tuple[SX, ...], ...], b: list[SX], k: SX = 0.0) -> list[SX]:
    """``(A + k I)^-1 b`` for a symmetric 3 x 3 A by Cramer's rule, as ``ArrayState.solve_damped``."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A
    # 2 / (2 det) is 1 / det to the bit; written so, CasADi keeps it a factor instead of turning
    # ``x * (1 / det)`` into ``x / det`` (a different rounding from the Python's).
    return list(kin.cramer3((a00 + k, a01, a02, a11 + k, a12, a22 + k), b, lambda det: 2.0 / (2.0 * det)))


def sym_eig3(A: tuple[tuple[SX, ...], ...], sweeps: int = JACOBI_SWEEPS) -> tuple[list[SX], list[list[SX]]]:
    r"""Eigenvalues and orthonormal eigenvectors of a symmetric 3 x 3 matrix, by cyclic Jacobi rotations.

    Each rotation zeroes :math:`a_{pq}` with :math:`t = \mathrm{sign}(\tau) / (|\tau| + \sqrt{1 +
    \tau^2})`, :math:`\tau = (a_{qq} - a_{pp}) / (2 a_{pq})` (the smaller rotation angle; none where
    :math:`a_{pq} = 0`). Fixed ``sweeps`` of the pairs (0, 1), (0, 2), (1, 2): no data-dependent loop.

    Returns:
        The three eigenvalues (unsorted) and the three eigenvectors (``vectors[i]`` belongs to
        ``values[i]``, 3 SX scalars each).
    """
    a = [list(row) for row in A]
    V: list[list[SX]] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # V[i] is eigenvector i
    for _ in range(sweeps):
        for p, q in ((0, 1), (0, 2), (1, 2)):
            r = 3 - p - q
            apq, app, aqq = a[p][q], a[p][p], a[q][q]
            zero = apq == 0
            tau = (aqq - app) / (2.0 * ca.if_else(zero, 1.0, apq))
            big = ca.fabs(tau) > 1e150
            t_small = ca.sign(tau) / (ca.fabs(tau) + ca.sqrt(1.0 + ca.if_else(big, 0.0, tau * tau)))
            t = ca.if_else(zero, 0.0, ca.if_else(big, 0.5 / tau, ca.if_else(tau == 0, 1.0, t_small)))
            c = 1.0 / ca.sqrt(t * t + 1.0)
            s = t * c
            arp, arq = a[r][p], a[r][q]
            a[p][p] = app - t * apq
            a[q][q] = aqq + t * apq
            a[p][q] = a[q][p] = 0.0
            a[r][p] = a[p][r] = c * arp - s * arq
            a[r][q] = a[q][r] = s * arp + c * arq
            vp, vq = V[p], V[q]
            V[p] = [c * x - s * y for x, y in zip(vp, vq)]
            V[q] = [s * x + c * y for x, y in zip(vp, vq)]
    return [a[0][0], a[1][1], a[2][2]], V


def smallest_eigvec3(A: tuple[tuple[SX, ...], ...]) -> tuple[list[SX], SX]:
    r"""The unit eigenvector of the smallest eigenvalue of a symmetric 3 x 3 A, in closed form; and its gap.

    The eigenvalues by the trigonometric formula (O. K. Smith, Commun. ACM 4(4), 1961):
    :math:`A = qI + pB`, :math:`\lambda_k = q + 2p \cos(\phi + 2\pi k / 3)`,
    :math:`\phi = \arccos(\det(B)/2) / 3`; the eigenvector of the smallest, :math:`\lambda_3`, is the
    largest of the three cross products of the rows of :math:`A - \lambda_3 I`, taken again with the
    Rayleigh quotient :math:`u^T A u` for :math:`\lambda_3`. Accurate to
    :math:`\epsilon |A| / (\lambda_2 - \lambda_3)` in angle, as any method is, when the gap is
    not small; the caller switches to :func:`sym_eig3` where it is.

    Returns:
        The eigenvector (3 SX scalars; sign arbitrary) and the relative gap
        :math:`(\lambda_2 - \lambda_3) / \lambda_1` (0 where no direction is found, as for A = 0).
    """
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A
    q = (a00 + a11 + a22) / 3.0
    d00, d11, d22 = a00 - q, a11 - q, a22 - q
    p2 = (d00 * d00 + d11 * d11 + d22 * d22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
    p = ca.sqrt(p2)
    ps = ca.if_else(p > 0, p, 1.0)
    B = ((d00 / ps, a01 / ps, a02 / ps), (a01 / ps, d11 / ps, a12 / ps), (a02 / ps, a12 / ps, d22 / ps))
    r = ca.fmin(ca.fmax(det3(B) / 2.0, -1.0), 1.0)
    phi = ca.acos(r) / 3.0
    l1 = q + 2.0 * p * ca.cos(phi)
    l3 = q + 2.0 * p * ca.cos(phi + 2.0 * math.pi / 3.0)
    l2 = 3.0 * q - l1 - l3
    unit, norm = _null_direction(A, l3)
    # One Rayleigh quotient: the eigenvalue to O(angle^2), so the second direction's error is the
    # inherent eps |A| / gap (arccos loses digits of l3 as the gap closes: r -> 1).
    Au = [dot(list(row), unit) for row in A]
    unit, norm = _null_direction(A, dot(unit, Au))
    gap = ca.if_else(l1 > 0, (l2 - l3) / ca.if_else(l1 > 0, l1, 1.0), 1.0)
    return unit, ca.if_else(norm > 0, gap, 0.0)


def _null_direction(A: tuple[tuple[SX, ...], ...], lam: SX) -> tuple[list[SX], SX]:
    """The unit null direction of ``A - lam I`` (its largest row cross product) and that product's norm."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A
    rows = [[a00 - lam, a01, a02], [a01, a11 - lam, a12], [a02, a12, a22 - lam]]
    crosses = [_cross(rows[0], rows[1]), _cross(rows[0], rows[2]), _cross(rows[1], rows[2])]
    best, best2 = crosses[0], dot(crosses[0], crosses[0])
    for c in crosses[1:]:
        c2 = dot(c, c)
        bigger = c2 > best2
        best = [ca.if_else(bigger, x, y) for x, y in zip(c, best)]
        best2 = ca.if_else(bigger, c2, best2)
    norm = ca.sqrt(best2)
    return [x / ca.if_else(norm > 0, norm, 1.0) for x in best], norm


def _cross(a: list[SX], b: list[SX]) -> list[SX]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def gram_svd(state: Rows) -> tuple[list[SX], list[list[SX]], list[list[SX]]]:
    r"""The SVD of J from the eigenvectors of :math:`J J^T`, :math:`\sigma_1 \ge \sigma_2 \ge \sigma_3`.

    Returns:
        ``sigma`` (3 SX scalars, :math:`|J^T u_i|`), ``u`` (3 unit left singular vectors) and ``Jtu``
        (the 3 vectors :math:`J^T u_i = \sigma_i v_i`, n SX scalars each).
    """
    values, vectors = sym_eig3(state.A)
    items = list(zip(values, vectors))

    def swap_if(i: int, j: int) -> None:  # a compare-exchange: the larger eigenvalue first
        (li, ui), (lj, uj) = items[i], items[j]
        flip = li < lj
        items[i] = (ca.if_else(flip, lj, li), [ca.if_else(flip, y, x) for x, y in zip(ui, uj)])
        items[j] = (ca.if_else(flip, li, lj), [ca.if_else(flip, x, y) for x, y in zip(ui, uj)])

    swap_if(0, 1)
    swap_if(1, 2)
    swap_if(0, 1)
    u = [vec for _, vec in items]
    Jtu = [state.apply_transpose(vec) for vec in u]
    sigma = [ca.sqrt(dot(w, w)) for w in Jtu]
    return sigma, u, Jtu


def pinv_svd(state: Rows, b: list[SX], rcond: float) -> tuple[list[SX], SX]:
    r"""Minimum-norm least squares :math:`J^+ b = \sum_i v_i (u_i \cdot b) / \sigma_i`, truncated.

    Singular values :math:`\sigma_i \le` ``rcond`` :math:`\sigma_1` are dropped, as in
    ``ArrayState.pinv_svd`` (``rcond = SINGULAR_RCOND``) and ``numpy.linalg.pinv`` (1e-15). Written
    as :math:`\sum_i (J^T u_i) (u_i \cdot b) / \sigma_i^2`.

    Returns:
        The n SX scalars of :math:`J^+ b` and ``singular`` (SX 1.0 where a value was dropped, else 0.0).
    """
    sigma, u, Jtu = gram_svd(state)
    out = [0.0] * state.n
    singular: SX = 0.0
    for s, ui, w in zip(sigma, u, Jtu):
        keep = s > rcond * sigma[0]
        coeff = ca.if_else(keep, dot(ui, b) / ca.if_else(keep, s * s, 1.0), 0.0)
        out = [o + coeff * x for o, x in zip(out, w)]
        singular = ca.if_else(keep, singular, 1.0)
    return out, singular
