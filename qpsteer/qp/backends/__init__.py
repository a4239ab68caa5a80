"""QP backends: one module per solver, one table from ``solver=`` names to backends.

======================  ==========================================================================
``"osqp"``              :class:`~qpsteer.qp.backends.osqp.OSQPBackend`: one persistent workspace
``"daqp"``              :class:`~qpsteer.qp.backends.daqp.DAQPBackend`: DAQP called directly
``"quadprog"``          :class:`~qpsteer.qp.backends.quadprog.QuadprogBackend`: quadprog directly
any other name          :class:`~qpsteer.qp.backends.qpsolvers.QpsolversBackend`: every backend in
                        :data:`qpsolvers.available_solvers` (``"proxqp"``, ``"piqp"``, ...)
``"qpsolvers:NAME"``    NAME through qpsolvers, for the backends above that also have a direct path
======================  ==========================================================================

**Which backends suit a control loop.** Every backend call is bounded by an iteration limit, and
in a law step by the law's ``step_budget`` too, as a time limit where the solver has one (see
:data:`~qpsteer.qp.backends.qpsolvers.PROFILES`; ``step_budget=None`` sets no time limit).
:data:`UNSAFE_FOR_FLIGHT` lists the backends that are not suitable for flight code and why; the
default (``"osqp"``) is not among them, and no default anywhere uses one of them.

The direct backends are registered when their package is installed (:func:`importlib.util.find_spec`,
which does not import it); the qpsolvers names are read from :data:`qpsolvers.available_solvers`
when a table is asked for. No solver package is imported by importing this package: a backend
imports its solver when it is created, and :func:`make_backend` of a direct name (the default
``"osqp"``, ``"daqp"``, ``"quadprog"``) does not import qpsolvers at all.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from importlib.util import find_spec
from typing import Any

from qpsteer.errors import SolverUnavailableError, UnknownNameError, did_you_mean
from qpsteer.qp.backends.base import Backend, BackendResult, check_settings
from qpsteer.qp.backends.daqp import DAQPBackend
from qpsteer.qp.backends.osqp import OSQP_DEFAULTS, OSQPBackend
from qpsteer.qp.backends.qpsolvers import QpsolversBackend
from qpsteer.qp.backends.quadprog import QuadprogBackend

__all__ = [
    "DIRECT",
    "UNSAFE_FOR_FLIGHT",
    "OSQP_DEFAULTS",
    "Backend",
    "BackendResult",
    "available_solvers",
    "check_settings",
    "make_backend",
    "solver_table",
]

#: The backends called without qpsolvers, by solver name, for the solver packages installed here.
DIRECT: dict[str, type[Backend]] = {}
for _backend in (OSQPBackend, DAQPBackend, QuadprogBackend):
    if find_spec(_backend.name) is not None:
        DIRECT[_backend.name] = _backend

#: A backend factory: called with the settings (and ``budget=`` the step budget), returns the backend.
Factory = Callable[..., Backend]

#: Backends not suitable for a flight control loop, with the reason. HiGHS: one call of a long
#: random campaign ended the process with a C-level floating point exception inside
#: ``highs_solve_problem`` (a signal, not a Python exception: no fallback can catch it), and without
#: a time limit it did not return on some states. The step budget now bounds it and the scaling
#: keeps denormal and huge numbers away from it, but the crash was not reproduced, so it cannot be
#: shown to be gone: use HiGHS offline only.
UNSAFE_FOR_FLIGHT: dict[str, str] = {
    "highs": "a C-level floating point exception inside HiGHS once ended the process (not reproduced); "
    "offline use only",
}


def _qpsolvers_installed() -> list[str]:
    if find_spec("qpsolvers") is None:
        return []
    import qpsolvers

    return list(qpsolvers.available_solvers)


def solver_table() -> dict[str, Factory]:
    """Every ``solver=`` name usable here and its backend factory, in :func:`available_solvers` order.

    ``"osqp"`` first (the default), then the installed qpsolvers backends and direct backends under
    their plain names (the direct path where there is one), then ``"qpsolvers:NAME"`` for the
    direct backends qpsolvers also offers.
    """
    installed = _qpsolvers_installed()
    table: dict[str, Factory] = {}
    if "osqp" in DIRECT:
        table["osqp"] = DIRECT["osqp"]
    for name in sorted({*installed, *DIRECT}):
        if name not in table:
            table[name] = DIRECT.get(name) or functools.partial(QpsolversBackend, name)
    for name in sorted(set(installed) & set(DIRECT)):
        table[f"qpsolvers:{name}"] = functools.partial(QpsolversBackend, name, name=f"qpsolvers:{name}")
    return table


def available_solvers() -> list[str]:
    """The ``solver=`` names usable here (see :func:`solver_table`).

    Every name is bounded per step by an iteration limit and the law's ``step_budget``. The names in
    :data:`UNSAFE_FOR_FLIGHT` (``"highs"``) are listed, and work, but are not suitable for a flight
    control loop: see that table for why.
    """
    return list(solver_table())


def _qpsolvers_knows(name: str) -> bool:
    """Whether qpsolvers has a wrapper for ``name`` (installed here or not)."""
    return (
        name.isidentifier()
        and find_spec("qpsolvers") is not None
        and (find_spec(f"qpsolvers.solvers.{name}_") is not None)
    )


def make_backend(
    solver: str, settings: Mapping[str, Any] | None = None, budget: float | None = None
) -> Backend:
    """A new backend for ``solver`` with ``settings`` (validated against the solver's names).

    Each solve is bounded by the backend's iteration limit and, where it has one, by its time limit
    ``budget`` (s); settings given explicitly take precedence. ``budget=None`` sets no time limit.

    Raises:
        UnknownNameError: A name that is neither installed nor a qpsolvers backend; the message
            lists the installed ones.
        SolverUnavailableError: A qpsolvers backend whose package is not installed here.
        UnknownKeywordError: A setting the solver does not take (the message lists them).
        ParameterError: A setting value out of its valid range (a negative tolerance, ``max_iter=0``).
    """
    direct: Factory | None = DIRECT.get(solver) if isinstance(solver, str) else None
    if direct is not None:  # the table's entry for a direct name, without importing qpsolvers
        return direct(settings or {}, budget=budget)
    table = solver_table()
    installed = ", ".join(table)
    if not isinstance(solver, str):
        raise UnknownNameError(f"solver must be a name, got {solver!r}; installed: {installed}")
    factory = table.get(solver)
    if factory is None:
        backend = solver.removeprefix("qpsolvers:")
        if _qpsolvers_knows(backend):
            raise SolverUnavailableError(
                f"QP solver {solver!r} is not installed (pip install 'qpsteer[{backend}]' or "
                f"'qpsolvers[{backend}]'); installed: {installed}"
            )
        hint = did_you_mean(solver, table)
        raise UnknownNameError(f"unknown QP solver {solver!r}{hint}; installed: {installed}")
    return factory(settings or {}, budget=budget)
