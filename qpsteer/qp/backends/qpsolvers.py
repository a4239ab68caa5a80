"""Any qpsolvers backend, through :func:`qpsolvers.solve_problem` (``"proxqp"``, ``"qpsolvers:osqp"``, ...).

Each call builds a :class:`qpsolvers.Problem` (in CSC form for the sparse backends) and solves it
from scratch, warm-started from the previous rates where the backend takes ``initvals``. The table
:data:`PROFILES` holds what qpsteer knows of a backend: its default settings and why, whether it
warm-starts, whether it is an exact active-set method, and how to list its setting names. A
backend qpsolvers offers that has no row runs with qpsolvers' defaults and accepts any setting.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.qp.backends import daqp as _daqp
from qpsteer.qp.backends import osqp as _osqp
from qpsteer.qp.backends import quadprog as _quadprog
from qpsteer.qp.backends.base import Backend, BackendResult, check_settings, check_values

__all__ = ["PROFILES", "Profile", "QpsolversBackend"]


def _attributes(make: Callable[[], Any], extra: tuple[str, ...] = ()) -> list[str]:
    return sorted([a for a in dir(make()) if not a.startswith("_")] + list(extra))


def _proxqp_settings() -> list[str]:
    import proxsuite

    return _attributes(lambda: proxsuite.proxqp.dense.QP(1, 0, 0, True).settings, ("backend",))


def _piqp_settings() -> list[str]:
    import piqp

    return _attributes(lambda: piqp.DenseSolver().settings, ("backend",))


def _clarabel_settings() -> list[str]:
    import clarabel

    return _attributes(clarabel.DefaultSettings)


def _highs_settings() -> list[str]:
    import highspy

    return _attributes(highspy.HighsOptions)


@dataclass(frozen=True)
class Profile:
    """What qpsteer knows of one qpsolvers backend.

    Attributes:
        defaults: Settings merged under the caller's.
        warm: The backend uses ``initvals`` (qpsolvers warns when one that cannot is given them).
        exact: An exact active-set method (not refined by default).
        settings: Lists the backend's setting names, or None when they cannot be listed.
        iterations: The iteration limit that bounds every solve (whatever the step budget).
        time_limit: The name of the solver's time-limit setting (s), set to the step budget; None
            when the solver has none.
    """

    defaults: dict[str, Any] = field(default_factory=dict)
    warm: bool = False
    exact: bool = False
    settings: Callable[[], list[str]] | None = None
    iterations: dict[str, Any] = field(default_factory=dict)
    time_limit: str | None = None

    def limits(self, budget: float | None) -> dict[str, Any]:
        """The settings that bound one solve: the iteration limit, and the time limit ``budget`` (s)."""
        timed = {} if budget is None or self.time_limit is None else {self.time_limit: float(budget)}
        return {**self.iterations, **timed}


#: One row per backend qpsteer has tuned. qpsolvers' OSQP gets the persistent workspace's
#: tolerances (its own default eps 1e-3 is far too loose); proxqp's qpsolvers default
#: ``eps_abs = 1e-5`` leaves the box by 5e-6 rad/s, so it is tightened; HiGHS prints a banner
#: unless told not to. Every solve is bounded by an iteration limit; OSQP, DAQP, Clarabel and HiGHS
#: also take the step budget as a time limit, proxqp and PIQP have none (their solves at n = 4 take
#: 10-30 iterations).
PROFILES: dict[str, Profile] = {
    "osqp": Profile(
        {
            **{k: v for k, v in _osqp.OSQP_DEFAULTS.items() if k not in ("warm_starting", "verbose")},
            "raise_error": False,  # osqp warns on every solve() that does not say
        },
        warm=True,
        settings=_osqp.valid_settings,
        time_limit="time_limit",
    ),
    "daqp": Profile(
        warm=True,
        exact=True,
        settings=_daqp.valid_settings,
        iterations={"iter_limit": 1000},
        time_limit="time_limit",
    ),
    "quadprog": Profile(exact=True, settings=_quadprog.valid_settings),
    "proxqp": Profile(
        {"eps_abs": 1e-9, "eps_rel": 0.0},
        warm=True,
        settings=_proxqp_settings,
        iterations={"max_iter": 1000},
    ),
    "piqp": Profile(warm=True, settings=_piqp_settings, iterations={"max_iter": 250}),
    "clarabel": Profile(settings=_clarabel_settings, iterations={"max_iter": 200}, time_limit="time_limit"),
    "highs": Profile(
        {"output_flag": False},
        settings=_highs_settings,
        iterations={"qp_iteration_limit": 1000},
        time_limit="time_limit",
    ),
}

_HIGHS_LOCK = threading.Lock()
_HIGHS_QUIET: list[bool] = []


def silence_highs_banner() -> None:
    """Construct one ``highspy.Highs`` with the C-level stdout (fd 1) sent to the null device.

    HiGHS prints its banner from C++ (not through Python's ``sys.stdout``, so
    ``output_flag=False``, set after construction, cannot stop it) when the first ``Highs`` object
    of the process is built; later ones print nothing. Done once per process, under a lock; the
    few microseconds of redirection also hide what other threads write to fd 1 at that moment.
    """
    with _HIGHS_LOCK:
        if _HIGHS_QUIET:
            return
        import highspy

        sys.stdout.flush()
        saved = os.dup(1)
        try:
            with open(os.devnull, "w") as null:
                os.dup2(null.fileno(), 1)
                try:
                    highspy.Highs()
                finally:
                    os.dup2(saved, 1)
        finally:
            os.close(saved)
        _HIGHS_QUIET.append(True)


_UNPROFILED = Profile()


def _solution_info(sol: Any) -> tuple[str, int]:
    """The backend's own status string and iteration count from a qpsolvers Solution, if it has them."""
    extras = getattr(sol, "extras", None) or {}
    info = extras.get("info")
    status = getattr(info, "status", None) if info is not None else extras.get("status")
    iters: Any = getattr(info, "iter", 0) if info is not None else extras.get("iterations", 0)
    try:
        n_iter = int(np.ravel(iters)[0]) if np.size(iters) else 0
    except (TypeError, ValueError):
        n_iter = 0
    if status is None:
        text = "solved" if sol.found else "failed"
    else:
        text = str(status).rsplit(".", 1)[-1]
    return text, n_iter


