"""OSQP with one persistent workspace: set up once, then ``update`` and a warm-started solve per step.

The workspace is set up on the first solve with a fixed dense upper-triangular CSC pattern for
:math:`P` and :math:`A = I` (the box), so every later step is ``update(Px=, q=, l=, u=)`` and
``solve`` with OSQP's warm start; qpsolvers' one-shot OSQP call builds a new workspace every time
(about 10x the cost at n = 4).

Each step calls the 1.x binding object ``OSQP._solver`` directly (``update_data_mat``,
``update_data_vec``, ``solve``): ``OSQP.update()`` looks up ``OSQP_INFTY`` and refreshes a
derivative cache on every call, and ``OSQP.solve()`` copies its info struct into a
``SimpleNamespace`` (some 30 fields); at n = 4 each costs more than the ADMM iterations (together
about 40 of 50 us per step). Without that attribute (another osqp major version) the public
``update()`` and ``solve()`` are used.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.qp.backends.base import Backend, BackendResult, check_settings, check_values

__all__ = ["OSQP_DEFAULTS", "OSQPBackend", "valid_settings"]

#: Index arrays (the CSC pattern of P).
IntArray = np.ndarray[Any, np.dtype[np.intp]]

#: Settings of the persistent OSQP workspace. eps 1e-8 makes OSQP's active set right on nearly every
#: step, so the exact refinement ends after one solve. ``check_dualgap`` is off: OSQP 1.x's
#: duality-gap test doubles the iterations at this eps (median 50 instead of 25 on the x_axis
#: maneuver) and the refinement checks optimality exactly anyway. OSQP's own polishing is off: the
#: refinement supersedes it, and it prints to the C stdout even with ``verbose=False``.
OSQP_DEFAULTS: dict[str, Any] = {
    "eps_abs": 1e-8,
    "eps_rel": 1e-8,
    "check_dualgap": False,
    "max_iter": 10000,
    "polishing": False,
    "warm_starting": True,
    "verbose": False,
}

#: The attribute of :class:`osqp.OSQP` holding the 1.x C binding object.
_BINDING = "_solver"


def valid_settings() -> list[str]:
    """The OSQP setting names (from the installed osqp's settings struct)."""
    import osqp

    names = [k for k in osqp.OSQP().ext.OSQPSettings.__dict__ if not k.startswith("_")]
    return sorted({*names, "rho", "solver_type", "cg_preconditioner"})


def upper_triangle(n: int) -> tuple[tuple[IntArray, IntArray], IntArray]:
    """The CSC pattern of a dense upper-triangular n x n matrix: ``((rows, cols), indptr)``.

    Column j holds rows 0..j, so ``P[rows, cols]`` are the values OSQP's ``Px`` takes, in order.
    """
    cols = [j for j in range(n) for _ in range(j + 1)]
    rows = [i for j in range(n) for i in range(j + 1)]
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.intp)
    return (np.array(rows, dtype=np.intp), np.array(cols, dtype=np.intp)), indptr


class OSQPBackend(Backend):
    """OSQP with a persistent workspace (``solver="osqp"``).

    Args:
        settings: OSQP settings over :data:`OSQP_DEFAULTS` (e.g. ``max_iter=1``).
        budget: The step budget, s: OSQP's ``time_limit`` (unless ``settings`` sets one); None for none.

    Raises:
        UnknownKeywordError: A setting OSQP does not have (the message lists them).
        ParameterError: A setting value OSQP would reject (:func:`~qpsteer.qp.backends.base.check_values`).
    """

    name = "osqp"
    exact = False
    persistent = True

    def __init__(self, settings: Mapping[str, Any] | None = None, budget: float | None = None) -> None:
        settings = dict(settings or {})
        check_settings(self.name, settings, valid_settings())
        check_values(self.name, settings)
        limits = {} if budget is None else {"time_limit": float(budget)}
        self.settings = {**OSQP_DEFAULTS, **limits, **settings}
        self._bind()

    def _bind(self) -> None:
        import osqp
        from scipy import sparse

        self._osqp = osqp
        self._sparse = sparse
        self._solved = osqp.SolverStatus.OSQP_SOLVED
        self._n = -1
        self._ws: Any = None
        self._core: Any = None
        self._tri: tuple[IntArray, IntArray] = (np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp))
        self._infty = np.inf

    def reset(self) -> None:
        """Drop the workspace (the next solve sets up a new one, without warm start)."""
        self._ws = None
        self._core = None

    def _setup(self, n: int, lb: FloatArray, ub: FloatArray) -> None:
        self._tri, indptr = upper_triangle(n)
        # A positive-definite placeholder with every upper-triangle entry stored (scipy would drop
        # explicit zeros of the real P); the real values come with the first update(Px=...).
        data = np.where(self._tri[0] == self._tri[1], float(n), 0.5)
        P0 = self._sparse.csc_matrix((data, self._tri[0], indptr), shape=(n, n))
        ws = self._osqp.OSQP()
        A = self._sparse.identity(n, format="csc")
        self._infty = float(ws.constant("OSQP_INFTY"))
        lo, hi = np.maximum(lb, -self._infty), np.minimum(ub, self._infty)
        ws.setup(P0, np.zeros(n), A, lo, hi, **self.settings)
        self._ws, self._n = ws, n
        self._core = getattr(ws, _BINDING, None)

    def _solve(
        self, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, x0: FloatArray | None = None
    ) -> BackendResult:
        """See :meth:`Backend._solve`; ``x0`` is not used (the workspace warm-starts itself)."""
        if self._ws is None or q.shape[0] != self._n:
            self._setup(q.shape[0], lb, ub)
        # OSQP takes +-OSQP_INFTY (1e30) for "no bound", not inf.
        inf = self._infty
        lo, hi = np.maximum(lb, -inf), np.minimum(ub, inf)
        core = self._core
        if core is None:
            ws = self._ws
            ws.update(Px=P[self._tri], q=q, l=lo, u=hi)
            res = ws.solve(raise_error=False)
            info = res.info
            return BackendResult(res.x, str(info.status), int(info.iter), info.status_val == self._solved)
        core.update_data_mat(P_x=P[self._tri], P_i=None, A_x=None, A_i=None)
        core.update_data_vec(q=q, l=lo, u=hi)
        core.solve()
        info = core.info
        return BackendResult(core.solution.x, info.status, info.iter, info.status_val == self._solved)
