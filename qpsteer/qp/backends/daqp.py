"""DAQP called directly: an exact dual active-set solver, about 8 us per solve at n = 4.

qpsolvers' per-call problem checks and conversions cost more than DAQP's own solve at this size,
so ``solver="daqp"`` calls :func:`daqp.solve` itself (``"qpsolvers:daqp"`` goes through qpsolvers).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.qp.backends.base import Backend, BackendResult, check_settings, check_values

__all__ = ["DAQP_STATUS", "ITER_LIMIT", "DAQPBackend", "valid_settings"]

#: DAQP's exit flags.
DAQP_STATUS = {
    1: "solved",
    2: "soft-optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "initial point overdetermined",
}

#: Arguments of :func:`daqp.solve` that are the problem, not settings.
_PROBLEM_ARGS = {"H", "f", "A", "bupper", "blower", "sense", "primal_start", "dual_start"}


def valid_settings() -> list[str]:
    """The keyword settings of :func:`daqp.solve` (``iter_limit``, ``primal_tol``, ...)."""
    import daqp

    return sorted(p for p in inspect.signature(daqp.solve).parameters if p not in _PROBLEM_ARGS)


#: DAQP's iteration limit for every solve (a box QP of n gimbals takes at most a few times n).
ITER_LIMIT = 1000


class DAQPBackend(Backend):
    """DAQP, direct (``solver="daqp"``), started cold.

    DAQP's ``primal_start`` saves about one iteration (1 instead of 2 on the x_axis maneuver) but
    costs more than that iteration at n = 4 (about 4 us per solve), so :meth:`solve` ignores ``x0``.

    Args:
        settings: Keyword settings of :func:`daqp.solve` (e.g. ``iter_limit=1``).
        budget: The step budget, s: DAQP's ``time_limit`` (unless set); None for none. Every solve
            is bounded by ``iter_limit =`` :data:`ITER_LIMIT` (unless set).

    Raises:
        UnknownKeywordError: A setting :func:`daqp.solve` does not take (the message lists them).
        ParameterError: A setting value out of range (:func:`~qpsteer.qp.backends.base.check_values`).
    """

    name = "daqp"
    exact = True

    def __init__(self, settings: Mapping[str, Any] | None = None, budget: float | None = None) -> None:
        settings = dict(settings or {})
        check_settings(self.name, settings, valid_settings())
        check_values(self.name, settings)
        timed = {} if budget is None else {"time_limit": float(budget)}
        limits = {"iter_limit": ITER_LIMIT, **timed}
        self.settings = {**limits, **settings}
        self._bind()

    def _bind(self) -> None:
        import daqp

        self._daqp = daqp.solve
        self._n = -1
        self._A0 = np.zeros((0, 0))
        self._sense = np.zeros(0, dtype=np.intc)

    def _solve(
        self, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, x0: FloatArray | None = None
    ) -> BackendResult:
        """See :meth:`Backend._solve`; ``x0`` is not used (see the class docstring)."""
        n = q.shape[0]
        if n != self._n:
            self._A0, self._sense, self._n = np.zeros((0, n)), np.zeros(n, dtype=np.intc), n
        x, _, flag, info = self._daqp(P, q, self._A0, ub, lb, self._sense, **self.settings)
        status = DAQP_STATUS[flag] if flag in DAQP_STATUS else f"exitflag {flag}"
        return BackendResult(x, status, int(info.get("iterations", 0)), flag > 0)
