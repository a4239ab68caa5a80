r"""The Moore-Penrose pseudoinverse law :math:`\dot\theta = J^+ \dot h + \dot\theta_N`.

:math:`J^+ = J^T (J J^T)^{-1}` gives the minimum-norm exact solution of eq. (2). It is computed from
the 3 x 3 system :math:`J J^T y = \dot h` while :math:`m \ge 10^{-3}` and from the SVD of J below
that (no explicit inverse of a near-singular :math:`J J^T`). At an exact singular state the
truncated SVD gives finite rates, and the step is flagged ``singular``.
"""

from __future__ import annotations

from typing import Any

from qpsteer._validate import FloatArray
from qpsteer.laws.base import check_null, damped_step
from qpsteer.laws.batch import chunked, damped_step_batch
from qpsteer.laws.batch_native import native_damped_step
from qpsteer.laws.protocol import BatchedNull, NullMotion, SteeringLaw, Step, StepBatch
from qpsteer.model.array import CMGArray

__all__ = ["PseudoInverse"]


class PseudoInverse(SteeringLaw):
    """Moore-Penrose pseudoinverse steering, optionally with a null-motion term.

    Args:
        null: A null-motion term (for instance :class:`NondirectionalNull`), or None. With
            ``NondirectionalNull()`` this is the paper's eq. (5), registered as ``"null"``.

    A request beyond ``max_i |hdot_i| <= 1e12 * max(h0)`` N m (``HDOT_MAX_RATIO``) raises
    :class:`~qpsteer.errors.MagnitudeError`: within it the rates and the torque error are finite
    at every state, the exactly singular ones included.

    ``rates_batch`` is batched (vectorised over the states, :func:`~qpsteer.laws.batch.damped_step_batch`)
    with no null term or a :class:`~qpsteer.laws.protocol.BatchedNull` one; it loops with another null term.
    With no null term or a :class:`~qpsteer.laws.NondirectionalNull` it runs the compiled kernel of
    :mod:`qpsteer.native` when one is available (bitwise the numpy rows; ``StepBatch.kernel`` "c").
    """

    exact = True

    def __init__(self, null: NullMotion | None = None) -> None:
        self.null = check_null(null)
        self.name = "mp" if null is None else "null"

    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        return damped_step(array, theta, hdot, self.null)

    def _step_batch(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        if self.null is not None and not isinstance(self.null, BatchedNull):
            return super()._step_batch(array, theta, hdot, t)
        fast = native_damped_step(array, theta, hdot, t, self.null, None, self._block)
        return chunked(self._block, array, theta, hdot, t) if fast is None else fast

    def _block(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        return damped_step_batch(array, theta, hdot, self.null)

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {"null": self.null}
