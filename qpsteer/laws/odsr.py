r"""Wie's off-diagonal singularity-robust (o-DSR) inverse: gimbal weights and a dithered SR term.

B. Wie, "Singularity Escape/Avoidance Steering Logic for Control Moment Gyro Systems", J. Guid.
Control Dyn. 28(5), 2005, pp. 948-956, as restated by D. Valk, J. Berry and H. Vallery, J. Guid.
Control Dyn. 41(5), 2018, eqs. (60)-(63) and Table 3 (and their public MATLAB,
``get_gamma_dot_c_Wie2005.m``):

.. math::
    \dot\theta = W J_n^T (J_n W J_n^T + V)^{-1} \dot h_n, \qquad V = \lambda E,

.. math::
    W = \begin{bmatrix} W_1 & \lambda & \cdots & \lambda \\ \lambda & W_2 & & \vdots \\
        \vdots & & \ddots & \lambda \\ \lambda & \cdots & \lambda & W_n \end{bmatrix},

with E, :math:`\epsilon_i(t)` and :math:`\lambda = \lambda_0 \exp(-\mu \det(J_n J_n^T))` as in
:mod:`qpsteer.laws.gsr`, on the normalised :math:`J_n = J / h_{ref}`, :math:`\dot h_n = \dot h /
h_{ref}` (in physical units :math:`\dot\theta = W J^T (J W J^T + \lambda h_{ref}^2 E)^{-1} \dot h`);
the weights :math:`W_i` are dimensionless. With all :math:`W_i = 1` and :math:`\lambda \to 0` it is
the pseudoinverse; the off-diagonal :math:`\lambda` in W couples the gimbals near a singular state.
Valk et al.'s comparison runs (their Fig. 5) use weights (0.001, 0.1, 0.1, 0.1); the default here
is all 1.

W need not be positive definite (a small :math:`W_i` beside an off-diagonal :math:`\lambda`), so
:math:`J_n W J_n^T + V` can be singular: where its reciprocal condition number falls below
``1e-12`` the step falls back to the GSR inverse (W = I) and says so (``Step.fallback``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from qpsteer._validate import GAIN_MAX, FloatArray, check_request
from qpsteer.errors import ParameterError, ShapeError
from qpsteer.laws.base import finish_step
from qpsteer.laws.batch import check_request_batch, chunked, finish_batch
from qpsteer.laws.gsr import check_dither, dither_matrix, epsilon_rows, wie_lambda
from qpsteer.laws.protocol import SteeringLaw, Step, StepBatch
from qpsteer.laws.sr import check_weights
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import ArrayState
from qpsteer.model.kinematics_batch import BatchState

__all__ = ["OffDiagonalSR", "RCOND_FALLBACK"]

#: Below this reciprocal condition number of ``J_n W J_n^T + V`` the step falls back to GSR.
RCOND_FALLBACK = 1e-12


class OffDiagonalSR(SteeringLaw):
    """Wie's o-DSR inverse, ``W J^T (J W J^T + lambda E)^-1 hdot`` (normalised), with a dither.

    Args:
        lam0: As for :class:`~qpsteer.laws.gsr.GeneralizedSR` (the damping scale), at most 1e12
            (:data:`~qpsteer._validate.GAIN_MAX`; W holds it off its diagonal).
        mu: As for GeneralizedSR (how fast the damping falls with m).
        eps0: As for GeneralizedSR (the dither's amplitude).
        omega: As for GeneralizedSR (the dither's frequency, rad/s).
        phases: As for GeneralizedSR (the three dither phases, rad).
        weights: The diagonal weights W_i (n numbers > 0), or None: all 1. Checked against n at
            the first step (:class:`~qpsteer.errors.ShapeError`).

    ``Step.k`` is lambda; ``Step.extras["epsilon"]`` the three epsilon_i.

    ``rates_batch`` is batched: the per-state matrix products, eigenvalues and solves stacked over
    the N states (one t, so one E, for every state), the GSR fallback where the test fails.
    """

    timed = True

    def __init__(
        self,
        lam0: float = 0.01,
        mu: float = 10.0,
        eps0: float = 0.01,
        omega: float = math.pi / 2,
        phases: Sequence[float] = (0.0, math.pi / 2, math.pi),
        weights: Sequence[float] | None = None,
    ) -> None:
        self.lam0, self.mu, self.eps0, self.omega, self.phases = check_dither(lam0, mu, eps0, omega, phases)
        if self.lam0 > GAIN_MAX:  # W has lam0 off its diagonal: J W J^T would overflow
            raise ParameterError(f"lam0 must be <= {GAIN_MAX:g} (J W J^T overflows beyond), got {lam0!r}")
        self.weights = check_weights(weights)
        self.name = "o-dsr"

    def weight_matrix(self, n: int, lam: float) -> FloatArray:
        """W: the weights on the diagonal, lambda off it, shape (n, n)."""
        w = np.ones(n) if self.weights is None else np.array(self.weights)
        if w.shape != (n,):
            raise ShapeError(f"weights has {w.size} entries, the array has {n} CMGs")
        W = np.full((n, n), lam)
        np.fill_diagonal(W, w)
        return W

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        return self._step_at(array, theta, hdot, 0.0)

    def _step_at(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> Step:
        check_request(hdot.tolist(), array.h_ref)
        state = ArrayState(array, theta)
        lam = wie_lambda(state.m / state.scale3, self.lam0, self.mu)
        E = dither_matrix(t, self.eps0, self.omega, self.phases)
        V = (lam * array.h_ref**2) * E
        J = state.jacobian()
        W = self.weight_matrix(state.n, lam)
        WJt = W @ J.T
        M = J @ WJt + V
        eig = np.abs(np.linalg.eigvalsh(M))  # M is symmetric: W and V are
        fallback = not eig.min() > RCOND_FALLBACK * eig.max()
        if fallback:
            rates = J.T @ np.linalg.solve(state.gram() + V, hdot)
        else:
            rates = WJt @ np.linalg.solve(M, hdot)
        epsilon = (float(E[1, 2]), float(E[0, 2]), float(E[0, 1]))
        return finish_step(
            state, hdot, rates.tolist(), [0.0] * state.n, lam, 0.0, False, fallback=bool(fallback),
            extras={"epsilon": epsilon},
        )  # fmt: skip

    def _step_batch(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        return chunked(self._block, array, theta, hdot, t)

    def _block(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        check_request_batch(hdot, array.h_ref)
        state = BatchState(array, theta)
        n, N = state.n, state.size
        lam = self.lam0 * np.exp(-self.mu * (state.m / state.scale3) * (state.m / state.scale3))
        E = dither_matrix(t, self.eps0, self.omega, self.phases)
        V = (lam * array.h_ref**2)[:, None, None] * E
        J = state.jacobian()
        w = np.ones(n) if self.weights is None else np.array(self.weights)
        if w.shape != (n,):
            raise ShapeError(f"weights has {w.size} entries, the array has {n} CMGs")
        W = np.broadcast_to(lam[:, None, None], (N, n, n)).copy()
        W[:, np.arange(n), np.arange(n)] = w
        Jt = np.swapaxes(J, 1, 2)
        WJt = W @ Jt
        M = J @ WJt + V
        eig = np.abs(np.linalg.eigvalsh(M))
        fallback = ~(eig.min(axis=1) > RCOND_FALLBACK * eig.max(axis=1))
        rhs = hdot[:, :, None]
        rates = np.empty((N, n))
        good = np.flatnonzero(~fallback)
        if good.size:
            rates[good] = (WJt[good] @ np.linalg.solve(M[good], rhs[good]))[:, :, 0]
        bad = np.flatnonzero(fallback)
        if bad.size:
            gram = J[bad] @ Jt[bad]
            rates[bad] = (Jt[bad] @ np.linalg.solve(gram + V[bad], rhs[bad]))[:, :, 0]
        part = np.ascontiguousarray(rates.T)
        extras = {"epsilon": epsilon_rows(E, N)}  # one t: one E
        zero = np.zeros_like(part)
        return finish_batch(state, hdot, part, zero, lam, 0.0, False, fallback=fallback, extras=extras)

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {
            "lam0": self.lam0, "mu": self.mu, "eps0": self.eps0, "omega": self.omega, "phases": self.phases,
            "weights": self.weights,
        }  # fmt: skip
