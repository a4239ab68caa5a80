r"""CasADi step functions of the paper's closed-form laws: ``mp``, ``sr``, ``null``, ``sr+null``.

Each builder returns the step function of :mod:`qpsteer.codegen.expressions` for one law instance on
one array, written operation for operation as the Python law computes it (the Jacobian from
:func:`qpsteer.symbolic.kinematics`, then ``J J^T``, the cofactor vector, m, the schedules and
Cramer's rule in the order of :class:`~qpsteer.kinematics.ArrayState`), so that the generated C
gives the Python rates to round-off. The schedules (k of the SR inverse, lambda(m) of eq. (5)) are
``if_else`` expressions.

Where the Python law leaves the 3 x 3 system (the pseudoinverse at ``m < PINV_SVD_SWITCH h_ref^3``,
the null direction at ``m <= M_FLOOR h_ref^3``) it uses the SVD of J. Here the SVD is a one-sided
Jacobi iteration on :math:`J^T` with a fixed number of sweeps (:data:`JACOBI_SWEEPS`, unrolled, no
loop and no tolerance test), accurate to round-off in every singular value and vector; it is the
other branch of a short-circuit switch, so a regular step never evaluates it. At an exactly
singular state the truncated-SVD rates are finite and ``singular`` is 1, as in Python.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from qpsteer.array import CMGArray
from qpsteer.codegen.expressions import OUTPUTS, register_expression
from qpsteer.errors import ParameterError
from qpsteer.kinematics import PINV_SVD_SWITCH, SINGULAR_RCOND
from qpsteer.laws.base import SteeringLaw
from qpsteer.laws.null import M_FLOOR, NondirectionalNull
from qpsteer.laws.pseudoinverse import PseudoInverse
from qpsteer.laws.sr import SRInverse
from qpsteer.symbolic import kinematics

__all__ = ["JACOBI_SWEEPS", "jacobi_svd", "paper_step"]

#: Cyclic sweeps of the one-sided Jacobi SVD (3 rotations each). Quadratic convergence takes any
#: 3 x n matrix to orthogonal columns in about 5; the rest cost only the rare near-singular step.
JACOBI_SWEEPS = 8

Sym = Any  # a casadi.SX scalar expression
Rows = list[list[Sym]]


def _paper_law(law: SteeringLaw) -> bool:
    """The laws built here: exactly PseudoInverse or SRInverse, with no null motion or eq. (5)'s."""
    return type(law) in (PseudoInverse, SRInverse) and (
        law.null is None or type(law.null) is NondirectionalNull  # type: ignore[attr-defined]
    )


def _dot(a: list[Sym], b: list[Sym]) -> Sym:
    """``a . b`` summed left to right (Python's ``sum`` of the products)."""
    out = a[0] * b[0]
    for x, y in zip(a[1:], b[1:]):
        out = out + x * y
    return out


def _measure(rows: Rows) -> tuple[tuple[tuple[Sym, ...], ...], list[Sym] | None, Sym]:
    """``J J^T``, the cofactor vector (n = 4, else None) and m, as :class:`ArrayState` computes them."""
    r0, r1, r2 = rows
    if len(r0) == 4:
        a0, a1, a2, a3 = r0
        b0, b1, b2, b3 = r1
        c0, c1, c2, c3 = r2
        a01 = a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3
        a02 = a0 * c0 + a1 * c1 + a2 * c2 + a3 * c3
        a12 = b0 * c0 + b1 * c1 + b2 * c2 + b3 * c3
        A = (
            (a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3, a01, a02),
            (a01, b0 * b0 + b1 * b1 + b2 * b2 + b3 * b3, a12),
            (a02, a12, c0 * c0 + c1 * c1 + c2 * c2 + c3 * c3),
        )
        p01 = b0 * c1 - b1 * c0
        p02 = b0 * c2 - b2 * c0
        p03 = b0 * c3 - b3 * c0
        p12 = b1 * c2 - b2 * c1
        p13 = b1 * c3 - b3 * c1
        p23 = b2 * c3 - b3 * c2
        cof = [
            a1 * p23 - a2 * p13 + a3 * p12,
            a2 * p03 - a0 * p23 - a3 * p02,
            a0 * p13 - a1 * p03 + a3 * p01,
            a1 * p02 - a0 * p12 - a2 * p01,
        ]
        k0, k1, k2, k3 = cof
        return A, cof, ca.sqrt(k0 * k0 + k1 * k1 + k2 * k2 + k3 * k3)
    gram = _gram(rows)
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = gram
    det = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
    return gram, None, ca.sqrt(ca.fmax(det, 0.0))


