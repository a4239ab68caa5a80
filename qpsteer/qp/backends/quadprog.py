"""quadprog called directly: the Goldfarb-Idnani dual active-set method, exact.

``solver="quadprog"`` calls :func:`quadprog.solve_qp` with the box as ``C^T x >= b``
(``C = [I, -I]``, ``b = [lb, -ub]``); ``"qpsolvers:quadprog"`` goes through qpsolvers.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.qp.backends.base import Backend, BackendResult, check_settings

__all__ = ["QuadprogBackend", "valid_settings"]


def valid_settings() -> list[str]:
    """The setting names: none (quadprog takes no settings)."""
    return []


class QuadprogBackend(Backend):
    """quadprog, direct (``solver="quadprog"``).

    Quadprog has neither an iteration nor a time limit: a dual active-set method, finite on a
    strictly convex QP (a few iterations at n = 4; the worst step over the fuzz states of
    ``benchmarks/bench_worst_step.py`` is below 0.3 ms).

    Args:
        settings: None or empty (quadprog has no settings).
        budget: Unused (see above).

    Raises:
        UnknownKeywordError: Any setting.
    """

    name = "quadprog"
    exact = True

    def __init__(self, settings: Mapping[str, Any] | None = None, budget: float | None = None) -> None:
        settings = dict(settings or {})
        check_settings(self.name, settings, valid_settings())
        self.settings = settings
        self._bind()

    def _bind(self) -> None:
        import quadprog

        self._quadprog = quadprog.solve_qp
        self._n = -1
        self._C = np.zeros((0, 0))

    def _solve(
        self, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, x0: FloatArray | None = None
    ) -> BackendResult:
        """See :meth:`Backend._solve`; ``x0`` is not used (quadprog starts from the unconstrained optimum)."""
        n = q.shape[0]
        if n != self._n:
            self._C, self._n = np.hstack((np.eye(n), -np.eye(n))), n
        try:
            out = self._quadprog(P, -q, self._C, np.concatenate((lb, -ub)), 0)
        except ValueError as exc:  # "constraints are inconsistent", "matrix G is not positive definite"
            return BackendResult(None, f"failed: {exc}", 0, False)
        return BackendResult(out[0], "solved", int(out[3][0]), True)
