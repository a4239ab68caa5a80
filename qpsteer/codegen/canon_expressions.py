r"""The CasADi step functions of the canon laws: ``gsr``, ``o-dsr``, ``sda``, ``lg`` and ``sr+lg``.

Each builder reads the law instance's parameters and returns the step function of
:mod:`qpsteer.codegen.expressions` (``step(theta[n], hdot[3], t[1]) -> (theta_dot, particular, null,
m, k, torque_error, singular, lam)``), written operation for operation as the Python law computes it
(the kinematics of :mod:`qpsteer.codegen.canon_linalg`), so it equals ``law.rates`` to round-off:

- ``gsr`` (:class:`~qpsteer.laws.GeneralizedSR`): :math:`J^T (J J^T + \lambda h_{ref}^2 E(t))^{-1}
  \dot h` with the dither E(t) (t is the input) and :math:`\lambda = \lambda_0 \exp(-\mu m_n^2)`.
  The 3 x 3 system by Cramer's rule (the Python uses LAPACK's LU: they agree to its condition
  number times the round-off; the system is positive definite).
- ``o-dsr`` (:class:`~qpsteer.laws.OffDiagonalSR`): :math:`W J^T (J W J^T + V)^{-1} \dot h`, and the
  GSR inverse where the eigenvalues of :math:`M = J W J^T + V` (Jacobi, :func:`sym_eig3`) have a
  reciprocal condition number below ``RCOND_FALLBACK``. The flag is the extra output ``fallback``
  of :func:`canon_function` (the step signature has no field for it).
- ``sda`` (:class:`~qpsteer.laws.SingularDirectionAvoidance`): :math:`V \mathrm{diag}(1/\sigma_1,
  1/\sigma_2, \sigma_3 / (\sigma_3^2 + c)) U^T \dot h`, :math:`c = \lambda h_{ref}^2`, which is
  :math:`J^T (J J^T + c\, u_3 u_3^T)^{-1} \dot h`: only :math:`u_3` is needed, in closed form
  (:func:`~qpsteer.codegen.canon_linalg.smallest_eigvec3`; its sign cancels). Where
  :math:`(\lambda_2 - \lambda_3) / \lambda_1 <` ``SDA_GAP`` (u3 ill-determined, or sigma_2 near 0)
  the sum over the Jacobi SVD, with the Python's truncation of sigma_2 (flagged ``singular``).
- ``lg`` and ``sr+lg`` (:class:`~qpsteer.laws.GradientNull` on the pseudoinverse and on the SR
  inverse, weighted too): the particular part as ``ArrayState.solve`` or ``sr.weighted_solve``
  (Cramer's rule, or the truncated SVD where k = 0 and :math:`m < 10^{-3} h_{ref}^3`, flagged
  ``singular`` at an exactly singular J);
  the null part :math:`\gamma (I - J^+ J) \nabla m_n` with :math:`\nabla(m^2)` CasADi's gradient of
  the same :math:`m^2` the measure is the root of (the Python's is the adjugate formula of
  :func:`qpsteer.model.singularity.det_gradient`: equal to round-off), the floor ``M_FLOOR`` and the
  projection of ``ArrayState.null_part`` (cofactor for n = 4; ``x - pinv(J) J x`` for n > 4).

**Two forms.** The rare branches (the SVD of lg and sr+lg, o-DSR's eigenvalues, SDA's Jacobi SVD)
live in a *careful* form; a *regular* form without them serves every other state, and an MX
``Function.if_else`` switches per state on a flag the Python's own tests decide (o-DSR: the careful
form wherever :math:`|\det M| \le 10^{-9} |M|_F^3`, which contains every state with a reciprocal
condition number below 1e-9), so the C evaluates one form per step. Inside a form every branch is
an ``if_else`` whose unused side is discarded, never multiplied by zero: an exactly singular state
gives finite outputs.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

import casadi as ca

from qpsteer.codegen import canon_linalg as la
from qpsteer.codegen.canon_linalg import SX, Rows, SymState, cramer3, gram_svd, lsum, pinv_svd, sym_eig3
from qpsteer.codegen.expressions import OUTPUTS, register_expression
from qpsteer.errors import ParameterError, ShapeError
from qpsteer.laws.gradient import M_FLOOR, GradientNull
from qpsteer.laws.gsr import GeneralizedSR
from qpsteer.laws.odsr import RCOND_FALLBACK, OffDiagonalSR
from qpsteer.laws.protocol import SteeringLaw
from qpsteer.laws.pseudoinverse import PseudoInverse
from qpsteer.laws.schedules import sr_gain_batch
from qpsteer.laws.sda import SingularDirectionAvoidance
from qpsteer.laws.sr import SRInverse
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import PINV_SVD_SWITCH, SINGULAR_RCOND

__all__ = ["CANON_OUTPUTS", "canon_function"]

#: The step outputs plus ``fallback`` (1.0 where o-DSR fell back to GSR; 0.0 for the other laws).
CANON_OUTPUTS = (*OUTPUTS, "fallback")

#: SDA's closed-form u3 is used where ``(l2 - l3) / l1 >= SDA_GAP`` (eigenvalues of J J^T); below,
#: or where sigma_2 may be truncated, the Jacobi SVD.
SDA_GAP = 1e-3

#: ``numpy.linalg.pinv``'s default cutoff, which ``ArrayState.null_part`` uses for n > 4.
NUMPY_PINV_RCOND = 1e-15

Body = Callable[[Any, SymState, SX, SX, bool], dict[str, Any]]


def _is_gradient_law(law: SteeringLaw, cls: type) -> bool:
    return type(law) is cls and isinstance(getattr(law, "null", None), GradientNull)


def _applies_lg(law: SteeringLaw) -> bool:
    return _is_gradient_law(law, PseudoInverse)


def _applies_sr_lg(law: SteeringLaw) -> bool:
    return _is_gradient_law(law, SRInverse)


_BODIES: list[tuple[Callable[[SteeringLaw], bool], Body]] = []


def _body(applies: Callable[[SteeringLaw], bool]) -> Callable[[Body], Body]:
    """Register ``body(law, state, hdot, t, careful) -> outputs`` as the step of the laws ``applies``."""

    def decorate(body: Body) -> Body:
        _BODIES.append((applies, body))
        register_expression(applies)(lambda law, array: canon_function(law, array, CANON_OUTPUTS))
        return body

    return decorate


def canon_function(
    law: SteeringLaw, array: CMGArray, outputs: tuple[str, ...] = CANON_OUTPUTS, careful: bool = False
) -> Any:
    """The CasADi step function ``(theta[n], hdot[3], t[1]) -> outputs`` of a canon law on ``array``.

    Args:
        law: A GeneralizedSR, OffDiagonalSR, SingularDirectionAvoidance, or a PseudoInverse /
            SRInverse (weighted too) with GradientNull null motion.
        array: The CMG array (any n >= 4; its geometry and rotor momenta become constants).
        outputs: Output names, from :data:`CANON_OUTPUTS` (default: all of them).
        careful: False: the regular form where it applies and the careful form (with the rare SVD
            or eigenvalue branches) elsewhere, switched per state (an MX ``Function.if_else``: the C
            evaluates one form per step); True: the careful form at every state (it too equals the
            Python law everywhere; for tests).

    Raises:
        ParameterError: ``law`` is not one of these (no canon builder).
        ShapeError: o-DSR weights whose length is not ``array.n``.
    """
    body = next((b for applies, b in _BODIES if applies(law)), None)
    if body is None:
        raise ParameterError(f"no canon C expression for law {law.name!r} ({type(law).__name__})")
    name = f"canon_{_identifier(law)}_step"
    regular = _sx_step(law, array, body, False, outputs)
    careful_form = _sx_step(law, array, body, True, outputs)
    if careful_form is None or careful:
        return (regular if careful_form is None else careful_form)[0]
    theta = ca.MX.sym("theta", array.n)
    hdot = ca.MX.sym("hdot", 3)
    t = ca.MX.sym("t", 1)
    switch = ca.Function.if_else(f"{name}_switch", careful_form[0], regular[0])
    flag = ca.Function(f"{name}_careful", [regular[1][0], regular[1][1], regular[1][2]], [regular[2]])
    outs: Any = switch(flag(theta, hdot, t), theta, hdot, t)
    return ca.Function(name, [theta, hdot, t], list(outs), ["theta", "hdot", "t"], list(outputs))


def _sx_step(law: SteeringLaw, array: CMGArray, body: Body, careful: bool, outputs: tuple[str, ...]) -> Any:
    """One SX form of ``body``'s step: ``(function, inputs, careful flag)``, or None (no careful form).

    A body that returns a ``"careful"`` flag (an SX condition) has two forms: the regular one, for
    the states where the flag is 0, and the careful one with the rare branches (SVD, eigenvalues),
    which the MX switch of :func:`canon_function` evaluates only where the flag is 1.
    """
    theta = ca.SX.sym("theta", array.n)
    hdot = ca.SX.sym("hdot", 3)
    t = ca.SX.sym("t", 1)
    state = SymState(array, theta)
    values = {"k": 0.0, "lam": 0.0, "singular": 0.0, "fallback": 0.0, "m": state.m}
    values.update(body(law, state, hdot, t, careful))
    if careful and "careful" not in values:
        return None
    values.setdefault("null", [0.0] * array.n)
    total = [p + q for p, q in zip(values["particular"], values["null"])]
    values["theta_dot"] = total
    values["torque_error"] = state.torque_error(hdot, total)
    out = [ca.vertcat(*v) if isinstance(v, list) else ca.SX(v) for v in (values[name] for name in outputs)]
    kind = "careful" if careful else "regular"
    fn = ca.Function(f"canon_{_identifier(law)}_{kind}", [theta, hdot, t], out,
                     ["theta", "hdot", "t"], list(outputs))  # fmt: skip
    return fn, (theta, hdot, t), values.get("careful", 0.0)


def _identifier(law: SteeringLaw) -> str:
    """The law's name as a CasADi function-name part: its ASCII letters and digits (``sr+lg`` -> ``srlg``)."""
    return re.sub(r"[^A-Za-z0-9]", "", str(law.name)) or "law"


