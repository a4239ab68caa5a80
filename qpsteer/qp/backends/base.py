"""What every QP backend is: :class:`Backend`, its :class:`BackendResult`, and settings checks.

**Copies.** A backend holds references to its solver module and a workspace (C objects that
cannot be pickled). :meth:`Backend.__getstate__` keeps only the settings and plain values; the
copy (``pickle``, ``copy.deepcopy``) imports its solver again (:meth:`Backend._bind`) and builds
its workspace lazily, on its first solve, so it gives the same rates as a fresh backend.

**Settings values.** :func:`check_values` rejects values no solver accepts (a negative tolerance,
``rho = 0``, ``max_iter = 0`` or ``"ten"``) when the backend is built, with a
:class:`~qpsteer.errors.ParameterError`, instead of a solver that fails (and prints) on every step.
"""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, NamedTuple

from qpsteer._validate import FloatArray
from qpsteer.errors import ParameterError, UnknownKeywordError

__all__ = ["Backend", "BackendResult", "check_settings", "check_values"]


class BackendResult(NamedTuple):
    """One backend solve (immutable; unpacks as ``x, status, iterations, success``).

    Attributes:
        x: The solver's answer, shape (n,), or None when it has none. Not checked: it may be
            non-finite or outside the box even when ``success`` (the caller checks).
        status: The solver's own status, mapped to a short string (``"solved"``, ``"max_iter_reached"``,
            ``"iteration limit"``, ...).
        iterations: The solver's iteration count (0 when it does not report one).
        success: The solver reports an optimal solution.
    """

    x: FloatArray | None
    status: str
    iterations: int
    success: bool


