r"""The box QP as a value (:class:`BoxQP`), and the SR inverse posed as one (:func:`sr_qp`).

The QP steering law solves, at every control step,

.. math::
    \min_x\; \tfrac12 (J x - \dot h)^T W (J x - \dot h) + \tfrac12 (x - x_{ref})^T K (x - x_{ref})
    \quad \text{s.t.} \quad l \le x \le u

for the gimbal rates :math:`x = \dot\theta` (rad/s), with

- :math:`J` the array Jacobian at the current gimbal angles (3 x n, N m s / rad);
- :math:`W` a symmetric positive-definite torque-error weight (default :math:`I`);
- :math:`K = (k + \varepsilon h_{ref}^2) I` with :math:`k` the paper's SR schedule
  (:func:`~qpsteer.laws.sr_gain`, on the normalised Jacobian :math:`J / h_{ref}`, so ``k`` here is
  :math:`k_n h_{ref}^2`) and :math:`\varepsilon` = :data:`K_FLOOR` = 1e-8 a floor that keeps the QP
  strictly convex when
  :math:`k = 0` (its Hessian :math:`J^T W J + K` has the eigenvalue :math:`k + \varepsilon` along
  the null space of :math:`J`);
- :math:`x_{ref}` the null-motion preference: zero, or :math:`\lambda n` (eq. (5) as printed;
  :math:`\lambda n / m` with ``normalize=True``) from :class:`~qpsteer.laws.NondirectionalNull`;
- :math:`l, u` the rate box (:mod:`qpsteer.qp.limits`): :math:`\pm` the rate limit, intersected
  with explicit bounds, :math:`l = u = 0` for locked gimbals and :math:`|x - x_{prev}| \le a\,\Delta t`
  under an acceleration limit :math:`a`.

As a QP in the standard form :math:`\tfrac12 x^T P x + q^T x`:

.. math::
    P = J^T W J + (k + \varepsilon) I, \qquad q = -J^T W \dot h - (k + \varepsilon)\, x_{ref}.

**Box inactive.** The optimum is :math:`x = (J^T W J + cI)^{-1}(J^T W \dot h + c\,x_{ref})` with
:math:`c = k + \varepsilon`. Since :math:`J x_{ref} = 0`, for :math:`W = I` this is exactly
:math:`J^T (J J^T + c I)^{-1} \dot h + x_{ref}`: the closed-form SR (plus null motion) law with
:math:`k` replaced by :math:`k + \varepsilon`. The floor moves the rates by about
:math:`\varepsilon / (\sigma_{min}^2 + k)` relative; where the schedule gives :math:`k = 0`
(:math:`m > m_{CR} = 1`) the pyramid has :math:`\sigma_{min}^2 > 0.3`, so 1e-8 costs < 4e-8
relative. A smaller floor buys nothing: the null component of the solution is
:math:`(\text{null part of } q) / c`, and the rounding error of forming :math:`q` (about
1e-16 :math:`|\dot h|`) divided by :math:`c` is 1e-8 rad/s at :math:`c` = 1e-8 but 1e-4 at 1e-12.

**Box active.** The array delivers the torque closest (in :math:`W`) to the request that the box
allows; the law's :attr:`Step.torque_error <qpsteer.laws.Step.torque_error>` says how far it fell
short.

**Accuracy: "solved" is not the answer.** Along the null direction of :math:`J` the QP's curvature
is only :math:`c` (1e-8 when :math:`k = 0`), so a solver that stops on a residual tolerance
:math:`\epsilon` can be off by :math:`\epsilon / c` there: OSQP reports ``solved`` at
``eps_abs = eps_rel = 1e-8`` (and with polishing) with rates off by up to 2 rad/s on random states
with :math:`k = 0`. Polishing does not help: it is skipped when no bound is active and its
regularised refinement converges at rate :math:`\delta / (\delta + c)`. The exact active-set
refinement (:func:`qpsteer.qp.refine_active_set`) started from the solver's answer fixes it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray
from qpsteer.errors import NonFiniteError, ParameterError, ShapeError
from qpsteer.model.kinematics import ArrayState
from qpsteer.qp.scaling import ScaledQP, uniform_factors, uniform_qp

__all__ = ["BOX_SLACK", "K_FLOOR", "BoxQP", "as_weight_matrix", "sr_qp", "sr_scaled", "sr_terms"]

#: A solver answer outside the box by more than ``BOX_SLACK * (1 + max |bound|)`` is a failure.
BOX_SLACK = 1e-6

#: The floor :math:`\varepsilon` in :math:`K = (k + \varepsilon) I` (see the module docstring).
K_FLOOR = 1e-8


@dataclass(frozen=True)
class BoxQP:
    r"""A box-constrained QP :math:`\min_x \tfrac12 x^T P x + q^T x` s.t. :math:`l \le x \le u`.

    Attributes:
        P: Symmetric positive-definite Hessian, dense, shape (n, n).
        q: Linear term, shape (n,).
        lb: Lower bounds, shape (n,) (``-inf`` for none; ``lb == ub`` fixes a variable).
        ub: Upper bounds, shape (n,).

    Raises:
        ShapeError: The shapes do not agree.
    """

    P: FloatArray
    q: FloatArray
    lb: FloatArray
    ub: FloatArray

    def __post_init__(self) -> None:
        n = self.q.shape[0] if self.q.ndim == 1 else -1
        if n < 0 or self.P.shape != (n, n) or self.lb.shape != (n,) or self.ub.shape != (n,):
            raise ShapeError(
                f"BoxQP needs P (n, n), q, lb, ub (n,); got P {self.P.shape}, q {self.q.shape}, "
                f"lb {self.lb.shape}, ub {self.ub.shape}"
            )

    @classmethod
    def _trusted(cls, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray) -> BoxQP:
        """A BoxQP from arrays whose shapes the caller guarantees (no checks: the per-step path)."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "__dict__", {"P": P, "q": q, "lb": lb, "ub": ub})
        return obj

    @property
    def n(self) -> int:
        """The number of variables."""
        return int(self.q.shape[0])

    def objective(self, x: ArrayLike) -> float:
        r""":math:`\tfrac12 x^T P x + q^T x` at ``x`` (shape (n,))."""
        xa = np.asarray(x, dtype=float)
        return float(0.5 * xa @ self.P @ xa + self.q @ xa)

    def to_qpsolvers(self) -> Any:
        """The same problem as a :class:`qpsolvers.Problem` (copies of the arrays; no G, h, A, b)."""
        import qpsolvers

        return qpsolvers.Problem(self.P.copy(), self.q.copy(), lb=self.lb.copy(), ub=self.ub.copy())

    @classmethod
    def from_qpsolvers(cls, problem: Any) -> BoxQP:
        """A :class:`BoxQP` from a :class:`qpsolvers.Problem` with only ``P``, ``q``, ``lb``, ``ub``.

        Raises:
            ParameterError: The problem has general constraints (G, h, A, b) or no bounds.
        """
        if problem.G is not None or problem.A is not None or problem.lb is None or problem.ub is None:
            raise ParameterError("a box QP has bounds lb, ub and no general constraints (G, h, A, b)")
        P = problem.P.toarray() if hasattr(problem.P, "toarray") else problem.P
        return cls(
            np.asarray(P, dtype=float),
            np.asarray(problem.q, dtype=float).ravel(),
            np.asarray(problem.lb, dtype=float).ravel(),
            np.asarray(problem.ub, dtype=float).ravel(),
        )


