r"""Local gradient (LG) null motion: move along the null space up the gradient of m.

.. math::
    \dot\theta = J^{\#} \dot h + \gamma\, (I - J^+ J)\, \nabla m_n ,

with :math:`J^{\#}` the pseudoinverse (``"lg"``) or the SR inverse (``"sr+lg"``), :math:`I - J^+ J`
the projector onto the null space of J and :math:`m_n = m / h_{ref}^3 =
\sqrt{\det(J_n J_n^T)}` the normalised singularity measure (dimensionless, so :math:`\gamma`, in
rad^2/s, means the same for any rotor momentum). The gradient-projection method of redundancy
resolution (Liegeois, IEEE Trans. Syst. Man Cybern. 7(12), 1977) with m as the objective; unlike the
nondirectional law of eq. (5) it works for any n >= 4: the projection is the cofactor's for n = 4
and the pseudoinverse's for n > 4. The null motion never decreases m to first order:
:math:`\nabla m \cdot \dot\theta_N = \gamma\, |(I - J^+ J) \nabla m|^2 \ge 0`.

The gradient comes from that of :math:`m_n^2 = \det(J_n J_n^T)`, which is smooth everywhere
(:func:`qpsteer.model.singularity.det_gradient`): :math:`\nabla m_n = \nabla(m_n^2) / (2 \max(m_n,
m_{floor}))` with :math:`m_{floor} = 10^{-6}` (``M_FLOOR``), where m itself is not differentiable.
At an exactly singular state :math:`\nabla(m^2) = 0`, so the null motion vanishes there (the
particular part then decides, as without null motion).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.laws.base import check_positive
from qpsteer.laws.protocol import BatchedNull, NullMotion
from qpsteer.model.kinematics import ArrayState
from qpsteer.model.kinematics_batch import BatchState
from qpsteer.model.singularity import det_gradient

__all__ = ["M_FLOOR", "GradientNull"]

#: Floor on the normalised measure m_n in ``grad m_n = grad(m_n^2) / (2 m_n)``.
M_FLOOR = 1e-6


class GradientNull(NullMotion, BatchedNull):
    """Local gradient null motion, ``gamma (I - J^+ J) grad m_n``, for any n >= 4.

    Batched (:meth:`compute_batch`): the gradient of every state in one
    :func:`~qpsteer.model.singularity.det_gradient` call, projected with the cofactor (n = 4) or a stacked
    pseudoinverse (n > 4).

    Args:
        gamma: The gain gamma, rad^2/s, > 0 (default 1.0: a null rate of at most |grad m_n| rad/s).
    """

    applies_to = "any array (no null space, so no null motion, on 3 free CMGs)"

    def __init__(self, gamma: float = 1.0) -> None:
        self.gamma = check_positive(gamma, "gamma")

    def gradient(self, state: ArrayState) -> list[float]:
        """The gradient of the normalised measure m_n, 1/rad, n floats (floored at ``M_FLOOR``)."""
        scale3 = state.scale3
        g2 = det_gradient(state.array, state.theta)  # type: ignore[arg-type]
        denom = 2.0 * max(state.m / scale3, M_FLOOR) * scale3 * scale3
        return (g2 / denom).tolist()

    def compute(self, state: ArrayState) -> tuple[list[float], float]:
        """Null rates ``gamma (I - J^+ J) grad m_n``, rad/s, and gamma.

        With three free gimbals there is no null space: the rates are exactly zero (the projection
        would leave round-off of 1e-14..1e-11 rad/s, differing between the per-step and batched forms).
        """
        if state.n <= 3:
            return [0.0] * state.n, self.gamma
        proj = state.null_part(self.gradient(state))
        return [self.gamma * p for p in proj], self.gamma

    def compute_batch(self, state: BatchState) -> tuple[FloatArray, FloatArray]:
        """:meth:`compute` for N states: null rates (n, N), rad/s, and gamma (N,)."""
        if state.array.n <= 3:  # no null space: exactly zero, as in compute
            return np.zeros((state.array.n, state.size)), np.full(state.size, self.gamma)
        scale3 = state.scale3
        g2 = det_gradient(state.array, state.theta).T  # type: ignore[arg-type]
        denom = 2.0 * np.maximum(state.m / scale3, M_FLOOR) * scale3 * scale3
        proj = state.null_part(g2 / denom)
        return self.gamma * proj, np.full(state.size, self.gamma)

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {"gamma": self.gamma}

    def __repr__(self) -> str:
        return f"GradientNull(gamma={self.gamma!r})"