def _wie_lambda(law: Any, state: SymState) -> SX:
    m_n = state.m / state.scale3
    return law.lam0 * ca.exp(-law.mu * m_n * m_n)


def _dither(law: Any, state: SymState, t: SX, lam: SX) -> list[list[SX]]:
    """``V = (lam h_ref^2) E(t)``, Wie's dither matrix E as in :func:`qpsteer.laws.gsr.dither_matrix`."""
    e1, e2, e3 = (law.eps0 * ca.sin(law.omega * t + p) for p in law.phases)
    c = lam * state.h_ref**2
    return [[c * e for e in row] for row in ((1.0, e3, e2), (e3, 1.0, e1), (e2, e1, 1.0))]


def _plus_gram(state: SymState, V: list[list[SX]]) -> tuple[tuple[SX, ...], ...]:
    """``J J^T + V``."""
    return tuple(tuple(a + v for a, v in zip(ra, rv)) for ra, rv in zip(state.A, V))


@_body(lambda law: type(law) is GeneralizedSR)
def _gsr(law: Any, state: SymState, hdot: SX, t: SX, careful: bool) -> dict[str, Any]:
    lam = _wie_lambda(law, state)
    y = cramer3(_plus_gram(state, _dither(law, state, t, lam)), [hdot[0], hdot[1], hdot[2]])
    return {"particular": state.apply_transpose(y), "k": lam}