class Backend(ABC):
    """A QP solver behind one interface: :meth:`solve` a dense box QP, :meth:`reset` its memory.

    A backend is created with its settings (validated then, against the solver's own names) and
    imports its solver package when created, never when its module is imported.
    """

    #: The ``solver=`` name this backend serves.
    name: str = ""
    #: An exact active-set solver (the law does not refine its answers by default).
    exact: bool = False
    #: :meth:`solve` uses its warm start ``x0`` (callers may skip building one otherwise).
    warm: bool = False
    #: The backend keeps a workspace that warm-starts itself from its last solve (OSQP).
    persistent: bool = False
    #: The settings in use: the backend defaults updated with the caller's.
    settings: dict[str, Any]

    def solve(self, P: Any, q: Any, lb: Any, ub: Any, x0: Any = None) -> BackendResult:
        r"""Solve :math:`\min \tfrac12 x^T P x + q^T x` s.t. :math:`lb \le x \le ub`, inputs checked.

        The inputs are checked as a :class:`~qpsteer.qp.BoxQP`'s (lists or arrays, real, P and q
        finite, no NaN bound), and also ``n >= 1`` and ``lb <= ub``, before the solver sees them: a
        solver's C code given a P of the wrong shape may crash the process (PIQP did). An answer
        that is not n finite numbers is reported as a failure, not as ``success``.

        Args:
            P: Symmetric positive-definite Hessian, shape (n, n).
            q: Linear term, shape (n,).
            lb: Lower bounds, shape (n,) (``-inf`` for none).
            ub: Upper bounds, shape (n,).
            x0: A warm start (for instance the previous step's rates), shape (n,), or None.

        Returns:
            The :class:`BackendResult`; solver failures are reported in it, not raised.

        Raises:
            ShapeError, InputTypeError, NonFiniteError: As :class:`~qpsteer.qp.BoxQP`; an empty
                problem or a ``x0`` of another length is a ShapeError.
            InfeasibleError: ``lb > ub`` for some variable.
        """
        import numpy as np

        from qpsteer._validate import as_vector
        from qpsteer.errors import InfeasibleError, ShapeError
        from qpsteer.qp.problem import BoxQP

        qp = BoxQP(P, q, lb, ub)
        n = qp.n
        if n < 1:
            raise ShapeError("the QP has no variables (n = 0)")
        bad = np.flatnonzero(qp.lb > qp.ub)
        if bad.size:
            i = int(bad[0])
            raise InfeasibleError(f"lb > ub at index {i}: {qp.lb[i]!r} > {qp.ub[i]!r}")
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (qp.P, qp.q, qp.lb, qp.ub)]
        if x0 is not None:
            arrays.append(as_vector(x0, n, "x0"))
        result = self._solve(*arrays)
        if result.success:
            x = None if result.x is None else np.asarray(result.x)
            if x is None or x.shape != (n,) or x.dtype.kind not in "fi" or not np.all(np.isfinite(x)):
                return BackendResult(
                    None, f"{result.status} (not {n} finite numbers)", result.iterations, False
                )
        return result

    @abstractmethod
    def _solve(
        self, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, x0: FloatArray | None = None
    ) -> BackendResult:
        r"""The solver's call on a checked problem: what :meth:`solve` runs after its checks.

        The QP laws call it directly on their normalised QP, whose shapes and values they guarantee,
        and check its answer themselves (:mod:`qpsteer.laws.qp.solve`).

        Args:
            P: Dense symmetric positive-definite Hessian, float, shape (n, n).
            q: Linear term, shape (n,).
            lb: Lower bounds, shape (n,).
            ub: Upper bounds, shape (n,).
            x0: A warm start, shape (n,), or None.

        Returns:
            The :class:`BackendResult`; solver failures are reported in it, not raised. Its ``x``
            is not checked: it may be non-finite or outside the box even when ``success``.
        """

    def reset(self) -> None:  # noqa: B027 - stateless backends keep nothing
        """Forget any state kept between solves (a workspace, a warm start)."""

    def _bind(self) -> None:  # noqa: B027 - backends without module references need nothing
        """Import the solver package and set the module references and an empty workspace."""

    def __getstate__(self) -> dict[str, Any]:
        """The picklable state: every attribute except the private ones (modules, workspaces)."""
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore the settings, then re-import the solver (:meth:`_bind`); the workspace is lazy."""
        self.__dict__.update(state)
        self._bind()


def check_settings(solver: str, settings: Mapping[str, Any], valid: list[str] | None) -> None:
    """Raise :class:`UnknownKeywordError` for settings not in ``valid`` (None: cannot be listed, accept).

    Raises:
        UnknownKeywordError: The message names the unknown settings and lists the valid ones.
    """
    if valid is None or not settings:
        return
    bad = sorted(set(settings) - set(valid))
    if bad:
        raise UnknownKeywordError(
            f"solver {solver!r} got unknown setting(s) {', '.join(bad)}; "
            f"valid: {', '.join(valid) or '(none)'}"
        )


#: Value rules by setting name: (kind, lower bound, lower bound inclusive). ``"int"`` settings are
#: integers >= the bound (not bools), ``"float"`` finite numbers, ``"bool"`` True or False.
_VALUE_RULES: dict[str, tuple[str, float, bool]] = {
    "eps_abs": ("float", 0.0, True),
    "eps_rel": ("float", 0.0, True),
    "eps_prim_inf": ("float", 0.0, True),
    "eps_dual_inf": ("float", 0.0, True),
    "eps_primal_inf": ("float", 0.0, True),
    "primal_tol": ("float", 0.0, True),
    "dual_tol": ("float", 0.0, True),
    "rho": ("float", 0.0, False),
    "sigma": ("float", 0.0, False),
    "alpha": ("float", 0.0, False),
    "delta": ("float", 0.0, False),
    "time_limit": ("float", 0.0, True),
    "max_iter": ("int", 1, True),
    "iter_limit": ("int", 1, True),
    "qp_iteration_limit": ("int", 1, True),
    "verbose": ("bool", 0, True),
    "polishing": ("bool", 0, True),
    "warm_starting": ("bool", 0, True),
    "check_dualgap": ("bool", 0, True),
    "output_flag": ("bool", 0, True),
}


def check_values(solver: str, settings: Mapping[str, Any]) -> None:
    """Raise :class:`ParameterError` for a setting value outside its valid range or of the wrong type.

    Settings without a rule in ``_VALUE_RULES`` are left to the solver. OSQP's ``alpha`` must also be
    below 2 (checked here for every solver that has an ``alpha`` relaxation parameter of that name).

    Raises:
        ParameterError: The message names the setting, the value and what is valid.
    """
    for name, value in settings.items():
        rule = _VALUE_RULES.get(name)
        if rule is not None:
            _check_value(solver, name, value, rule)


def _check_value(solver: str, name: str, value: Any, rule: tuple[str, float, bool]) -> None:
    """Raise :class:`ParameterError` if ``value`` breaks ``rule`` (see :data:`_VALUE_RULES`)."""
    kind, low, inclusive = rule
    if kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"solver {solver!r}: setting {name} must be True or False, got {value!r}")
        return
    is_number = (
        isinstance(value, numbers.Real) and not isinstance(value, bool) and type(value).__name__ != "bool_"
    )
    if kind == "int":
        is_number = is_number and math.isfinite(float(value)) and float(value).is_integer()
    if not is_number:
        what = "an integer" if kind == "int" else "a number"
        raise ParameterError(f"solver {solver!r}: setting {name} must be {what}, got {value!r}")
    v = float(value)
    osqp_alpha = name == "alpha" and solver.endswith("osqp")
    ok = math.isfinite(v) and (v >= low if inclusive else v > low) and (v < 2.0 or not osqp_alpha)
    if not ok:
        bound = f">= {low:g}" if inclusive else f"> {low:g}"
        extra = " and < 2" if osqp_alpha else ""
        raise ParameterError(
            f"solver {solver!r}: setting {name} must be finite and {bound}{extra}, got {value!r}"
        )
