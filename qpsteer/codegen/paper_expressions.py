r"""CasADi step functions of the paper's closed-form laws: ``mp``, ``sr``, ``null``, ``sr+null``.

Each builder returns the step function of :mod:`qpsteer.codegen.expressions` for one law instance on
one array, written operation for operation as the Python law computes it (the Jacobian from
:func:`qpsteer.model.symbolic.kinematics`, then ``J J^T``, the cofactor vector, m, the schedules and
Cramer's rule in the order of :class:`~qpsteer.model.kinematics.ArrayState`), so that the generated C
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

from typing import Any, cast

import casadi as ca

from qpsteer.codegen.canon_linalg import Rows as SymRows
from qpsteer.codegen.canon_linalg import cofactor_measure, cramer3, dot
from qpsteer.codegen.expressions import OUTPUTS, register_expression, register_parts
from qpsteer.errors import ParameterError
from qpsteer.laws.null import M_FLOOR, NondirectionalNull
from qpsteer.laws.protocol import SteeringLaw
from qpsteer.laws.pseudoinverse import PseudoInverse
from qpsteer.laws.schedules import null_gain_batch, sr_gain_batch
from qpsteer.laws.sr import SRInverse
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import PINV_SVD_SWITCH, SINGULAR_RCOND
from qpsteer.model.symbolic import kinematics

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


def _state(J: Any, n: int) -> SymRows:
    """The rows of the SX symbol J (3 x n) and their Gram matrix ``J J^T``."""
    r0, r1, r2 = ([J[i, j] for j in range(n)] for i in range(3))
    return SymRows((r0, r1, r2))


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
            alpha, beta, gamma = dot(w[p], w[p]), dot(w[q], w[q]), dot(w[p], w[q])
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
    ss = [dot(wj, wj) for wj in w]
    sv = [ca.sqrt(s) for s in ss]
    cutoff = SINGULAR_RCOND * ca.fmax(sv[0], ca.fmax(sv[1], sv[2]))
    keep = [s > cutoff for s in sv]
    coeff = [ca.if_else(kj, dot(vj, b) / sj, 0.0) for kj, vj, sj in zip(keep, v, ss)]
    x = [coeff[0] * a + coeff[1] * bb + coeff[2] * c for a, bb, c in zip(*w)]
    return x, 1.0 - keep[0] * keep[1] * keep[2]


def _unit_null(w: Rows, cof: list[Sym]) -> list[Sym]:
    """The unit null vector of J (n = 4) from its SVD (``w`` of :func:`jacobi_svd`), signed like ``cof``.

    The right singular vectors ``u_j`` are projected out of each unit vector e_i; the residual of
    largest norm, normalised, is the fourth right singular vector (``vt[-1]`` of numpy's full SVD).
    """
    sv = [ca.sqrt(dot(wj, wj)) for wj in w]
    u = [[ca.if_else(s > 0, x / s, 0.0) for x in wj] for wj, s in zip(w, sv)]
    best: list[Sym] = [0.0] * 4
    best_norm: Sym = -1.0
    for i in range(4):
        r = [
            (1.0 if i == c else 0.0) - (u[0][i] * u[0][c] + u[1][i] * u[1][c] + u[2][i] * u[2][c])
            for c in range(4)
        ]
        norm = dot(r, r)
        better = norm > best_norm
        best = [ca.if_else(better, a, b) for a, b in zip(r, best)]
        best_norm = ca.if_else(better, norm, best_norm)
    scale = ca.if_else(dot(best, cof) < 0, -1.0, 1.0) / ca.sqrt(best_norm)
    return [scale * x for x in best]


def _sr_gain(m: Sym, k0: float, k_max: float, m_cr: float) -> Sym:
    """The SR schedule as an expression: :func:`qpsteer.laws.schedules.sr_gain_batch` on SX."""
    return sr_gain_batch(m, k0, k_max, m_cr, where=ca.if_else, fmin=ca.fmin)


def _null_gain(m: Sym, null: NondirectionalNull) -> Sym:
    """``NondirectionalNull.gain`` as an expression: :func:`qpsteer.laws.schedules.null_gain_batch` on SX."""
    return null_gain_batch(m, null.lam_max, null.m_low, where=ca.if_else, fmin=ca.fmin)


def _body(law: Any, array: CMGArray, fallback: bool) -> ca.Function:
    """The step from J: Cramer's rule and the cofactor (``fallback=False``), or with the SVD branches."""
    n = array.n
    J = ca.SX.sym("J", 3, n)
    hdot = ca.SX.sym("hdot", 3)
    t = ca.SX.sym("t")
    state = _state(J, n)
    rows = list(state.rows)
    b = [hdot[i] for i in range(3)]
    cof, _, m_phys = cofactor_measure(state)
    scale3 = array.h_ref**3
    h_ref = array.h_ref
    m = m_phys / scale3
    sr = isinstance(law, SRInverse)
    k: Sym = _sr_gain(m, law.k0, law.k_max, law.m_cr) if sr else 0.0
    weights = law.weights if sr else None
    if weights is None:
        kk = k * (h_ref * h_ref)
        solve, root = state, None
    else:
        kk = k * h_ref**2
        root = [w**0.5 for w in weights]
        solve = state.scaled(root)
    particular = solve.apply_transpose(cramer3(solve.A, b, kk))
    singular: Sym = 0.0
    svd_j = jacobi_svd(rows) if fallback else ([], [])
    if fallback:
        svd, svd_singular = _pinv_svd(*(svd_j if root is None else jacobi_svd(list(solve.rows))), b)
        use_svd = ca.logic_and(kk == 0.0, m_phys < PINV_SVD_SWITCH * scale3)
        particular = [ca.if_else(use_svd, s, c) for s, c in zip(svd, particular)]
        singular = ca.if_else(use_svd, svd_singular, 0.0)
    if root is not None:
        particular = [rt * x for rt, x in zip(root, particular)]
    null_rates, lam = _null_rates(law.null, n, m_phys, scale3, cof, svd_j[0] if fallback else None)
    total = [p + q for p, q in zip(particular, null_rates)]
    error = state.torque_error(b, total)
    outs = [ca.vertcat(*total), ca.vertcat(*particular), ca.vertcat(*null_rates), m_phys, k]
    outs += [ca.vertcat(*error), singular, lam]
    name = "svd" if fallback else "regular"
    return ca.Function(name, [J, hdot, t], outs, ["J", "hdot", "t"], list(OUTPUTS))


def _null_rates(
    null: NondirectionalNull | None, n: int, m_phys: Sym, scale3: float, cof: Any, svd_v: Any
) -> tuple[list[Sym], Sym]:
    """The null term and its gain, eq. (5) on the cofactor.

    Given ``svd_v`` (the fallback form), the SVD's unit null vector replaces it at ``m <= M_FLOOR``.
    """
    if null is None:
        return [0.0] * n, 0.0
    if cof is None:
        raise ParameterError(
            f"NondirectionalNull needs an array of 4 CMGs (one degree of redundancy), got n = {n}"
        )
    m = m_phys / scale3
    lam = _null_gain(m, null)
    scale = lam / m_phys if null.normalize else lam / scale3
    null_rates = [scale * c for c in cof]
    if svd_v is not None:
        v = _unit_null(svd_v, cof)
        lm = lam if null.normalize else lam * m
        null_rates = [ca.if_else(m <= M_FLOOR, lm * x, y) for x, y in zip(v, null_rates)]
    return null_rates, lam


def _needs_svd(law: Any, array: CMGArray) -> ca.Function | None:
    """``J -> 1`` where the Python law would use an SVD (either of its two switches), else 0.

    None when it never does: an SR law without null motion whose k is 0 only above
    ``m_cr >= PINV_SVD_SWITCH`` (``k0 > 0``), where the 3 x 3 system is always used.
    """
    sr = isinstance(law, SRInverse)
    if sr and law.null is None and law.k0 > 0.0 and law.m_cr >= PINV_SVD_SWITCH:
        return None
    J = ca.SX.sym("J", 3, array.n)
    _, _, m_phys = cofactor_measure(_state(J, array.n))
    scale3 = array.h_ref**3
    m = m_phys / scale3
    k: Sym = _sr_gain(m, law.k0, law.k_max, law.m_cr) if sr else 0.0
    flag = ca.logic_and(k == 0.0, m_phys < PINV_SVD_SWITCH * scale3)
    if law.null is not None:
        flag = ca.logic_or(flag, m <= M_FLOOR)
    return ca.Function("needs_svd", [J], [flag])


@register_parts(_paper_law)
def paper_step_parts(law: Any, array: CMGArray) -> tuple[ca.Function, ca.Function] | None:
    """The step as its regular branch (with ``needs_branch``) and its SVD branch, or None without one.

    ``regular``, ``(theta, hdot, t) -> (outputs..., needs_branch)``, is one expression: the
    Jacobian, the flag of :func:`_needs_svd` and Cramer's rule share the cofactor and the measure
    (``ca.cse`` merges the common subexpressions: the same operations in the same order, so the
    same numbers). ``branch`` is the step with the SVD branches, from the same inputs.
    """
    needs_svd = _needs_svd(law, array)
    if needs_svd is None:
        return None
    theta = ca.SX.sym("theta", array.n)
    hdot = ca.SX.sym("hdot", 3)
    t = ca.SX.sym("t")
    J = kinematics(array).jacobian(theta)
    ins = ["theta", "hdot", "t"]
    merged = cast(list[Any], ca.cse([*_body(law, array, False)(J, hdot, t), needs_svd(J)]))
    regular = ca.Function("regular", [theta, hdot, t], merged, ins, [*OUTPUTS, "needs_branch"])
    svd_outs: list[Any] = list(_body(law, array, True).call([J, hdot, t]))
    branch = ca.Function("svd", [theta, hdot, t], svd_outs, ins, list(OUTPUTS))
    return regular, branch


@register_expression(_paper_law)
def paper_step(law: Any, array: CMGArray) -> ca.Function:
    """The step function of ``mp``, ``sr`` (weighted too), ``null`` or ``sr+null`` on ``array``.

    Near singular states the step is :func:`paper_step_parts`'s SVD branch, joined to the regular
    one by a switch (the C generated from the parts calls it only there).

    Raises:
        ParameterError: A null-motion law on an array of other than 4 CMGs.
    """
    theta = ca.MX.sym("theta", array.n)
    hdot = ca.MX.sym("hdot", 3)
    t = ca.MX.sym("t")
    parts = paper_step_parts(law, array)
    outs: Any
    if parts is None:
        outs = _body(law, array, False)(kinematics(array).jacobian(theta), hdot, t)
    else:
        regular, branch = parts
        *computed, flag = regular(theta, hdot, t)
        kept = [ca.MX.sym(f"kept{i}", c.sparsity()) for i, c in enumerate(computed)]
        args = [theta, hdot, t]
        keep = ca.Function("keep", [*args, *kept], kept)
        svd = ca.Function("svd_of", [*args, *kept], branch(*args))
        outs = ca.Function.if_else("switch", svd, keep)(flag, *args, *computed)
    return ca.Function("step", [theta, hdot, t], outs, ["theta", "hdot", "t"], list(OUTPUTS))
