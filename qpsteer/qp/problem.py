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

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, real_array
from qpsteer.errors import NonFiniteError, ParameterError, ShapeError
from qpsteer.model.kinematics import ArrayState
from qpsteer.qp.scaling import ScaledQP, uniform_factors, uniform_qp
from qpsteer.qp.tolerances import SYMMETRY_RTOL

__all__ = [
    "K_FLOOR",
    "BoxQP",
    "as_weight_matrix",
    "kernel_source",
    "sr_diagonal",
    "sr_hessian",
    "sr_inputs",
    "sr_linear",
    "sr_qp",
    "sr_scaled",
    "sr_terms",
]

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

    Each is taken as a float array (lists and numpy arrays alike).

    Raises:
        ShapeError: The shapes do not agree.
        InputTypeError: An entry is not a real number (a string, a bool, None, complex).
        NonFiniteError: ``P`` or ``q`` has NaN or inf, or a bound is NaN (``-inf``/``inf`` mean none).
    """

    P: FloatArray
    q: FloatArray
    lb: FloatArray
    ub: FloatArray

    def __post_init__(self) -> None:
        arrays = {
            name: real_array(getattr(self, name), name, "shape (n, n)" if name == "P" else "shape (n,)")
            for name in ("P", "q", "lb", "ub")
        }
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)
        P, q, lb, ub = arrays.values()
        n = q.shape[0] if q.ndim == 1 else -1
        if n < 0 or P.shape != (n, n) or lb.shape != (n,) or ub.shape != (n,):
            raise ShapeError(
                f"BoxQP needs P (n, n), q, lb, ub (n,); got P {P.shape}, q {q.shape}, "
                f"lb {lb.shape}, ub {ub.shape}"
            )
        for name, arr in (("P", P), ("q", q)):
            if not np.all(np.isfinite(arr)):
                raise NonFiniteError(f"BoxQP: {name} must be finite (no NaN or inf), got {arr.tolist()}")
        for name, arr in (("lb", lb), ("ub", ub)):
            if np.any(np.isnan(arr)):
                raise NonFiniteError(f"BoxQP: {name} has NaN, got {arr.tolist()}; -inf / inf mean no bound")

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
    if not np.allclose(w, w.T, rtol=SYMMETRY_RTOL, atol=SYMMETRY_RTOL):
        raise ParameterError("weights must be a symmetric matrix")
    try:
        np.linalg.cholesky(w)
    except np.linalg.LinAlgError:
        raise ParameterError("weights must be positive definite") from None
    return 0.5 * (w + w.T)


def sr_inputs(
    state: ArrayState,
    hdot: Sequence[float],
    k: float,
    x_ref: list[float],
    weights: FloatArray | None = None,
    gimbal_weights: FloatArray | None = None,
) -> tuple[tuple[list[float], list[float], list[float]], list[float], float | list[float], list[float]]:
    r"""What :func:`sr_terms` reads for the SR QP at one state: the rows, request, curvature and preference.

    The torque weight :math:`W = L L^T` (Cholesky) enters as the rows of :math:`L^T J` and the
    request :math:`L^T \dot h` (so that :math:`J^T W J = (L^T J)^T (L^T J)`, summed in plain floats
    like the unweighted terms); the per-gimbal weights as the curvature :math:`c_i = c / w_i`.

    Returns:
        ``(rows, hdot, c, x_ref)``: three rows of n floats, 3 floats, ``c = k + K_FLOOR h_ref^2`` (a
        float, or n floats with gimbal weights), n floats.
    """
    c: float | list[float] = k + K_FLOOR * state.array.h_ref**2  # the floor on J / h_ref, like k
    rows = state.rows
    h = hdot if type(hdot) is list else list(hdot)
    if weights is not None:
        L = np.linalg.cholesky(weights).tolist()
        J0, J1, J2 = rows
        rows = tuple(  # type: ignore[assignment]
            [L[0][r] * a + L[1][r] * b + L[2][r] * d for a, b, d in zip(J0, J1, J2)] for r in range(3)
        )
        h = [L[0][r] * h[0] + L[1][r] * h[1] + L[2][r] * h[2] for r in range(3)]
    if gimbal_weights is not None:
        c = [c / w for w in np.asarray(gimbal_weights, dtype=float).tolist()]  # type: ignore[operator]
    return rows, h, c, x_ref


@functools.cache
def _kernels(n: int, per_gimbal: bool) -> dict[str, Callable[..., Any]]:
    """The formulas of :func:`sr_terms` for n gimbals, written out by one generator (:func:`kernel_source`).

    Written out (each entry one expression of named locals), they cost a third of a loop over the
    entries in plain Python at n = 4, for floats and arrays alike.
    """
    namespace: dict[str, Any] = {}
    exec(compile(kernel_source(n, per_gimbal), f"<qpsteer.qp.problem sr_terms, n = {n}>", "exec"), namespace)
    return {name: namespace[name] for name in ("diagonal", "hessian", "linear")}


def kernel_source(n: int, per_gimbal: bool = False) -> str:
    r"""The Python source of :func:`sr_terms`'s formulas for n gimbals (what :func:`_kernels` compiles).

    ``diagonal(rows, c)``: :math:`r_{0i}^2 + r_{1i}^2 + r_{2i}^2 + c_i`; ``hessian(rows, g, s)``: P
    with the diagonal g, entries ``(r0_i r0_j + r1_i r1_j + r2_i r2_j) s``; ``linear(rows, h, c, x)``:
    :math:`-(r_{0i} h_0 + r_{1i} h_1 + r_{2i} h_2) - c_i x_i`. ``c`` is one value, or n values when
    ``per_gimbal``.
    """
    a, b, d = ([f"{r}{i}" for i in range(n)] for r in "abd")
    unpack = f"    ({', '.join(a)},), ({', '.join(b)},), ({', '.join(d)},) = rows"
    ci = (lambda i: f"c[{i}]") if per_gimbal else (lambda i: "c")
    diagonal = ", ".join(f"a{i} * a{i} + b{i} * b{i} + d{i} * d{i} + {ci(i)}" for i in range(n))
    lines = [
        "def diagonal(rows, c):",
        unpack,
        f"    return [{diagonal}]",
        "",
        "def hessian(rows, g, s):",
        unpack,
    ]
    for i in range(n):
        for j in range(i + 1, n):
            lines.append(f"    p{i}_{j} = (a{i} * a{j} + b{i} * b{j} + d{i} * d{j}) * s")

    def entry(i: int, j: int) -> str:
        return f"g[{i}] * s" if i == j else f"p{min(i, j)}_{max(i, j)}"

    matrix = ", ".join("[" + ", ".join(entry(i, j) for j in range(n)) + "]" for i in range(n))
    xs = ", ".join(f"x{i}" for i in range(n))
    linear = ", ".join(f"-(a{i} * h0 + b{i} * h1 + d{i} * h2) - {ci(i)} * x{i}" for i in range(n))
    lines += [f"    return [{matrix}]", "", "def linear(rows, h, c, x):", unpack, "    h0, h1, h2 = h"]
    lines += [f"    ({xs},) = x", f"    return [{linear}]"]
    return "\n".join(lines) + "\n"


def sr_diagonal(rows: Sequence[Sequence[Any]], c: Any) -> list[Any]:
    """The diagonal of :func:`sr_terms`'s P before its factor: ``r0_i^2 + r1_i^2 + r2_i^2 + c_i``."""
    return _kernels(len(rows[0]), isinstance(c, list))["diagonal"](rows, c)  # type: ignore[no-any-return]


