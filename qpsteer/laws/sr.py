r"""The singularity-robust (SR) inverse of Sec. III of Bedrossian et al.

.. math::
    \dot\theta = J^T (J J^T + k I)^{-1} \dot h + \dot\theta_N, \qquad
    k = \begin{cases} 0 & m > m_{CR} \\ \min(k_0 / m,\ k_{max}) & \text{otherwise} \end{cases}

the unique minimiser of :math:`\tfrac12 |J \dot\theta - \dot h|^2 + \tfrac{k}{2} |\dot\theta|^2`. The
torque error it accepts near singular states, :math:`\dot h - J \dot\theta = k (J J^T + kI)^{-1}
\dot h`, is reported on every :class:`Step`.

With per-gimbal weights :math:`W = \mathrm{diag}(w_1, \dots, w_n)` (``weights=``) the particular
part is the weighted minimum-norm solution
:math:`\dot\theta_P = W J^T (J W J^T + k I)^{-1} \dot h` (the minimiser of
:math:`\tfrac12 |J \dot\theta - \dot h|^2 + \tfrac{k}{2} \dot\theta^T W^{-1} \dot\theta`; a
gimbal with a small weight moves less), as in Wie (J. Guid. Control Dyn. 28(5), 2005) and Basilisk.

Normalised parameters (see :mod:`qpsteer.laws.base`): the schedule reads
:math:`m_n = m / h_{ref}^3` and k applies to :math:`J_n J_n^T = J J^T / h_{ref}^2`, so k0, k_max and
m_cr are dimensionless and mean the same for any rotor momentum (k is :math:`k\, h_{ref}^2` on
:math:`J J^T`, N^2 m^2 s^2). The weights are dimensionless.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, check_request
from qpsteer.errors import ParameterError, ShapeError
from qpsteer.laws.base import check_null, check_positive, damped_step, finish_step
from qpsteer.laws.batch import check_request_batch, chunked, damped_step_batch, finish_batch
from qpsteer.laws.batch_native import native_damped_step
from qpsteer.laws.protocol import BatchedNull, NullMotion, SteeringLaw, Step, StepBatch
from qpsteer.laws.schedules import sr_gain, sr_gain_batch
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import PINV_SVD_SWITCH, SINGULAR_RCOND, ArrayState
from qpsteer.model.kinematics_batch import BatchState, solve_sym3

__all__ = ["SRInverse", "check_sr_schedule", "check_weights", "weighted_solve", "weighted_solve_batch"]


def check_sr_schedule(k0: float, k_max: float, m_cr: float) -> tuple[float, float, float]:
    """Validate the SR schedule parameters (all finite, ``k0 >= 0``, ``k_max > 0``, ``m_cr >= 0``)."""
    k0 = check_positive(k0, "k0", allow_zero=True)
    k_max = check_positive(k_max, "k_max")
    m_cr = check_positive(m_cr, "m_cr", allow_zero=True)
    return k0, k_max, m_cr


def check_weights(weights: Sequence[float] | None) -> tuple[float, ...] | None:
    """Validate per-gimbal weights: None, or a sequence of finite numbers > 0 (one per CMG)."""
    if weights is None:
        return None
    if isinstance(weights, (str, bytes)) or not hasattr(weights, "__len__"):
        raise ParameterError(
            f"weights must be a sequence of numbers > 0 (one per CMG) or None, got {weights!r}"
        )
    return tuple(check_positive(w, f"weights[{i}]") for i, w in enumerate(weights))


def weighted_solve(
    state: ArrayState, b: list[float], k: float, weights: tuple[float, ...]
) -> tuple[list[float], bool]:
    r""":math:`W J^T (J W J^T + k I)^{-1} b` (k in the units of :math:`J J^T`) and whether J is singular.

    Computed as :math:`W^{1/2} J_w^T (J_w J_w^T + k I)^{-1} b` with :math:`J_w = J W^{1/2}`; at
    k = 0 near a singular state (``m`` below ``PINV_SVD_SWITCH * h_ref^3``) from the SVD of
    :math:`J_w`, truncated at ``SINGULAR_RCOND`` (finite rates, flagged singular at an exact one).

    Raises:
        ShapeError: ``len(weights) != n``.
    """
    if len(weights) != state.n:
        raise ShapeError(f"weights has {len(weights)} entries, the array has {state.n} CMGs")
    root = np.sqrt(np.array(weights))
    Jw = state.jacobian() * root
    rhs = np.array(b)
    if k == 0.0 and state.m < PINV_SVD_SWITCH * state.scale3:
        u, sv, vt = np.linalg.svd(Jw, full_matrices=False)
        keep = sv > SINGULAR_RCOND * sv[0]
        coeff = np.where(keep, (u.T @ rhs) / np.where(keep, sv, 1.0), 0.0)
        return (root * (vt.T @ coeff)).tolist(), not bool(keep.all())
    y = np.linalg.solve(Jw @ Jw.T + k * np.eye(3), rhs)
    return (root * (Jw.T @ y)).tolist(), False


def weighted_solve_batch(
    state: BatchState, b: tuple[FloatArray, FloatArray, FloatArray], k: FloatArray, weights: tuple[float, ...]
) -> tuple[FloatArray, np.ndarray]:
    r""":func:`weighted_solve` for N states: rates (n, N) and ``singular`` (N,); k (N,) on :math:`J J^T`.

    Cramer's rule on :math:`J_w J_w^T + k I` (the per-state path uses an LU solve: the two agree to
    round-off times its condition number, small wherever the SR schedule gives k = 0 above m_cr);
    the truncated SVD of :math:`J_w` at the states with k = 0 below ``PINV_SVD_SWITCH``.

    Raises:
        ShapeError: ``len(weights) != n``.
    """
    if len(weights) != state.n:
        raise ShapeError(f"weights has {len(weights)} entries, the array has {state.n} CMGs")
    root = np.sqrt(np.array(weights))[:, None]
    w0, w1, w2 = (r * root for r in state.rows)
    A = (
        np.einsum("in,in->n", w0, w0), np.einsum("in,in->n", w0, w1), np.einsum("in,in->n", w0, w2),
        np.einsum("in,in->n", w1, w1), np.einsum("in,in->n", w1, w2), np.einsum("in,in->n", w2, w2),
    )  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        y0, y1, y2 = solve_sym3((A[0] + k, A[1], A[2], A[3] + k, A[4], A[5] + k), b)
        x = root * (w0 * y0 + w1 * y1 + w2 * y2)
    singular = np.zeros(state.size, dtype=bool)
    rows = np.flatnonzero((k == 0.0) & (state.m < PINV_SVD_SWITCH * state.scale3))
    if rows.size:
        Jw = state.jacobian(rows) * root[:, 0]
        u, sv, vt = np.linalg.svd(Jw, full_matrices=False)
        keep = sv > SINGULAR_RCOND * sv[:, :1]
        rhs = np.stack([bi[rows] for bi in b], axis=1)
        coeff = np.where(keep, np.einsum("mji,mj->mi", u, rhs) / np.where(keep, sv, 1.0), 0.0)
        x[:, rows] = root * np.einsum("mji,mj->im", vt, coeff)
        singular[rows] = ~keep.all(axis=1)
    return x, singular


class SRInverse(SteeringLaw):
    """Singularity-robust inverse with the paper's schedule for k, optionally with null motion.

    Args:
        k0: Constant of the schedule ``k = k0 / m`` (dimension N^2 m^2 s^2 like ``J J^T``).
        k_max: Upper bound on k; must be > 0 so the 3 x 3 system stays regular at ``m = 0``.
        m_cr: Critical measure above which ``k = 0`` (pure pseudoinverse).
        null: A null-motion term, or None. ``SRInverse(null=NondirectionalNull())`` is ``"sr+null"``.
        weights: Per-gimbal weights (n numbers > 0, dimensionless), or None (all 1): the particular
            part is then ``W J^T (J W J^T + k I)^-1 hdot``; checked against n at the first step
            (:class:`~qpsteer.errors.ShapeError`).

    If ``k0 / m_cr > k_max`` the schedule jumps from 0 to ``k_max`` as m falls through ``m_cr``; that
    is allowed (the paper's values give ``k = 0.1`` just below ``m_cr = 1``).

    A request beyond ``max_i |hdot_i| <= 1e12 * max(h0)`` N m (``HDOT_MAX_RATIO``) raises
    :class:`~qpsteer.errors.MagnitudeError`, as for :class:`~qpsteer.laws.PseudoInverse`.

    ``rates_batch`` is batched (vectorised over the states, with or without weights) with no null
    term or a :class:`~qpsteer.laws.protocol.BatchedNull` one; it loops with another null term.
    Without weights, with no null term or a :class:`NondirectionalNull`, it runs the compiled
    kernel of :mod:`qpsteer.native` when one is available (bitwise the numpy rows;
    ``StepBatch.kernel`` is then ``"c"``).
    """

    def __init__(
        self,
        k0: float = 0.1,
        k_max: float = 0.2,
        m_cr: float = 1.0,
        null: NullMotion | None = None,
        weights: Sequence[float] | None = None,
    ) -> None:
        self.k0, self.k_max, self.m_cr = check_sr_schedule(k0, k_max, m_cr)
        self.null = check_null(null)
        self.weights = check_weights(weights)
        self.name = "sr" if null is None else "sr+null"

    def gain(self, m: float) -> float:
        """The SR weighting factor k for singularity measure m."""
        return sr_gain(m, self.k0, self.k_max, self.m_cr)

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        if self.weights is None:
            return damped_step(array, theta, hdot, self.null, self.gain)
        b = hdot.tolist()
        check_request(b, array.h_ref)
        state = ArrayState(array, theta)
        k = self.gain(state.m / state.scale3)
        particular, singular = weighted_solve(state, b, k * array.h_ref**2, self.weights)
        null_rates, lam = ([0.0] * array.n, 0.0) if self.null is None else self.null.compute(state)
        return finish_step(state, hdot, particular, null_rates, k, lam, singular)

    def gain_batch(self, m: FloatArray) -> FloatArray:
        """The SR weighting factor k for N normalised measures m, shape (N,)."""
        return sr_gain_batch(m, self.k0, self.k_max, self.m_cr)

    def _step_batch(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        if self.null is not None and not isinstance(self.null, BatchedNull):
            return super()._step_batch(array, theta, hdot, t)
        if self.weights is None and type(self).gain_batch is SRInverse.gain_batch:
            schedule = (self.k0, self.k_max, self.m_cr)
            fast = native_damped_step(array, theta, hdot, t, self.null, schedule, self._block)
            if fast is not None:
                return fast
        return chunked(self._block, array, theta, hdot, t)

    def _block(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        if self.weights is None:
            return damped_step_batch(array, theta, hdot, self.null, self.gain_batch)
        check_request_batch(hdot, array.h_ref)
        state = BatchState(array, theta)
        k = self.gain_batch(state.m / state.scale3)
        b = (hdot[:, 0], hdot[:, 1], hdot[:, 2])
        particular, singular = weighted_solve_batch(state, b, k * array.h_ref**2, self.weights)
        if self.null is None:
            null_rates, lam = np.zeros_like(particular), np.zeros(state.size)
        else:
            null_rates, lam = self.null.compute_batch(state)  # type: ignore[attr-defined]
        return finish_batch(state, hdot, particular, null_rates, k, lam, singular)

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        out: dict[str, Any] = {"k0": self.k0, "k_max": self.k_max, "m_cr": self.m_cr, "null": self.null}
        if self.weights is not None:
            out["weights"] = self.weights
        return out