def as_weight_matrix(weights: ArrayLike | None) -> FloatArray | None:
    """The torque-error weight W as a symmetric positive-definite (3, 3) array, or None for I.

    Args:
        weights: None (identity), a scalar, a (3,) diagonal or a symmetric positive-definite (3, 3).

    Raises:
        ParameterError: Not positive (definite), not symmetric, not numbers.
        NonFiniteError: NaN or inf entries.
        ShapeError: Any other shape.
    """
    if weights is None:
        return None
    try:
        w = np.asarray(weights, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"weights must be a scalar, (3,) or (3, 3) array, got {weights!r}") from exc
    if not np.all(np.isfinite(w)):
        raise NonFiniteError(f"weights must be finite, got {w.tolist()}")
    if w.ndim == 0:
        w = np.full(3, float(w))
    if w.shape == (3,):
        if np.any(w <= 0):
            raise ParameterError(f"weights must be > 0, got {w.tolist()}")
        return np.diag(w)
    if w.shape != (3, 3):
        raise ShapeError(f"weights must be a scalar, shape (3,) or (3, 3), got shape {w.shape}")
    if not np.allclose(w, w.T, rtol=1e-12, atol=1e-12):
        raise ParameterError("weights must be a symmetric matrix")
    try:
        np.linalg.cholesky(w)
    except np.linalg.LinAlgError:
        raise ParameterError("weights must be positive definite") from None
    return 0.5 * (w + w.T)


