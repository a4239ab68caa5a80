r"""Limits on the gimbal rates, each contributing a box :math:`l \le \dot\theta \le u` for n gimbals.

A limit is a small object validated at construction; :meth:`Limit.box` gives its :class:`Box` for an
array of n gimbals, and :func:`intersect` combines boxes (and says which gimbal is left with none):

>>> from qpsteer.qp.limits import Bounds, Hold, RateLimit, intersect
>>> box = intersect(RateLimit(2.0).box(4), Bounds(-1.0, 3.0).box(4), Hold([2]).box(4))
>>> box.lb.tolist(), box.ub.tolist()
([-1.0, -1.0, 0.0, -1.0], [2.0, 2.0, 0.0, 2.0])

Every value is a scalar (the same for each gimbal) or a vector of one value per gimbal, in rad/s
(rad/s^2 for :class:`AccelerationLimit`). The acceleration limit depends on the previous rates, so
its box is per step; the others are fixed once n is known.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable
from operator import sub
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, check_indices
from qpsteer.errors import InfeasibleError, NonFiniteError, ParameterError, ShapeError

#: The gimbal rate limit, rad/s, wherever none is given (a law, a problem file, a figure, a
#: summary): the paper's hardware limit (Bedrossian et al., Sec. IV, "a gimbal rate limit of
#: 2 rad/s as in Ref. 8").
DEFAULT_RATE_LIMIT = 2.0

__all__ = [
    "DEFAULT_RATE_LIMIT",
    "AccelerationLimit",
    "Bounds",
    "Box",
    "Limit",
    "Hold",
    "RateLimit",
    "intersect",
    "margin",
    "per_gimbal",
    "scale_into",
]


class Box(NamedTuple):
    """Rate bounds ``lb <= theta_dot <= ub``, rad/s, each of shape (n,) (``+-inf`` where unbounded)."""

    lb: FloatArray
    ub: FloatArray


class Limit(ABC):
    """A constraint on the gimbal rates that contributes a :class:`Box`."""

    #: True when the box depends on the previous step's rates.
    stateful: bool = False

    @property
    def size(self) -> int | None:
        """The number of gimbals the arguments fix (per-gimbal values), or None for scalars only."""
        return None

    @abstractmethod
    def box(self, n: int, x_prev: FloatArray | None = None) -> Box:
        """The box for an array of ``n`` gimbals; ``x_prev`` (rad/s, (n,)) are the previous rates.

        Raises:
            ShapeError: Per-gimbal values of another length than ``n``.
        """


def per_gimbal(arr: FloatArray, n: int, name: str) -> FloatArray:
    """``arr`` (scalar or shape (n,)) as a new float vector of shape (n,), or a :class:`ShapeError`."""
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ShapeError(
            f"{name} must be a scalar or have shape ({n},) for an array of {n} CMGs, got {arr.shape}"
        )
    return arr.astype(float, copy=True)


def _per_gimbal_values(value: ArrayLike, name: str, unit: str | None = None) -> FloatArray:
    """``value`` as a finite scalar or vector (one value per gimbal); positive when ``unit`` is given.

    Raises:
        ParameterError: Not numeric, or (with ``unit``) not all finite and > 0.
        ShapeError: More than one dimension.
        NonFiniteError: (without ``unit``) a NaN or infinite value.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a number or a vector of numbers, got {value!r}") from exc
    if arr.ndim > 1:
        raise ShapeError(
            f"{name} must be a scalar or a vector of one value per gimbal, got shape {arr.shape}"
        )
    if unit is not None:
        if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ParameterError(f"{name} must be finite and > 0 ({unit}), got {arr.tolist()}")
    elif not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _size(*arrays: FloatArray) -> int | None:
    sizes = {a.shape[0] for a in arrays if a.ndim}
    return sizes.pop() if sizes else None


