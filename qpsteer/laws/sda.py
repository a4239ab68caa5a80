r"""Ford and Hall's singular direction avoidance (SDA): damp only the smallest singular value.

K. A. Ford and C. D. Hall, "Singular Direction Avoidance Steering for Control-Moment Gyros",
J. Guid. Control Dyn. 23(4), 2000, pp. 648-656. From the singular value decomposition of the
normalised Jacobian :math:`J_n = J / h_{ref} = U S V^T` (:math:`\sigma_1 \ge \sigma_2 \ge \sigma_3`),

.. math::
    \dot\theta = V \,\mathrm{diag}\!\left(\frac{1}{\sigma_1}, \frac{1}{\sigma_2},
        \frac{\sigma_3}{\sigma_3^2 + \lambda}\right) U^T \dot h_n ,
    \qquad \dot h_n = \dot h / h_{ref} :

the pseudoinverse along the two strong directions, the SR inverse along the weakest one only, so
the torque error is confined to the singular direction :math:`u_3`. :math:`\lambda` is
dimensionless (on :math:`\sigma_n^2`; in physical units :math:`\sigma_3 / (\sigma_3^2 + \lambda
h_{ref}^2)`). The default :math:`\lambda = 0.01` is our choice, not Ford and Hall's (their value is
tied to their vehicle): it equals Wie's :math:`\lambda_0` (``"gsr"``), the weight both SR variants
give at a singular state of a unit-momentum array. A second singular value at round-off
(:math:`\sigma_2 \le 10^{-12} \sigma_1`, rank one, no real array) is truncated and the step
flagged ``singular``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, check_request
from qpsteer.laws.base import check_positive, finish_step
from qpsteer.laws.batch import check_request_batch, chunked, finish_batch
from qpsteer.laws.protocol import SteeringLaw, Step, StepBatch
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import SINGULAR_RCOND, ArrayState
from qpsteer.model.kinematics_batch import BatchState

__all__ = ["SingularDirectionAvoidance"]


class SingularDirectionAvoidance(SteeringLaw):
    """SDA: the pseudoinverse with only the smallest singular value damped, ``s3 / (s3^2 + lam)``.

    Args:
        lam: The damping lambda on the normalised squared singular value, > 0 (default 0.01).

    ``Step.k`` is lambda; ``Step.extras["sigma"]`` the normalised singular values (s1, s2, s3).

    ``rates_batch`` is batched: one stacked ``np.linalg.svd`` of the N Jacobians (the routine the
    per-state path calls on each), the rest elementwise.
    """

    def __init__(self, lam: float = 0.01) -> None:
        self.lam = check_positive(lam, "lam")
        self.name = "sda"

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        check_request(hdot.tolist(), array.h_ref)
        state = ArrayState(array, theta)
        h_ref = array.h_ref
        u, s, vt = np.linalg.svd(state.jacobian(), full_matrices=False)
        inv = np.empty(3)
        keep = s[:2] > SINGULAR_RCOND * s[0]
        inv[:2] = np.where(keep, 1.0 / np.where(keep, s[:2], 1.0), 0.0)
        inv[2] = s[2] / (s[2] * s[2] + self.lam * h_ref * h_ref)
        rates = vt.T @ (inv * (u.T @ hdot))
        sigma = tuple(float(x) for x in s / h_ref)
        return finish_step(
            state, hdot, rates.tolist(), [0.0] * state.n, self.lam, 0.0, not bool(keep.all()),
            extras={"sigma": sigma},
        )  # fmt: skip

    def _step_batch(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        return chunked(self._block, array, theta, hdot, t)

    def _block(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        check_request_batch(hdot, array.h_ref)
        state = BatchState(array, theta)
        h_ref = array.h_ref
        u, s, vt = np.linalg.svd(state.jacobian(), full_matrices=False)
        inv = np.empty_like(s)
        keep = s[:, :2] > SINGULAR_RCOND * s[:, :1]
        inv[:, :2] = np.where(keep, 1.0 / np.where(keep, s[:, :2], 1.0), 0.0)
        inv[:, 2] = s[:, 2] / (s[:, 2] * s[:, 2] + self.lam * h_ref * h_ref)
        coeff = inv * np.einsum("nji,nj->ni", u, hdot)
        rates = np.einsum("nji,nj->in", vt, coeff)
        return finish_batch(
            state, hdot, rates, np.zeros_like(rates), self.lam, 0.0, np.asarray(~keep.all(axis=1)),
            extras={"sigma": s / h_ref},
        )  # fmt: skip

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {"lam": self.lam}
