"""The torque request of a simulation as a function of time, checked once before the run.

:func:`resolve_request` turns what :func:`qpsteer.simulate` accepts as ``hdot`` (a constant, a
callable ``t -> (3,)`` or a :class:`~qpsteer.maneuvers.Maneuver`) into a :class:`Request`: the
request at time ``t`` and the times where it jumps.

- A constant and a maneuver's segments are checked once (real numbers, shape (3,), finite; the
  segment times finite with ``t_start < t_end``), so the run only looks them up.
- A callable is checked once at ``t = 0``: its signature must accept ``hdot(t)``
  (:class:`~qpsteer.errors.SignatureError`), the call must not raise
  (:class:`~qpsteer.errors.TorqueRequestError`, the callable's exception as ``__cause__``), and the
  value must be a finite (3,) vector (:class:`~qpsteer.errors.ShapeError`,
  :class:`~qpsteer.errors.NonFiniteError`). Later calls get the same checks, but a failure then
  raises :class:`RequestFailed`, which the simulator turns into a ``"failed"`` run that keeps its
  samples; ``RequestFailed.error`` is the named error it stores as ``Trajectory.error``.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_vector, check_request, real_number
from qpsteer.errors import ParameterError, QpsteerError, SignatureError, TorqueRequestError
from qpsteer.maneuvers import Maneuver, Segment

__all__ = ["Request", "RequestFailed", "call_request", "check_signature", "resolve_request"]


class RequestFailed(Exception):
    """A request callable failed during a run (after its check at t = 0).

    Attributes:
        t: The time of the call, s.
        error: The named error describing it (its ``__cause__`` is the callable's own exception).
    """

    def __init__(self, t: float, error: QpsteerError) -> None:
        super().__init__(str(error))
        self.t = t
        self.error = error


@dataclass(frozen=True)
class Request:
    """The torque request of one run.

    Attributes:
        at: The request at time ``t`` (s), N m, shape (3,); may raise :class:`RequestFailed`.
        breaks: Times in ``(0, t_end)`` where a piecewise-constant request jumps, sorted; None for a
            callable (no known structure: the continuous method samples it at every stage).
        first: The request at ``t = 0``, checked (a callable is not called at 0 a second time).
    """

    at: Callable[[float], FloatArray]
    breaks: list[float] | None
    first: FloatArray


def check_signature(fn: Callable[..., Any]) -> None:
    """Raise :class:`SignatureError` when ``fn`` cannot be called as ``fn(t)``."""
    try:
        signature = inspect.signature(fn)
    except (TypeError, ValueError):  # no signature to read (some builtins): the call at t = 0 tells
        return
    try:
        signature.bind(0.0)
    except TypeError as exc:
        raise SignatureError(
            f"hdot must be callable as hdot(t) (t in s, returning shape (3,) N m); {fn!r} cannot: {exc}"
        ) from None


def call_request(fn: Callable[[float], Any], t: float) -> Any:
    """``fn(t)``, its exception (other than a time limit's) raised as :class:`TorqueRequestError`."""
    try:
        return fn(t)
    except TimeoutError:
        raise
    except Exception as exc:
        raise TorqueRequestError(f"hdot({t:g}) raised {type(exc).__name__}: {exc}") from exc


def _callable_request(fn: Callable[[float], Any]) -> Request:
    check_signature(fn)
    first = as_vector(call_request(fn, 0.0), 3, "hdot(0)", " N m").copy()

    def at(t: float) -> FloatArray:
        try:
            value = call_request(fn, t)
            if isinstance(value, np.ndarray) and value.shape == (3,) and value.dtype == np.float64:
                if math.isfinite(sum(value.tolist())):
                    # A copy: a callable that refills one buffer must not change recorded samples.
                    return value.copy()
            return as_vector(value, 3, f"hdot({t:g})", " N m").copy()
        except TimeoutError:  # a time limit's alarm (qpsteer's RunTimeoutError too): not the request's
            raise
        except QpsteerError as err:
            raise RequestFailed(t, err) from err

    return Request(at, None, first)


def _checked_segments(man: Maneuver) -> Maneuver:
    """``man`` with every segment's times and request checked (and converted to floats if needed).

    A segment's request is bounded as in a problem file (``max |hdot_i| <= 1e12 * max(h0)`` N m).
    """
    segments: list[Segment] = []
    for i, seg in enumerate(man.segments):
        where = f"maneuver {man.name!r} segments[{i}]"
        t0 = real_number(seg.t_start, f"{where}.t_start", unit="s")
        t1 = real_number(seg.t_end, f"{where}.t_end", unit="s")
        if not t0 < t1:
            raise ParameterError(f"{where}: t_start must be < t_end, got t_start = {t0:g}, t_end = {t1:g} s")
        hdot = as_vector(seg.hdot, 3, f"{where}.hdot", " N m")
        check_request(hdot.tolist(), man.array.h_ref)
        same = hdot is seg.hdot and t0 == seg.t_start and t1 == seg.t_end
        segments.append(seg if same else Segment(t0, t1, hdot))
    if all(new is old for new, old in zip(segments, man.segments)):
        return man
    return dataclasses.replace(man, segments=tuple(segments))


def resolve_request(hdot: Any, t_end: float) -> Request:
    """The request ``hdot`` of a run ending at ``t_end`` (s), checked as the module describes.

    Raises:
        SignatureError: A callable that cannot be called as ``hdot(t)``.
        TorqueRequestError: A callable that raises at ``t = 0``.
        ShapeError, InputTypeError, NonFiniteError: A request (or a callable's value at ``t = 0``,
            or a maneuver segment's) that is not a finite real vector of shape (3,).
        ParameterError: A maneuver segment whose times are not finite numbers with ``t_start < t_end``.
        MagnitudeError: A maneuver segment's request beyond the physical range.
    """
    if isinstance(hdot, Maneuver):
        man = _checked_segments(hdot)
        edges = {s.t_start for s in man.segments} | {s.t_end for s in man.segments}
        breaks = sorted(p for p in edges if 0.0 < p < t_end)
        if t_end <= man.t_end:
            return Request(man.hdot, breaks, man.hdot(0.0))
        # Run past the maneuver's end: Maneuver.hdot(man.t_end) is the last segment's request (its
        # final sample), but here man.t_end is inside the run, where the request is zero.
        zero, end = np.zeros(3), man.t_end
        return Request(lambda t: zero if t == end else man.hdot(t), breaks, man.hdot(0.0))
    if callable(hdot):
        return _callable_request(hdot)
    const = as_vector(hdot, 3, "hdot", " N m")
    return Request(lambda t: const, [], const)