def _cramer(rows: Rows, A: tuple[tuple[Sym, ...], ...], b: list[Sym], k: Sym) -> list[Sym]:
    """``J^T (J J^T + k I)^-1 b`` by Cramer's rule, as :meth:`ArrayState.solve_damped`."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A
    a00 = a00 + k
    a11 = a11 + k
    a22 = a22 + k
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    b0, b1, b2 = b
    # 2 / (2 det) is 1 / det to the bit; written so, CasADi keeps it a factor instead of turning
    # ``x * (1 / det)`` into ``x / det`` (a different rounding from the Python law's).
    inv = 2.0 / (2.0 * det)
    y0 = (c00 * b0 + c01 * b1 + c02 * b2) * inv
    y1 = (c01 * b0 + c11 * b1 + c12 * b2) * inv
    y2 = (c02 * b0 + c12 * b1 + c22 * b2) * inv
    r0, r1, r2 = rows
    return [a * y0 + bb * y1 + c * y2 for a, bb, c in zip(r0, r1, r2)]


def jacobi_svd(rows: Rows, sweeps: int = JACOBI_SWEEPS) -> tuple[Rows, Rows]:
    r"""One-sided Jacobi SVD of J (3 x n, given by rows): ``W`` (3 rows of n) and ``V`` (3 x 3).

    The rows of J (the columns of :math:`J^T`) are rotated pairwise until orthogonal:
    :math:`J^T V = W^T`, so :math:`J = V \Sigma U^T` with :math:`\sigma_j = |w_j|` and
    :math:`u_j = w_j / \sigma_j` (unsorted). Returns the rotated rows ``W`` and the columns of V.
    """
    w = [list(r) for r in rows]
    v: Rows = [[1.0 if i == j else 0.0 for i in range(3)] for j in range(3)]  # v[j]: column j of V
    for _ in range(sweeps):
        for p, q in ((0, 1), (0, 2), (1, 2)):
            alpha, beta, gamma = _dot(w[p], w[p]), _dot(w[q], w[q]), _dot(w[p], w[q])
            zeta = (beta - alpha) / (2.0 * gamma)
            tan = ca.if_else(zeta >= 0, 1.0, -1.0) / (ca.fabs(zeta) + ca.sqrt(1.0 + zeta * zeta))
            cos = ca.if_else(gamma == 0, 1.0, 1.0 / ca.sqrt(1.0 + tan * tan))
            sin = ca.if_else(gamma == 0, 0.0, cos * tan)
            for vec in (w, v):
                xp, xq = vec[p], vec[q]
                vec[p] = [cos * a - sin * b for a, b in zip(xp, xq)]
                vec[q] = [sin * a + cos * b for a, b in zip(xp, xq)]
    return w, v


def _pinv_svd(w: Rows, v: Rows, b: list[Sym]) -> tuple[list[Sym], Sym]:
    """Truncated-SVD ``J^+ b`` (``SINGULAR_RCOND``) and the singular flag, as :meth:`ArrayState.pinv_svd`.

    ``w, v`` is :func:`jacobi_svd` of J.
    """
    ss = [_dot(wj, wj) for wj in w]
    sv = [ca.sqrt(s) for s in ss]
    cutoff = SINGULAR_RCOND * ca.fmax(sv[0], ca.fmax(sv[1], sv[2]))
    keep = [s > cutoff for s in sv]
    coeff = [ca.if_else(kj, _dot(vj, b) / sj, 0.0) for kj, vj, sj in zip(keep, v, ss)]
    x = [coeff[0] * a + coeff[1] * bb + coeff[2] * c for a, bb, c in zip(*w)]
    return x, 1.0 - keep[0] * keep[1] * keep[2]


def _unit_null(w: Rows, cof: list[Sym]) -> list[Sym]:
    """The unit null vector of J (n = 4) from its SVD (``w`` of :func:`jacobi_svd`), signed like ``cof``.

    The right singular vectors ``u_j`` are projected out of each unit vector e_i; the residual of
    largest norm, normalised, is the fourth right singular vector (``vt[-1]`` of numpy's full SVD).
    """
    sv = [ca.sqrt(_dot(wj, wj)) for wj in w]
    u = [[ca.if_else(s > 0, x / s, 0.0) for x in wj] for wj, s in zip(w, sv)]
    best: list[Sym] = [0.0] * 4
    best_norm: Sym = -1.0
    for i in range(4):
        r = [
            (1.0 if i == c else 0.0) - (u[0][i] * u[0][c] + u[1][i] * u[1][c] + u[2][i] * u[2][c])
            for c in range(4)
        ]
        norm = _dot(r, r)
        better = norm > best_norm
        best = [ca.if_else(better, a, b) for a, b in zip(r, best)]
        best_norm = ca.if_else(better, norm, best_norm)
    scale = ca.if_else(_dot(best, cof) < 0, -1.0, 1.0) / ca.sqrt(best_norm)
    return [scale * x for x in best]


def _sr_gain(m: Sym, k0: float, k_max: float, m_cr: float) -> Sym:
    """:func:`qpsteer.laws.base.sr_gain` as an expression."""
    low = ca.if_else(ca.logic_or(m <= 0.0, k0 >= k_max * m), k_max, k0 / m)
    return ca.if_else(m > m_cr, 0.0, low)


def _null_gain(m: Sym, null: NondirectionalNull) -> Sym:
    """``NondirectionalNull.gain``: m^6 above 1, m^-6 below, capped at ``lam_max``."""
    lam = ca.if_else(m >= 1.0, m**6, ca.if_else(m <= null._m_low, null.lam_max, m**-6))
    return ca.fmin(lam, null.lam_max)


def _body(law: Any, array: CMGArray, fallback: bool) -> ca.Function:
    """The step from J: Cramer's rule and the cofactor (``fallback=False``), or with the SVD branches."""
    n = array.n
    J = ca.SX.sym("J", 3, n)
    hdot = ca.SX.sym("hdot", 3)
    t = ca.SX.sym("t")
    rows: Rows = [[J[i, j] for j in range(n)] for i in range(3)]
    b = [hdot[i] for i in range(3)]
    A, cof, m_phys = _measure(rows)
    scale3 = array.h_ref**3
    h_ref = array.h_ref
    m = m_phys / scale3
    sr = isinstance(law, SRInverse)
    k: Sym = _sr_gain(m, law.k0, law.k_max, law.m_cr) if sr else 0.0
    weights = law.weights if sr else None
    if weights is None:
        kk = k * (h_ref * h_ref)
        solve_rows, solve_A, root = rows, A, None
    else:
        kk = k * h_ref**2
        root = [w**0.5 for w in weights]
        solve_rows = [[x * rt for x, rt in zip(r, root)] for r in rows]
        solve_A = _gram(solve_rows)
    particular = _cramer(solve_rows, solve_A, b, kk)
    singular: Sym = 0.0
    svd_j = jacobi_svd(rows) if fallback else ([], [])
    if fallback:
        svd, svd_singular = _pinv_svd(*(svd_j if root is None else jacobi_svd(solve_rows)), b)
        use_svd = ca.logic_and(kk == 0.0, m_phys < PINV_SVD_SWITCH * scale3)
        particular = [ca.if_else(use_svd, s, c) for s, c in zip(svd, particular)]
        singular = ca.if_else(use_svd, svd_singular, 0.0)
    if root is not None:
        particular = [rt * x for rt, x in zip(root, particular)]
    null = law.null
    if null is None:
        null_rates: list[Sym] = [0.0] * n
        lam: Sym = 0.0
    else:
        if cof is None:
            raise ParameterError(
                f"NondirectionalNull needs an array of 4 CMGs (one degree of redundancy), got n = {n}"
            )
        lam = _null_gain(m, null)
        scale = lam / m_phys if null.normalize else lam / scale3
        null_rates = [scale * c for c in cof]
        if fallback:
            v = _unit_null(svd_j[0], cof)
            lm = lam if null.normalize else lam * m
            null_rates = [ca.if_else(m <= M_FLOOR, lm * x, y) for x, y in zip(v, null_rates)]
    total = [p + q for p, q in zip(particular, null_rates)]
    error = [b[i] - _dot(rows[i], total) for i in range(3)]
    outs = [ca.vertcat(*total), ca.vertcat(*particular), ca.vertcat(*null_rates), m_phys, k]
    outs += [ca.vertcat(*error), singular, lam]
    name = "svd" if fallback else "regular"
    return ca.Function(name, [J, hdot, t], outs, ["J", "hdot", "t"], list(OUTPUTS))


def _gram(rows: Rows) -> tuple[tuple[Sym, ...], ...]:
    """``J J^T`` (3 x 3) for any n, as :class:`ArrayState` sums it."""
    r0, r1, r2 = rows
    a01, a02, a12 = _dot(r0, r1), _dot(r0, r2), _dot(r1, r2)
    return ((_dot(r0, r0), a01, a02), (a01, _dot(r1, r1), a12), (a02, a12, _dot(r2, r2)))


def _needs_svd(law: Any, array: CMGArray) -> ca.Function | None:
    """``J -> 1`` where the Python law would use an SVD (either of its two switches), else 0.

    None when it never does: an SR law without null motion whose k is 0 only above
    ``m_cr >= PINV_SVD_SWITCH`` (``k0 > 0``), where the 3 x 3 system is always used.
    """
    sr = isinstance(law, SRInverse)
    if sr and law.null is None and law.k0 > 0.0 and law.m_cr >= PINV_SVD_SWITCH:
        return None
    J = ca.SX.sym("J", 3, array.n)
    rows: Rows = [[J[i, j] for j in range(array.n)] for i in range(3)]
    _, _, m_phys = _measure(rows)
    scale3 = array.h_ref**3
    m = m_phys / scale3
    k: Sym = _sr_gain(m, law.k0, law.k_max, law.m_cr) if sr else 0.0
    flag = ca.logic_and(k == 0.0, m_phys < PINV_SVD_SWITCH * scale3)
    if law.null is not None:
        flag = ca.logic_or(flag, m <= M_FLOOR)
    return ca.Function("needs_svd", [J], [flag])


@register_expression(_paper_law)
def paper_step(law: Any, array: CMGArray) -> ca.Function:
    """The step function of ``mp``, ``sr`` (weighted too), ``null`` or ``sr+null`` on ``array``.

    Raises:
        ParameterError: A null-motion law on an array of other than 4 CMGs.
    """
    body = _body(law, array, False)
    theta = ca.MX.sym("theta", array.n)
    hdot = ca.MX.sym("hdot", 3)
    t = ca.MX.sym("t")
    J = kinematics(array).jacobian(theta)
    needs_svd = _needs_svd(law, array)
    outs: Any
    if needs_svd is None:
        outs = body(J, hdot, t)
    else:
        switch = ca.Function.if_else("switch", _body(law, array, True), body)
        outs = switch(needs_svd(J), J, hdot, t)
    return ca.Function("step", [theta, hdot, t], outs, ["theta", "hdot", "t"], list(OUTPUTS))
