r"""Wie, Bailey and Heiberg's generalized singularity-robust (GSR) inverse, with a time-varying dither.

B. Wie, D. Bailey and C. Heiberg, "Singularity Robust Steering Logic for Redundant Single-Gimbal
Control Moment Gyros", J. Guid. Control Dyn. 24(5), 2001, pp. 865-872:

.. math::
    \dot\theta = J_n^T (J_n J_n^T + \lambda E)^{-1} \dot h_n, \qquad
    E = \begin{bmatrix} 1 & \epsilon_3 & \epsilon_2 \\ \epsilon_3 & 1 & \epsilon_1 \\
        \epsilon_2 & \epsilon_1 & 1 \end{bmatrix},

.. math::
    \epsilon_i = \epsilon_0 \sin(\omega t + \phi_i), \qquad
    \lambda = \lambda_0 \exp(-\mu \det(J_n J_n^T)),

with the normalised Jacobian :math:`J_n = J / h_{ref}` and request :math:`\dot h_n = \dot h / h_{ref}`
(:math:`h_{ref}` = ``array.h_ref``, the largest rotor momentum, N m s), i.e.
:math:`\dot\theta = J^T (J J^T + \lambda h_{ref}^2 E)^{-1} \dot h` in physical units: lambda0, mu
and eps0 are dimensionless and the published values (lambda0 = 0.01, mu = 10, eps0 = 0.01,
omega = pi/2 rad/s, phases 0, pi/2, pi; the values Valk et al., J. Guid. Control Dyn. 41(5), 2018,
Table 3, use) mean the same for any rotor momentum. The off-diagonal dither makes
:math:`(J J^T + \lambda E)^{-1} \dot h` leave the singular direction, so a request along it still
produces torque at an exactly singular state (the escape of an elliptic singularity the plain SR
inverse is trapped at). :math:`J_n J_n^T + \lambda E` is positive definite for
:math:`\lambda > 0`, :math:`0 \le \epsilon_0 < 1/2` (E is then diagonally dominant), so the rates
are finite at every state. The law is ``timed``: the rates depend on t (s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, check_request, real_number
from qpsteer.errors import ParameterError
from qpsteer.laws.base import check_positive, finish_step
from qpsteer.laws.batch import check_request_batch, chunked, finish_batch
from qpsteer.laws.protocol import SteeringLaw, Step, StepBatch
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import ArrayState
from qpsteer.model.kinematics_batch import BatchState, solve_sym3

__all__ = ["GeneralizedSR", "check_dither", "dither_matrix", "wie_lambda"]


def epsilon_rows(E: FloatArray, size: int) -> FloatArray:
    """``Step.extras["epsilon"]`` (E's off-diagonal epsilon_1..3) for ``size`` states at one t, (size, 3)."""
    return np.tile([float(E[1, 2]), float(E[0, 2]), float(E[0, 1])], (size, 1))


def dither_matrix(t: float, eps0: float, omega: float, phases: tuple[float, float, float]) -> FloatArray:
    r"""Wie's E: ones on the diagonal, :math:`\epsilon_i = \epsilon_0 \sin(\omega t + \phi_i)` off it."""
    e1, e2, e3 = (eps0 * math.sin(omega * t + p) for p in phases)
    return np.array([[1.0, e3, e2], [e3, 1.0, e1], [e2, e1, 1.0]])


def wie_lambda(m_n: float, lam0: float, mu: float) -> float:
    r""":math:`\lambda = \lambda_0 \exp(-\mu \det(J_n J_n^T))`, with :math:`\det(J_n J_n^T) = m_n^2`."""
    return lam0 * math.exp(-mu * m_n * m_n)


def check_dither(
    lam0: float, mu: float, eps0: float, omega: float, phases: Sequence[float]
) -> tuple[float, float, float, float, tuple[float, float, float]]:
    """Validate GSR's parameters: ``lam0 > 0``, ``mu >= 0``, ``0 <= eps0 < 0.5``, finite omega, 3 phases."""
    lam0 = check_positive(lam0, "lam0")
    mu = check_positive(mu, "mu", allow_zero=True)
    eps0 = check_positive(eps0, "eps0", allow_zero=True)
    if eps0 >= 0.5:
        raise ParameterError(f"eps0 must be < 0.5 (E stays positive definite), got {eps0!r}")
    omega = real_number(omega, "omega", unit="rad/s")
    if isinstance(phases, (str, bytes)) or not hasattr(phases, "__len__") or len(phases) != 3:
        raise ParameterError(f"phases must be three numbers (rad), got {phases!r}")
    p1, p2, p3 = (real_number(p, f"phases[{i}]", unit="rad") for i, p in enumerate(phases))
    return lam0, mu, eps0, omega, (p1, p2, p3)


class GeneralizedSR(SteeringLaw):
    """Generalized SR inverse with the dither matrix E(t) (Wie, Bailey and Heiberg 2001).

    Args:
        lam0: lambda0, the weight at a singular state (dimensionless, on ``J_n J_n^T``), > 0.
        mu: mu, the decay of lambda with ``det(J_n J_n^T)``, >= 0.
        eps0: Dither amplitude, 0 <= eps0 < 0.5.
        omega: Dither frequency, rad/s.
        phases: The three dither phases phi_1..phi_3, rad.

    ``Step.k`` is lambda; ``Step.extras["epsilon"]`` the three epsilon_i. The law is never exact
    (``singular`` is False), and never falls back: the 3 x 3 system is positive definite.

    ``rates_batch`` is batched (Cramer's rule on the N systems, one t, so one E, for every state;
    the per-state path's LU solve agrees to round-off times the system's condition number).

    Raises:
        ParameterError: A parameter outside the ranges above.
    """

    timed = True

    def __init__(
        self,
        lam0: float = 0.01,
        mu: float = 10.0,
        eps0: float = 0.01,
        omega: float = math.pi / 2,
        phases: Sequence[float] = (0.0, math.pi / 2, math.pi),
    ) -> None:
        self.lam0, self.mu, self.eps0, self.omega, self.phases = check_dither(lam0, mu, eps0, omega, phases)
        self.name = "gsr"

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        return self._step_at(array, theta, hdot, 0.0)

    def _step_at(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> Step:
        b = hdot.tolist()
        check_request(b, array.h_ref)
        state = ArrayState(array, theta)
        lam = wie_lambda(state.m / state.scale3, self.lam0, self.mu)
        E = dither_matrix(t, self.eps0, self.omega, self.phases)
        y = np.linalg.solve(state.gram() + (lam * array.h_ref**2) * E, hdot)
        rates = state.apply_transpose(y.tolist())
        epsilon = (float(E[1, 2]), float(E[0, 2]), float(E[0, 1]))
        return finish_step(state, hdot, rates, [0.0] * state.n, lam, 0.0, False, extras={"epsilon": epsilon})

    def _step_batch(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        return chunked(self._block, array, theta, hdot, t)

    def _block(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        check_request_batch(hdot, array.h_ref)
        state = BatchState(array, theta)
        m_n = state.m / state.scale3
        lam = self.lam0 * np.exp(-self.mu * m_n * m_n)
        E = dither_matrix(t, self.eps0, self.omega, self.phases)
        w = lam * array.h_ref**2
        a00, a01, a02, a11, a12, a22 = state.A
        M = (
            a00 + w * E[0, 0],
            a01 + w * E[0, 1],
            a02 + w * E[0, 2],
            a11 + w * E[1, 1],
            a12 + w * E[1, 2],
            a22 + w * E[2, 2],
        )
        rates = state.apply_transpose(solve_sym3(M, (hdot[:, 0], hdot[:, 1], hdot[:, 2])))
        extras = {"epsilon": epsilon_rows(E, state.size)}
        return finish_batch(state, hdot, rates, np.zeros_like(rates), lam, 0.0, False, extras=extras)

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {
            "lam0": self.lam0,
            "mu": self.mu,
            "eps0": self.eps0,
            "omega": self.omega,
            "phases": self.phases,
        }