def sr_hessian(
    rows: Sequence[Sequence[Any]], c: Any, scale: float = 1.0, diag: list[Any] | None = None
) -> list[list[Any]]:
    r"""The SR QP's Hessian :math:`P = (J^T J + \mathrm{diag}(c))\,s`, n lists of n (see :func:`sr_terms`).

    Args:
        rows: The three rows of J (n entries each), N m s / rad.
        c: The curvature ``k + K_FLOOR h_ref^2``: one value, or a list of n (per-gimbal weights).
        scale: A factor s on P (the normalisation of :func:`sr_scaled`; 1: none).
        diag: :func:`sr_diagonal` of ``rows`` and ``c``, when already computed.
    """
    kernels = _kernels(len(rows[0]), isinstance(c, list))
    g = kernels["diagonal"](rows, c) if diag is None else diag
    return kernels["hessian"](rows, g, scale)  # type: ignore[no-any-return]


def sr_linear(
    rows: Sequence[Sequence[Any]], hdot: Sequence[Any] | FloatArray, c: Any, x_ref: Sequence[Any] | FloatArray
) -> list[Any]:
    r"""The SR QP's linear term :math:`q = -J^T \dot h - c\,x_{ref}`, n entries (see :func:`sr_terms`)."""
    return _kernels(len(rows[0]), isinstance(c, list))["linear"](rows, hdot, c, x_ref)  # type: ignore[no-any-return]


