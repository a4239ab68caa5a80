r"""Failed gimbals in the QP law: ``locked=`` steers the free gimbals of :meth:`CMGArray.with_locked`.

``QPSteering(locked=[i, ...])`` is the QP law on ``array.with_locked(locked, theta[locked])``: the SR
schedule reads the free gimbals' singularity measure (normalised by their largest rotor momentum),
the null-motion preference is the free array's (so ``"qp-sr+null"`` needs four free gimbals, as
``"null"`` does on a locked array), and the locked rates are exactly 0. Because the free array's
Jacobian is the full one without the locked columns, the QP over all n gimbals with the locked rates
boxed at 0 has the same solution as the QP over the free ones; the law therefore keeps its n-gimbal
box and workspace and takes from the free array only what differs: m, k, the null preference, and
the split of the rates into particular and null parts. The Step's fields have the whole array's n
entries (0 at the locked gimbals); ``Step.m`` is the free array's m.

``hold=[i, ...]`` is the older, weaker constraint: the rates are boxed at 0 but the schedule and the
null motion see the whole array (a gimbal held still on purpose, not failed).
"""

from __future__ import annotations

from qpsteer._validate import FloatArray
from qpsteer.laws.protocol import Step
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import ArrayState

__all__ = ["FreeGimbals", "with_measure"]


class FreeGimbals:
    """The free gimbals of an array with ``locked`` failed: their kinematics and the embedding of rates.

    Args:
        locked: The locked gimbals, sorted 0-based indices (checked by the law).
    """

    def __init__(self, locked: tuple[int, ...]) -> None:
        self.locked = locked
        self._array: CMGArray | None = None
        self._sub: CMGArray | None = None
        self._free: tuple[int, ...] = ()

    def state(self, array: CMGArray, theta: FloatArray) -> ArrayState:
        """The free array's :class:`~qpsteer.model.kinematics.ArrayState` at the free angles of ``theta``.

        Raises:
            LockedGimbalError: Fewer than three free gimbals, or a locked index out of range.
        """
        sub = self._sub
        if sub is None or array is not self._array:  # arrays are immutable: one free array per array
            sub = array.with_locked(self.locked, theta[list(self.locked)])
            self._sub, self._array = sub, array
            self._free = tuple(i for i in range(array.n) if i not in self.locked)
        return ArrayState(sub, theta[list(self._free)])

    @property
    def free(self) -> tuple[int, ...]:
        """The free gimbals' indices in the whole array (empty before the first step)."""
        return self._free

    def embed(self, x_free: list[float], n: int) -> list[float]:
        """The whole array's n rates: ``x_free`` at the free gimbals, 0 at the locked ones."""
        out = [0.0] * n
        for i, v in zip(self._free, x_free):
            out[i] = v
        return out

    def pick(self, x: list[float]) -> list[float]:
        """The free gimbals' entries of the whole array's ``x``."""
        return [x[i] for i in self._free]

    def __getstate__(self) -> dict[str, object]:
        """Only the indices: the cached free array is rebuilt on the first step after unpickling."""
        return {"locked": self.locked, "_array": None, "_sub": None, "_free": ()}


def with_measure(step: Step, m: float) -> Step:
    """``step`` with the singularity measure ``m`` (the free gimbals' under ``locked=``)."""
    return Step._fast(**{**step.__dict__, "m": m})