class QpsolversBackend(Backend):
    """A qpsolvers backend (``solver="proxqp"``, ``"qpsolvers:daqp"``, ...).

    Args:
        backend: The qpsolvers solver name (one of :data:`qpsolvers.available_solvers`).
        settings: The backend's settings, over its :data:`PROFILES` defaults.
        name: The ``solver=`` name it serves (default ``backend``).
        budget: The step budget, s: the profile's time limit (settings override it); None for none.
            The profile's iteration limit applies either way.

    Raises:
        UnknownKeywordError: A setting the backend does not take (when its names can be listed).
        ParameterError: A setting value out of range (:func:`~qpsteer.qp.backends.base.check_values`).
    """

    def __init__(
        self,
        backend: str,
        settings: Mapping[str, Any] | None = None,
        name: str | None = None,
        budget: float | None = None,
    ) -> None:
        self.backend = backend
        self.name = backend if name is None else name
        profile = PROFILES.get(backend, _UNPROFILED)
        settings = dict(settings or {})
        if settings and profile.settings is not None:
            try:
                valid: list[str] | None = profile.settings()
            except (ImportError, AttributeError, TypeError, ValueError):  # pragma: no cover - odd installs
                valid = None
            check_settings(self.name, settings, valid)
        check_values(self.name, settings)
        limits = profile.limits(budget)
        self.settings = {**profile.defaults, **limits, **settings}
        self.exact = profile.exact
        self.warm = profile.warm
        self._bind()

    def _bind(self) -> None:
        import qpsolvers
        import qpsolvers.solvers
        from scipy import sparse

        self._sparse = self.backend not in qpsolvers.solvers.dense_solvers
        self._csc = sparse.csc_matrix
        self._qpsolvers = qpsolvers
        if self.backend == "highs" and not self.settings.get("verbose", False):
            silence_highs_banner()

    def _solve(
        self, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, x0: FloatArray | None = None
    ) -> BackendResult:
        """See :meth:`Backend._solve`; qpsolvers' and the solvers' errors are reported as a failed result."""
        qps = self._qpsolvers
        prob = qps.Problem(self._csc(P) if self._sparse else P, q, lb=lb, ub=ub)
        init = x0 if self.warm else None
        try:
            sol = qps.solve_problem(prob, solver=self.backend, initvals=init, **self.settings)
        except Exception as exc:  # qpsolvers' QPError, and what a solver raises past it (OSQPException)
            return BackendResult(None, f"error: {type(exc).__name__}: {exc}", 0, False)
        status, iters = _solution_info(sol)
        return BackendResult(sol.x if sol.found else None, status, iters, bool(sol.found))
