r"""Many states at once: :class:`StepBatch` and the input checks of ``law.rates_batch``.

``law.rates_batch(array, theta, hdot, t=0.0)`` evaluates a law at N states: ``theta`` of shape
(N, n) rad, ``hdot`` of shape (N, 3) or (3,) N m (one request for every state). The result has the
fields of :class:`~qpsteer.laws.Step`, each with a leading N axis, and row i equals
``law.rates(array, theta[i], hdot[i], t)``. A law without a vectorised form loops over the rows
(:attr:`StepBatch.vectorized` is then False); the laws that have one say so in their docstrings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from qpsteer._validate import FloatArray, check_finite, real_array
from qpsteer.errors import ShapeError

if TYPE_CHECKING:
    from qpsteer.laws.base import Step

__all__ = ["StepBatch", "as_batch"]

#: The Step fields that become (N, n) or (N, 3) arrays, and the scalar ones that become (N,).
VECTOR_FIELDS = ("theta_dot", "particular", "null", "torque_error")
SCALAR_FIELDS = (
    "m",
    "k",
    "singular",
    "lam",
    "fallback",
    "status",
    "iterations",
    "solve_time",
    "bound_active",
)
_DTYPES: dict[str, Any] = {
    "singular": bool, "fallback": bool, "bound_active": bool, "iterations": np.int64, "status": object,
}  # fmt: skip


@dataclass(frozen=True)
class StepBatch:
    """N evaluations of a steering law: the fields of :class:`~qpsteer.laws.Step` with a leading N axis.

    Attributes:
        theta_dot: Gimbal rates, rad/s, shape (N, n); always finite.
        particular: Torque-producing part, rad/s, (N, n).
        null: Null-motion part, rad/s, (N, n).
        m: Singularity measure ``sqrt(det(J J^T))`` per state, (N,).
        k: Normalised weighting factor used, (N,).
        torque_error: ``hdot - J theta_dot``, N m, (N, 3).
        singular: Exactly singular Jacobian, bool (N,).
        lam: Null-motion gain, (N,).
        fallback: The law fell back from its primary method, bool (N,).
        status: Per-state status strings, object array (N,).
        iterations: Solver iterations, int (N,).
        solve_time: Solver wall time per state, s, (N,).
        bound_active: A rate bound is active, bool (N,).
        vectorized: True when the law evaluated all rows at once; False when it looped over them.
    """

    theta_dot: FloatArray
    particular: FloatArray
    null: FloatArray
    m: FloatArray
    k: FloatArray
    torque_error: FloatArray
    singular: np.ndarray
    lam: FloatArray
    fallback: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    solve_time: FloatArray
    bound_active: np.ndarray
    vectorized: bool = True

    def __len__(self) -> int:
        return int(self.theta_dot.shape[0])

    def __getitem__(self, i: int) -> Step:
        """Row ``i`` as a :class:`~qpsteer.laws.Step`."""
        from qpsteer.laws.base import Step

        values = {f: getattr(self, f)[i] for f in VECTOR_FIELDS}
        for f in SCALAR_FIELDS:
            v = getattr(self, f)[i]
            values[f] = v.item() if isinstance(v, np.generic) else v
        return Step(**values)

    @classmethod
    def from_steps(cls, steps: Sequence[Step], n: int, vectorized: bool = False) -> StepBatch:
        """Stack N :class:`~qpsteer.laws.Step` (the looping form of ``rates_batch``)."""
        values: dict[str, Any] = {}
        for f in VECTOR_FIELDS:
            width = 3 if f == "torque_error" else n
            values[f] = np.array([getattr(s, f) for s in steps], dtype=float).reshape(len(steps), width)
        for f in SCALAR_FIELDS:
            dtype = _DTYPES.get(f, float)
            values[f] = np.array([getattr(s, f) for s in steps], dtype=dtype).reshape(len(steps))
        return cls(**values, vectorized=vectorized)

    def field_names(self) -> tuple[str, ...]:
        """The per-state fields (every field but ``vectorized``)."""
        return tuple(f.name for f in fields(self) if f.name != "vectorized")


def as_batch(theta: Any, hdot: Any, n: int) -> tuple[FloatArray, FloatArray]:
    """``theta`` as a finite (N, n) and ``hdot`` as a finite (N, 3) float array (a (3,) is repeated).

    Raises:
        InputTypeError: Not real numbers.
        ShapeError: ``theta`` is not (N, n) with N >= 1, or ``hdot`` is neither (3,) nor (N, 3).
        NonFiniteError: NaN or infinity in either.
    """
    th = real_array(theta, "theta", f"shape (N, {n}) rad")
    if th.ndim != 2 or th.shape[1] != n or th.shape[0] < 1:
        raise ShapeError(f"theta must have shape (N, {n}) rad with N >= 1, got shape {th.shape}")
    hd = real_array(hdot, "hdot", "shape (N, 3) or (3,) N m")
    if hd.shape == (3,):
        hd = np.broadcast_to(hd, (th.shape[0], 3))
    elif hd.shape != (th.shape[0], 3):
        raise ShapeError(f"hdot must have shape ({th.shape[0]}, 3) or (3,) N m, got shape {hd.shape}")
    check_finite(th, "theta")
    check_finite(hd, "hdot")
    return th, hd