@_body(lambda law: type(law) is OffDiagonalSR)
def _odsr(law: Any, state: SymState, hdot: SX, t: SX, careful: bool) -> dict[str, Any]:
    n = state.n
    w = [1.0] * n if law.weights is None else list(law.weights)
    if len(w) != n:
        raise ShapeError(f"weights has {len(w)} entries, the array has {n} CMGs")
    lam = _wie_lambda(law, state)
    rows = state.rows
    # W J^T (n x 3) and J W J^T (3 x 3), W = diag(w) with lambda off the diagonal.
    WJt = [
        [lsum([(w[i] if i == j else lam) * rows[r][j] for j in range(n)]) for r in range(3)] for i in range(n)
    ]
    V = _dither(law, state, t, lam)
    M = [[lsum([rows[r][i] * WJt[i][s] for i in range(n)]) + V[r][s] for s in range(3)] for r in range(3)]
    Msym = tuple(tuple(M[min(r, s)][max(r, s)] for s in range(3)) for r in range(3))
    b = [hdot[0], hdot[1], hdot[2]]
    y = cramer3(Msym, b)
    main = [lsum([WJt[i][r] * y[r] for r in range(3)]) for i in range(n)]
    # |det M| > 1e-9 |M|_F^3 proves min |eig| > 1e-9 max |eig| (max |eig| <= |M|_F), far from the
    # fallback threshold 1e-12: only the other states need M's eigenvalues (the careful form).
    frob2 = lsum([Msym[r][s] * Msym[r][s] for r in range(3) for s in range(3)])
    det = la.det3(Msym)
    out: dict[str, Any] = {
        "particular": main,
        "k": lam,
        "careful": det * det <= 1e-18 * frob2 * frob2 * frob2,
    }
    if careful:
        e0, e1, e2 = (ca.fabs(v) for v in sym_eig3(Msym)[0])
        fallback = ca.logic_not(ca.fmin(ca.fmin(e0, e1), e2) > RCOND_FALLBACK * ca.fmax(ca.fmax(e0, e1), e2))
        backup = state.apply_transpose(cramer3(_plus_gram(state, V), b))
        out["particular"] = [ca.if_else(fallback, x, z) for x, z in zip(backup, main)]
        out["fallback"] = ca.if_else(fallback, 1.0, 0.0)
    return out