def sr_qp(
    state: ArrayState,
    hdot: FloatArray,
    k: float,
    x_ref: list[float],
    weights: FloatArray | None,
    lb: FloatArray,
    ub: FloatArray,
    *,
    gimbal_weights: FloatArray | None = None,
) -> BoxQP:
    r"""The SR inverse with null preference as a box QP (see the module docstring).

    .. math::
        P = J^T W J + (k + \varepsilon) D, \qquad q = -J^T W \dot h - (k + \varepsilon) D\, x_{ref},
        \qquad D = \mathrm{diag}(1 / w_i)

    With per-gimbal weights :math:`w_i` (``gimbal_weights``; D = I without) the unconstrained
    optimum is the weighted minimum-norm SR inverse
    :math:`x_{ref} + W_g J^T (J W_g J^T + (k + \varepsilon) I)^{-1} \dot h` for
    :math:`J x_{ref} = 0` (:math:`W_g = \mathrm{diag}(w_i)`): a gimbal with a small weight moves less.

    Args:
        state: The gimbal state's kinematics (:meth:`qpsteer.CMGArray.state`).
        hdot: Requested momentum rate, N m, shape (3,).
        k: SR weighting factor, >= 0 (:data:`K_FLOOR` is added here).
        x_ref: Null-motion preference, rad/s, n floats (zero for none).
        weights: Torque-error weight W, shape (3, 3) (:func:`as_weight_matrix`), or None for I.
        lb: Lower rate bounds, rad/s, shape (n,).
        ub: Upper rate bounds, rad/s, shape (n,).
        gimbal_weights: Per-gimbal weights w_i > 0, shape (n,), or None (all 1).

    Returns:
        The :class:`BoxQP`; ``lb`` and ``ub`` are stored as given (not copied).
    """
    n = state.n
    c = k + K_FLOOR * state.array.h_ref**2  # the floor on the normalised J / h_ref, like k
    if weights is None:
        # q = -J^T hdot - c x_ref in plain floats (three numpy calls would cost more).
        q = np.array(_linear(state, hdot.tolist(), c, x_ref))
        P = _gram4(state, c) if n == 4 else _gram(state, c)
    else:
        J = np.array(state.rows)
        WJ = weights @ J
        P = J.T @ WJ
        P.flat[:: n + 1] += c
        q = -(WJ.T @ hdot) - c * np.array(x_ref)
    if gimbal_weights is not None:  # (k + eps) I -> (k + eps) D on the diagonal and in q
        extra = c * (1.0 / np.asarray(gimbal_weights, dtype=float) - 1.0)
        P = P.copy()
        P.flat[:: n + 1] += extra
        q = q - extra * np.array(x_ref)
    if lb.shape != (n,) or ub.shape != (n,) or q.shape != (n,):
        raise ShapeError(f"sr_qp: x_ref, lb and ub need shape ({n},), got {q.shape}, {lb.shape}, {ub.shape}")
    return BoxQP._trusted(P, q, lb, ub)


def sr_terms(
    state: ArrayState,
    hdot: list[float],
    k: float,
    x_ref: list[float],
    weights: FloatArray | None,
    gimbal_weights: FloatArray | None = None,
) -> tuple[list[list[float]], list[float]]:
    """:func:`sr_qp`'s ``P`` and ``q`` as plain floats (n lists of n floats, n floats), for the per-step path.

    The same arithmetic as :func:`sr_qp` (so the same numbers), without a numpy array per term.
    """
    c = k + K_FLOOR * state.array.h_ref**2  # the floor on the normalised J / h_ref, like k
    if weights is not None or gimbal_weights is not None:
        zeros = np.zeros(state.n)
        qp = sr_qp(state, np.array(hdot), k, x_ref, weights, zeros, zeros, gimbal_weights=gimbal_weights)
        return qp.P.tolist(), qp.q.tolist()
    q = _linear(state, hdot, c, x_ref)
    if state.n != 4:
        return _gram(state, c).tolist(), q
    return _gram4_rows(state, c), q


def _gram(state: ArrayState, c: float) -> FloatArray:
    """``J^T J + c I``, shape (n, n), summed in plain floats: ``r0_i r0_j + r1_i r1_j + r2_i r2_j (+ c)``.

    Not ``J.T @ J``: a BLAS kernel (with fused multiply-adds) rounds differently from machine to
    machine, and along the null space of J the QP's curvature is only ``k + K_FLOOR``, so that one
    rounding would move the rates by up to ~1e-7 rad/s. Summed in this order (the order of
    :func:`_gram4_rows` and of the generated C) the law's answer is the same on every machine.
    """
    r0, r1, r2 = state.rows
    n = state.n
    return np.array(
        [
            [r0[i] * r0[j] + r1[i] * r1[j] + r2[i] * r2[j] + (c if i == j else 0.0) for j in range(n)]
            for i in range(n)
        ]
    )


