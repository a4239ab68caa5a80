"""The requests of a batched simulation: :class:`BatchRequests`, checked once, read per sample.

A constant (N, 3), a callable ``t -> (N, 3)`` or a list of N maneuvers (:data:`BatchHdot`), with
the checks and messages of :func:`qpsteer.simulate` for each run's request.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector, check_finite, real_array
from qpsteer.errors import ParameterError, QpsteerError, ShapeError
from qpsteer.maneuvers import Maneuver
from qpsteer.sim.request import Request, RequestFailed, call_request, check_signature, resolve_request

__all__ = ["BatchHdot", "BatchRequests"]

#: A request for N runs: a constant (N, 3), a callable ``t -> (N, 3)``, or N maneuvers, N m.
BatchHdot = ArrayLike | Callable[[float], ArrayLike] | Sequence[Maneuver]


class BatchRequests:
    """The requests of N runs, checked once: ``first`` (N, 3) and ``at(t, idx)`` for the live runs."""

    def __init__(self, hdot: Any, n_runs: int | None, t_end: float | None, n: int) -> None:
        self.theta0: FloatArray | None = None
        self.t_end: FloatArray | None = None
        self.constant: FloatArray | None = None
        self._fn: Callable[[float], Any] | None = None
        if isinstance(hdot, Maneuver):
            raise ParameterError("hdot: pass a list of Maneuvers (one per run), not a single Maneuver")
        if isinstance(hdot, (list, tuple)) and hdot and any(isinstance(x, Maneuver) for x in hdot):
            self._maneuvers(hdot, t_end, n)
        elif callable(hdot):
            check_signature(hdot)
            self._fn = hdot
            self.first = self._value(call_request(hdot, 0.0), 0.0)
            check_finite(self.first, "hdot(0)")
        else:
            value = real_array(hdot, "hdot", "shape (N, 3) N m")
            if value.shape == (3,) and n_runs is not None:
                value = np.broadcast_to(value, (n_runs, 3))
            if value.ndim != 2 or value.shape[1] != 3 or value.shape[0] < 1:
                raise ShapeError(f"hdot must have shape (N, 3) N m with N >= 1, got shape {value.shape}")
            check_finite(value, "hdot")
            self.constant = self.first = np.array(value, dtype=float)
        self.n_runs = len(self.first)

    def _maneuvers(self, mans: Sequence[Any], t_end: float | None, n: int) -> None:
        reqs: list[Request] = []
        keys: dict[tuple[int, float], int] = {}
        group: list[int] = []
        ends, theta0 = [], []
        for i, man in enumerate(mans):
            if not isinstance(man, Maneuver):
                raise ParameterError(
                    f"hdot[{i}] must be a Maneuver like the others, got {type(man).__name__}"
                )
            if man.array.n != n:
                raise ShapeError(f"maneuver {man.name!r} is for {man.array.n} CMGs, the array has {n}")
            end = man.t_end if t_end is None else t_end
            key = (id(man), end)
            if key not in keys:
                keys[key] = len(reqs)
                reqs.append(resolve_request(man, end))
            group.append(keys[key])
            ends.append(end)
            theta0.append(man.theta0)
        self._reqs, self._group = reqs, np.array(group)
        self.t_end, self.theta0 = np.array(ends, dtype=float), np.array(theta0, dtype=float)
        self.first = np.array([reqs[g].first for g in group], dtype=float)

    def _value(self, raw: Any, t: float) -> FloatArray:
        """A callable's value as a real (N, 3) array (N fixed by the value at t = 0)."""
        value = real_array(raw, f"hdot({t:g})", "shape (N, 3) N m")
        size = getattr(self, "n_runs", None)
        if value.ndim != 2 or value.shape[1] != 3 or value.shape[0] < 1 or size not in (None, value.shape[0]):
            want = "(N, 3) with N >= 1" if size is None else f"({size}, 3)"
            raise ShapeError(f"hdot({t:g}) must have shape {want} N m, got shape {value.shape}")
        return np.asarray(value, dtype=float)

    def at(self, t: float, idx: np.ndarray) -> tuple[FloatArray, dict[int, QpsteerError]]:
        """The request of runs ``idx`` at time ``t`` (s), (K, 3), and the rows it is bad in.

        Raises:
            RequestFailed: The callable raised or returned a value of the wrong shape (every run).
        """
        if self.constant is not None:  # every run's row itself (no copy) while every run is live
            return (self.constant if len(idx) == len(self.constant) else self.constant[idx]), {}
        if self._fn is not None:
            try:
                rows = self._value(call_request(self._fn, t), t)[idx]
            except TimeoutError:
                raise
            except QpsteerError as err:
                raise RequestFailed(t, err) from err
            bad: dict[int, QpsteerError] = {}
            for j in np.flatnonzero(~np.isfinite(rows).all(axis=1)).tolist():
                try:  # the message simulate gives for this run's value
                    as_vector(rows[j], 3, f"hdot({t:g})", " N m")
                except QpsteerError as err:
                    bad[j] = err
            return rows, bad
        group = self._group[idx]
        out = np.empty((len(idx), 3))
        for g in np.unique(group):
            out[group == g] = self._reqs[g].at(t)
        return out, {}
