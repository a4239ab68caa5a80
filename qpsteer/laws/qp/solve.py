"""The backend side of a QP law's step: one call, its checks, the cold retry, the refinement.

:class:`BackendSolving` is the part of :class:`~qpsteer.laws.QPSteering` that talks to the solver
on the normalised QP (:mod:`qpsteer.qp.scaling`): the call bounded by the law's ``step_budget``
(:data:`DEFAULT_STEP_BUDGET`, 10 ms unless ``QPSTEER_STEP_BUDGET`` says otherwise),
the answer checked (a real vector of the right length, finite, in the box), verified by the KKT
conditions (:func:`qpsteer.qp.verify.kkt_ok`) or refined by the exact active set, and a failed
warm-started call retried cold before the law falls back. See :mod:`qpsteer.laws.qp`.
"""

from __future__ import annotations

import math
import os
import time
import warnings
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.errors import UnknownKeywordError
from qpsteer.qp.active_set import refine_unit_box
from qpsteer.qp.backends import Backend, BackendResult, make_backend
from qpsteer.qp.scaling import ScaledQP, to_scaled
from qpsteer.qp.tolerances import BOX_SLACK
from qpsteer.qp.verify import as_solution, kkt_ok

__all__ = [
    "DEFAULT_STEP_BUDGET",
    "FLIGHT_STEP_BUDGET",
    "STEP_BUDGET_ENV",
    "BackendSolving",
    "make_law_backend",
    "step_budget_from_environment",
]

#: The step budget of a flight loop, s: 10 ms, the control interval of the shipped problems. Over the
#: fuzz states of ``benchmarks/bench_worst_step.py`` the worst step is 0.2-0.3 ms with daqp and
#: quadprog and up to 6-10 ms with OSQP, proxqp and Clarabel (2-core CI machine).
FLIGHT_STEP_BUDGET = 0.01
#: The environment variable that sets :data:`DEFAULT_STEP_BUDGET`: seconds, or ``none``.
STEP_BUDGET_ENV = "QPSTEER_STEP_BUDGET"


def step_budget_from_environment(value: str | None = None) -> float | None:
    """The default ``step_budget``: ``QPSTEER_STEP_BUDGET`` (seconds, or ``none``), else 10 ms.

    ``none`` (or ``off``) means no time limit: every solve is bounded by its iteration limit only, so
    a law's rates do not depend on the machine's load (what a test suite or a reproducible study
    wants). A value that is neither a positive number nor ``none`` warns and gives the 10 ms of
    :data:`FLIGHT_STEP_BUDGET`.

    Args:
        value: The variable's text; default: read it from the environment.
    """
    text = (os.environ.get(STEP_BUDGET_ENV, "") if value is None else value).strip().lower()
    if not text:
        return FLIGHT_STEP_BUDGET
    if text in ("none", "off"):
        return None
    try:
        seconds = float(text)
    except ValueError:
        seconds = math.nan
    if math.isfinite(seconds) and seconds > 0.0:
        return seconds
    warnings.warn(
        f"{STEP_BUDGET_ENV}={text!r} is neither a positive number of seconds nor 'none': "
        f"using {FLIGHT_STEP_BUDGET} s",
        RuntimeWarning,
        stacklevel=2,
    )
    return FLIGHT_STEP_BUDGET


#: The ``step_budget`` of a QP law that is not given one, s (None: no time limit): each backend
#: call's time limit, where the solver has one. :data:`FLIGHT_STEP_BUDGET` (10 ms) unless
#: ``QPSTEER_STEP_BUDGET`` says otherwise (:func:`step_budget_from_environment`; qpsteer's test
#: suite sets ``none``).
DEFAULT_STEP_BUDGET: float | None = step_budget_from_environment()