def sr_terms(
    rows: Sequence[Sequence[Any]], hdot: Sequence[Any] | FloatArray, c: Any, x_ref: Sequence[Any] | FloatArray
) -> tuple[list[list[Any]], list[Any]]:
    r"""The SR QP's terms :math:`P = J^T J + \mathrm{diag}(c)` and :math:`q = -J^T \dot h - c\,x_{ref}`.

    The one form of them (:func:`sr_hessian`, :func:`sr_linear`, :func:`sr_diagonal`, each written
    out for the array's n by one generator, :func:`kernel_source`): the per-step law gives it floats
    (:func:`sr_inputs`), the batched step rows of arrays over its states (each entry of P and q
    then an array); :func:`sr_qp` and :func:`sr_scaled` build on it. Each entry is summed in plain
    arithmetic, ``r0_i r0_j + r1_i r1_j + r2_i r2_j (+ c_i)``, not ``J.T @ J``: a BLAS kernel (with
    fused multiply-adds) rounds differently from machine to machine, and along the null space of J
    the QP's curvature is only ``k + K_FLOOR``, so that one rounding would move the rates by up to
    ~1e-7 rad/s. In this order (also the generated C's) the law's answer is the same on every
    machine, and P is exactly symmetric.

    Args:
        rows: The three rows of J (n entries each), N m s / rad.
        hdot: The request (3 entries), N m.
        c: The curvature ``k + K_FLOOR h_ref^2``: one value, or a list of n (per-gimbal weights).
        x_ref: The null preference (n entries), rad/s.

    Returns:
        P as n lists of n entries and q as n entries.
    """
    return sr_hessian(rows, c), sr_linear(rows, hdot, c, x_ref)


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
    Built by :func:`sr_terms` of :func:`sr_inputs`, as the QP law's step builds it.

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
    if len(x_ref) != n or lb.shape != (n,) or ub.shape != (n,):
        raise ShapeError(
            f"sr_qp: x_ref, lb and ub need shape ({n},), got {len(x_ref)}, {lb.shape}, {ub.shape}"
        )
    P, q = sr_terms(
        *sr_inputs(state, np.asarray(hdot, dtype=float).tolist(), k, list(x_ref), weights, gimbal_weights)
    )
    return BoxQP._trusted(np.array(P), np.array(q), lb, ub)


def sr_scaled(
    state: ArrayState, hdot: list[float], k: float, x_ref: list[float], lb: list[float], ub: list[float]
) -> ScaledQP:
    """:func:`sr_terms` normalised by :func:`~qpsteer.qp.scaling.scale_qp`, in one pass (the same numbers).

    For the per-step path's common case: W = I, a request of moderate size (``t = 1``: the whole
    linear term is :math:`q_1`) and the box ``[-d, d]^n`` (:func:`~qpsteer.qp.scaling.uniform_width`
    > 0), where the normalisation is one factor on P and one on q
    (:func:`~qpsteer.qp.scaling.uniform_factors`): P is formed once, already scaled.
    """
    rows, _, c, _ = sr_inputs(state, hdot, k, x_ref)
    kernels = _kernels(state.n, False)
    diag = kernels["diagonal"](rows, c)
    q = kernels["linear"](rows, hdot, c, x_ref)
    d = ub[0]
    factors = uniform_factors(max(diag), max(map(abs, q)), d, 1.0)
    quad, ratio, _ = factors
    return uniform_qp(kernels["hessian"](rows, diag, quad), [v * ratio for v in q], d, lb, ub, factors)