@_body(lambda law: type(law) is SingularDirectionAvoidance)
def _sda(law: Any, state: SymState, hdot: SX, t: SX, careful: bool) -> dict[str, Any]:
    b = [hdot[0], hdot[1], hdot[2]]
    c = law.lam * state.h_ref * state.h_ref
    # Regular form: V diag(1/s1, 1/s2, s3/(s3^2 + c)) U^T = J^T (J J^T + c u3 u3^T)^-1, u3 in closed form.
    u3, gap = la.smallest_eigvec3(state.A)
    A = tuple(tuple(a + c * (x * y) for a, y in zip(row, u3)) for row, x in zip(state.A, u3))
    out: dict[str, Any] = {
        "particular": state.apply_transpose(cramer3(A, b)),
        "k": law.lam,
        "careful": gap < SDA_GAP,
    }
    if careful:  # the SVD by Jacobi: sigma_2 near sigma_3 (u3 ill-determined) or near 0 (truncated)
        sigma, u, Jtu = gram_svd(state)
        keep = [s > SINGULAR_RCOND * sigma[0] for s in sigma[:2]]
        # v_i g_i = J^T u_i g_i / sigma_i: 1 / sigma_i^2 on the strong directions, 1 / (s3^2 + c) on u_3.
        gains = [ca.if_else(k, 1.0 / ca.if_else(k, s * s, 1.0), 0.0) for k, s in zip(keep, sigma)]
        gains.append(1.0 / (sigma[2] * sigma[2] + c))
        rates: list[SX] = [0.0] * state.n
        for g, ui, jt in zip(gains, u, Jtu):
            coeff = g * lsum([a * x for a, x in zip(ui, b)])
            rates = [r + coeff * x for r, x in zip(rates, jt)]
        out["particular"] = rates
        out["singular"] = ca.if_else(ca.logic_and(keep[0], keep[1]), 0.0, 1.0)
    return out


def _gradient_step(
    state: SymState, hdot: SX, k: SX, gamma: float, careful: bool, weights: tuple[float, ...] | None = None
) -> dict[str, Any]:
    """``ArrayState.solve(hdot, k h_ref^2)`` (or ``weighted_solve``) and ``GradientNull.compute``."""
    h_ref, scale3, n = state.h_ref, state.scale3, state.n
    b = [hdot[0], hdot[1], hdot[2]]
    use_svd = ca.logic_and(k == 0, state.m < PINV_SVD_SWITCH * scale3)
    solve: Rows = state
    if weights is None:
        root, kk = [1.0] * n, k * (h_ref * h_ref)
    else:  # W^(1/2) J_w^T (J_w J_w^T + k I)^-1 b, J_w = J W^(1/2), as sr.weighted_solve
        root = [math.sqrt(w) for w in weights]
        solve, kk = state.scaled(root), k * h_ref**2
    particular = solve.apply_transpose(cramer3(solve.A, b, kk))
    singular: SX = 0.0
    if careful:
        exact, svd_singular = pinv_svd(solve, b, SINGULAR_RCOND)
        particular = [ca.if_else(use_svd, x, z) for x, z in zip(exact, particular)]
        singular = ca.if_else(use_svd, svd_singular, 0.0)
    if weights is not None:
        particular = [r * x for r, x in zip(root, particular)]
    g2 = ca.gradient(state.m2, state.theta)
    denom = 2.0 * ca.fmax(state.m / scale3, M_FLOOR) * scale3 * scale3
    grad = [g2[i] / denom for i in range(n)]
    if state.cofactor is not None:
        m2 = state.m * state.m
        s = lsum([c * v for c, v in zip(state.cofactor, grad)]) / ca.if_else(m2 > 0, m2, 1.0)
        proj = [ca.if_else(m2 <= 1e-24 * scale3 * scale3, 0.0, s * c) for c in state.cofactor]
    else:
        back = pinv_svd(state, state.apply(grad), NUMPY_PINV_RCOND)[0]
        proj = [x - y for x, y in zip(grad, back)]
    return {
        "particular": particular,
        "null": [gamma * p for p in proj],
        "k": k,
        "lam": gamma,
        "singular": singular,
        "careful": use_svd,
    }


@_body(_applies_lg)
def _lg(law: Any, state: SymState, hdot: SX, t: SX, careful: bool) -> dict[str, Any]:
    return _gradient_step(state, hdot, 0.0, law.null.gamma, careful)


@_body(_applies_sr_lg)
def _sr_lg(law: Any, state: SymState, hdot: SX, t: SX, careful: bool) -> dict[str, Any]:
    k = sr_gain_batch(state.m / state.scale3, law.k0, law.k_max, law.m_cr, where=ca.if_else, fmin=ca.fmin)
    if law.weights is not None and len(law.weights) != state.n:
        raise ShapeError(f"weights has {len(law.weights)} entries, the array has {state.n} CMGs")
    return _gradient_step(state, hdot, k, law.null.gamma, careful, law.weights)