class BackendSolving:
    """Mixin of :class:`~qpsteer.laws.QPSteering`: the backend call, checks and refinement."""

    _backend: Backend
    _prev: list[float] | None
    _warm_n: int
    _unit: FloatArray
    _minus: FloatArray
    step_budget: float | None
    refine: bool
    #: The clock of the cold-retry decision (s): a test replaces it to make that decision
    #: deterministic. The backends' own time limits use their own clocks.
    clock = staticmethod(time.perf_counter)

    def _solve(
        self, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, x0: FloatArray | None = None
    ) -> BackendResult:
        """One backend call on the normalised QP (``x0``: a warm start in its variables, or None)."""
        backend = self._backend  # its unchecked call: the normalised QP is checked by construction
        return backend._solve(P, q, lb, ub, x0) if x0 is not None else backend._solve(P, q, lb, ub)

    def _solve_scaled(
        self, sq: ScaledQP, closed: list[float] | None
    ) -> tuple[list[float], str, int, bool, dict[str, Any]]:
        """Solve the normalised QP: backend (warm, then cold if that fails), verify, refine.

        ``closed``: the closed-form rates (n floats), or None; the bounds they violate are the
        refinement's first working set. Returns ``(y, status, iterations, ok, extras)``; ``ok`` False
        means the fallback is due.
        """
        yl, status, iters, ok = self._call_backend(sq)
        if not ok:
            return yl, status, iters, ok, {"refine_iterations": 0}
        y, status, ok, extras = self._verify(sq, yl, status, closed)
        return y, status, iters, ok, extras

    def _call_backend(self, sq: ScaledQP) -> tuple[list[float], str, int, bool]:
        """The backend's answer: warm-started where it can be, retried cold once if that fails.

        The cold retry runs if the warm call left half the ``step_budget`` (by :attr:`clock`), or
        always without a budget.
        """
        f = len(sq.free)
        ones = self._unit if self._unit.shape[0] == f else self._ones(f)
        backend = self._backend
        x0 = np.array(to_scaled(sq, self._prev)) if backend.warm and self._prev is not None else None
        warm = x0 is not None or (backend.persistent and self._warm_n == f)
        t0 = self.clock()
        yl, status, iters, ok = self._attempt(sq, ones, x0)
        if not ok and warm:  # a warm start that hurts is dropped: retry cold before falling back
            self._backend.reset()
            budget = self.step_budget
            if budget is None or self.clock() - t0 < 0.5 * budget:
                first = status
                yl, status, iters, ok = self._attempt(sq, ones, None)
                status = f"{status} (cold retry after: {first})"
            else:  # the warm call used up half the budget: no time for another
                status = f"{status} (no time left for a cold retry)"
        self._warm_n = f if ok else -1
        return yl, status, iters, ok

    def _verify(
        self, sq: ScaledQP, yl: list[float], status: str, closed: list[float] | None
    ) -> tuple[list[float], str, bool, dict[str, Any]]:
        """The backend's answer checked by the KKT conditions, or refined by the exact active set."""
        Pl, ql = sq.Pl, sq.ql
        if not self.refine and kkt_ok(Pl, ql, yl):
            return yl, status, True, {"refine_iterations": 0}
        lb, ub, x = sq.lb, sq.ub, closed
        active = (
            None if x is None else [1.0 if x[i] > ub[i] else (-1.0 if x[i] < lb[i] else 0.0) for i in sq.free]
        )
        y, its, converged = refine_unit_box(Pl, ql, yl, active)
        extras = {"refine_iterations": its, "refine_converged": converged}
        if not self.refine:
            status = f"{status} (refined: KKT check failed)"
        if not converged and not kkt_ok(Pl, ql, y):
            return yl, f"{status} (not optimal)", False, extras
        return y, status, True, extras

    def _attempt(
        self, sq: ScaledQP, ones: FloatArray, x0: FloatArray | None
    ) -> tuple[list[float], str, int, bool]:
        """One backend call; its answer as f floats in [-1, 1], or ``ok`` False with the reason."""
        f = len(sq.free)
        try:
            lo = self._minus
            args = (sq.P, sq.q, lo, ones) if x0 is None else (sq.P, sq.q, lo, ones, x0)
            x_raw, status, iters, ok = self._solve(*args)
        except Exception as exc:  # any solver error takes the fallback path
            return [], f"error: {type(exc).__name__}: {exc}", 0, False
        if not ok:
            return [], status, iters, False
        y = as_solution(x_raw, f)
        if y is None:
            return [], f"{status} (not a real vector of {f} rates)", iters, False
        inside = 1.0 - max(map(abs, y))
        if not math.isfinite(sum(y)):  # (max() would skip a NaN)
            return [], f"{status} (non-finite rates)", iters, False
        if inside >= 0.0:
            return y, status, iters, True
        if inside < -BOX_SLACK:  # clipped onto the box; the KKT check decides whether it is the optimum
            status = f"{status} (left the box by {-inside:.3g} of its half-width)"
        return [min(max(v, -1.0), 1.0) for v in y], status, iters, True

    def _ones(self, f: int) -> FloatArray:
        if self._unit.shape[0] != f:
            self._unit, self._minus = np.ones(f), -np.ones(f)
        return self._unit


def make_law_backend(solver: str, settings: dict[str, Any], budget: float | None) -> Backend:
    """The QP law's backend; an unknown setting's error also lists the law's own keywords."""
    try:
        return make_backend(solver, settings, budget=budget)
    except UnknownKeywordError as exc:
        raise UnknownKeywordError(
            f"{exc}; law parameters: dt, bounds, locked, hold, refine, step_budget, gimbal_weights"
        ) from None