def _gram4_rows(
    state: ArrayState, c: float, diag: list[float] | None = None, s: float = 1.0
) -> list[list[float]]:
    """``(J^T J + c I) s`` for n = 4, written out in plain floats (exactly symmetric), as 4 lists of 4.

    ``diag``: its diagonal before the factor (:func:`_gram4_diag`), when already computed.
    """
    (a0, a1, a2, a3), (b0, b1, b2, b3), (d0, d1, d2, d3) = state.rows
    g0, g1, g2, g3 = _gram4_diag(state, c) if diag is None else diag
    p01 = (a0 * a1 + b0 * b1 + d0 * d1) * s
    p02 = (a0 * a2 + b0 * b2 + d0 * d2) * s
    p03 = (a0 * a3 + b0 * b3 + d0 * d3) * s
    p12 = (a1 * a2 + b1 * b2 + d1 * d2) * s
    p13 = (a1 * a3 + b1 * b3 + d1 * d3) * s
    p23 = (a2 * a3 + b2 * b3 + d2 * d3) * s
    return [
        [g0 * s, p01, p02, p03],
        [p01, g1 * s, p12, p13],
        [p02, p12, g2 * s, p23],
        [p03, p13, p23, g3 * s],
    ]


def _gram4_diag(state: ArrayState, c: float) -> list[float]:
    """The diagonal of ``J^T J + c I`` for n = 4, written out."""
    (a0, a1, a2, a3), (b0, b1, b2, b3), (d0, d1, d2, d3) = state.rows
    return [
        a0 * a0 + b0 * b0 + d0 * d0 + c,
        a1 * a1 + b1 * b1 + d1 * d1 + c,
        a2 * a2 + b2 * b2 + d2 * d2 + c,
        a3 * a3 + b3 * b3 + d3 * d3 + c,
    ]


def _linear(state: ArrayState, hdot: list[float], c: float, x_ref: list[float]) -> list[float]:
    """``q = -J^T hdot - c x_ref`` (W = I), n floats; written out for n = 4."""
    r0, r1, r2 = state.rows
    h0, h1, h2 = hdot
    if state.n != 4:
        return [-(a * h0 + b * h1 + d * h2) - c * x for a, b, d, x in zip(r0, r1, r2, x_ref)]
    (a0, a1, a2, a3), (b0, b1, b2, b3), (d0, d1, d2, d3) = r0, r1, r2
    x0, x1, x2, x3 = x_ref
    return [
        -(a0 * h0 + b0 * h1 + d0 * h2) - c * x0,
        -(a1 * h0 + b1 * h1 + d1 * h2) - c * x1,
        -(a2 * h0 + b2 * h1 + d2 * h2) - c * x2,
        -(a3 * h0 + b3 * h1 + d3 * h2) - c * x3,
    ]


def sr_scaled(
    state: ArrayState, hdot: list[float], k: float, x_ref: list[float], lb: list[float], ub: list[float]
) -> ScaledQP:
    """:func:`sr_terms` normalised by :func:`~qpsteer.qp.scaling.scale_qp`, in one pass (the same numbers).

    For the per-step path's common case: W = I, n = 4, a request of moderate size (``t = 1``: the
    whole linear term is :math:`q_1`) and the box ``[-d, d]^4``
    (:func:`~qpsteer.qp.scaling.uniform_width` > 0), where the normalisation is one factor on P and
    one on q (:func:`~qpsteer.qp.scaling.uniform_factors`): P is formed once, already scaled.
    """
    c = k + K_FLOOR * state.array.h_ref**2  # the floor on the normalised J / h_ref, like k
    q = _linear(state, hdot, c, x_ref)
    diag = _gram4_diag(state, c)
    d = ub[0]
    factors = uniform_factors(max(diag), max(map(abs, q)), d, 1.0)
    quad, ratio, _ = factors
    q0, q1, q2, q3 = q
    ql = [q0 * ratio, q1 * ratio, q2 * ratio, q3 * ratio]
    return uniform_qp(_gram4_rows(state, c, diag, quad), ql, d, lb, ub, factors)


def _gram4(state: ArrayState, c: float) -> FloatArray:
    """``J^T J + c I`` for n = 4 from :func:`_gram4_rows` (one numpy call)."""
    return np.array(_gram4_rows(state, c))