class RateLimit(Limit):
    r"""The gimbal-rate limit :math:`|\dot\theta_i| \le r_i`.

    Args:
        limit: r, rad/s, > 0: a scalar or one value per gimbal.

    Raises:
        ParameterError: A non-positive, non-finite or non-numeric limit.
        ShapeError: More than one dimension.
    """

    def __init__(self, limit: ArrayLike = 2.0) -> None:
        self.limit = _per_gimbal_values(limit, "rate_limit", "rad/s")

    @property
    def size(self) -> int | None:
        """See :attr:`Limit.size`."""
        return _size(self.limit)

    def box(self, n: int, x_prev: FloatArray | None = None) -> Box:
        """``(-r, r)`` for n gimbals."""
        r = per_gimbal(self.limit, n, "rate_limit")
        return Box(-r, r)

    def __repr__(self) -> str:
        return f"RateLimit({self.limit.tolist()!r})"


class Bounds(Limit):
    r"""Explicit rate bounds :math:`lower_i \le \dot\theta_i \le upper_i`.

    Args:
        lower: Lower bounds, rad/s: a scalar or one value per gimbal.
        upper: Upper bounds, rad/s: a scalar or one value per gimbal.

    Raises:
        NonFiniteError: NaN or inf bounds.
        ShapeError: Vectors of different lengths, or more than one dimension.
        InfeasibleError: ``lower > upper`` for some gimbal.
    """

    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None:
        self.lower = _per_gimbal_values(lower, "bounds[0]")
        self.upper = _per_gimbal_values(upper, "bounds[1]")
        if self.lower.ndim and self.upper.ndim and self.lower.shape != self.upper.shape:
            raise ShapeError(f"bounds: lower has shape {self.lower.shape}, upper {self.upper.shape}")
        lo, hi = np.broadcast_arrays(self.lower, self.upper)
        if np.any(lo > hi):
            i = int(np.flatnonzero(np.atleast_1d(lo > hi))[0])
            raise InfeasibleError(
                f"empty rate box for gimbal {i}: lower bound {np.ravel(lo)[i]:g} > "
                f"upper bound {np.ravel(hi)[i]:g} rad/s"
            )

    @property
    def size(self) -> int | None:
        """See :attr:`Limit.size`."""
        return _size(self.lower, self.upper)

    def box(self, n: int, x_prev: FloatArray | None = None) -> Box:
        """``(lower, upper)`` for n gimbals."""
        return Box(per_gimbal(self.lower, n, "bounds[0]"), per_gimbal(self.upper, n, "bounds[1]"))

    def __repr__(self) -> str:
        return f"Bounds({self.lower.tolist()!r}, {self.upper.tolist()!r})"


class Hold(Limit):
    r"""Gimbals held still: :math:`\dot\theta_i = 0` (``lb = ub = 0``) for ``i`` in ``indices``.

    A box only: the array and the law's kinematics are unchanged (a failed gimbal is a model change,
    :meth:`qpsteer.CMGArray.with_locked`, or the QP law's ``locked=``, which builds on this box).

    Args:
        indices: Gimbal indices, >= 0 (0-based; duplicates are ignored).

    Raises:
        ParameterError: Indices that are not integers >= 0 (``1.5``, ``1.0``, ``True``, ``"1"``); at
            :meth:`box`, an index >= n.
    """

    def __init__(self, indices: Iterable[int] = ()) -> None:
        # Integers only: int(1.5) would silently lock gimbal 1 (floats, bools, strings are refused).
        self.indices = check_indices(indices, "hold")

    def box(self, n: int, x_prev: FloatArray | None = None) -> Box:
        """Zero for the held gimbals, unbounded for the others."""
        if self.indices and self.indices[-1] >= n:
            raise ParameterError(f"held gimbal index {self.indices[-1]} out of range for {n} CMGs")
        lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
        idx = list(self.indices)
        lb[idx] = 0.0
        ub[idx] = 0.0
        return Box(lb, ub)

    def __repr__(self) -> str:
        return f"Hold({list(self.indices)!r})"


class AccelerationLimit(Limit):
    r"""The gimbal acceleration limit :math:`|\dot\theta - \dot\theta_{prev}| \le a\,\Delta t`.

    Meant for sampled (zero-order-hold) control, where one evaluation is one control step of
    length :math:`\Delta t`.

    Args:
        limit: a, rad/s^2, > 0: a scalar or one value per gimbal.
        dt: The control interval, s, > 0.

    Raises:
        ParameterError: A non-positive or non-finite ``limit`` or ``dt``.
        ShapeError: More than one dimension.
    """

    stateful = True

    def __init__(self, limit: ArrayLike, dt: float) -> None:
        self.limit = _per_gimbal_values(limit, "accel_limit", "rad/s^2")
        self.dt = float(_per_gimbal_values(dt, "dt", "s").reshape(-1)[0])

    @property
    def size(self) -> int | None:
        """See :attr:`Limit.size`."""
        return _size(self.limit)

    def box(self, n: int, x_prev: FloatArray | None = None) -> Box:
        """``x_prev -+ a dt``; unbounded when there are no previous rates (the first step)."""
        step = per_gimbal(self.limit, n, "accel_limit") * self.dt
        if x_prev is None:
            return Box(np.full(n, -np.inf), np.full(n, np.inf))
        return Box(x_prev - step, x_prev + step)

    def __repr__(self) -> str:
        return f"AccelerationLimit({self.limit.tolist()!r}, dt={self.dt!r})"


def intersect(*boxes: Box) -> Box:
    """The intersection of boxes of one size n (elementwise max of ``lb``, min of ``ub``).

    Raises:
        InfeasibleError: The intersection is empty for some gimbal; the message names it and lists
            each box's bounds there.
        ShapeError: Boxes of different sizes, or no box.
    """
    if not boxes:
        raise ShapeError("intersect needs at least one box")
    try:
        lb = np.max([b.lb for b in boxes], axis=0)
        ub = np.min([b.ub for b in boxes], axis=0)
    except ValueError as exc:
        raise ShapeError(f"boxes of different sizes: {[b.lb.shape for b in boxes]}") from exc
    if np.any(lb > ub):
        i = int(np.flatnonzero(lb > ub)[0])
        parts = ", ".join(f"[{b.lb[i]:g}, {b.ub[i]:g}]" for b in boxes)
        raise InfeasibleError(
            f"empty rate box for gimbal {i}: lower bound {lb[i]:g} > upper bound {ub[i]:g} rad/s "
            f"(the intersection of {parts})"
        )
    return Box(lb, ub)


def margin(lb: list[float], x: list[float], ub: list[float]) -> float:
    """How far rates ``x`` are inside the box ``lb, ub`` (negative: how far outside), rad/s.

    Plain lists of n floats (the per-step path); NaN in ``x`` gives NaN.
    """
    return min(min(map(sub, x, lb)), min(map(sub, ub, x)))


def scale_into(x: list[float], lb: list[float], ub: list[float]) -> list[float]:
    """Rates ``x`` (n floats, rad/s) brought into the box, keeping their direction where possible.

    When 0 is inside the box, ``x`` is scaled uniformly by the largest factor <= 1 that brings
    every gimbal with ``lb < ub`` inside; gimbals with ``lb == ub`` (locked) are set to their
    bound. Otherwise (an acceleration limit away from rest) ``x`` is clipped. Non-finite ``x``
    becomes 0 first. The result is always inside the box.
    """
    n = len(x)
    if not math.isfinite(sum(x)):
        x = [0.0] * n
    if all(lb[i] <= 0.0 <= ub[i] for i in range(n)):
        s = 1.0
        for i in range(n):
            if lb[i] == ub[i]:
                continue
            if x[i] > ub[i]:
                s = min(s, ub[i] / x[i])
            elif x[i] < lb[i]:
                s = min(s, lb[i] / x[i])
        x = [lb[i] if lb[i] == ub[i] else s * x[i] for i in range(n)]
    return [min(max(x[i], lb[i]), ub[i]) for i in range(n)]
