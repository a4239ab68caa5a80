"""What every QP backend is: :class:`Backend`, its :class:`BackendResult`, and settings checks."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, NamedTuple

from qpsteer._validate import FloatArray
from qpsteer.errors import UnknownKeywordError

__all__ = ["Backend", "BackendResult", "check_settings"]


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
    #: The settings in use: the backend defaults updated with the caller's.
    settings: dict[str, Any]

    @abstractmethod
    def solve(
        self, P: FloatArray, q: FloatArray, lb: FloatArray, ub: FloatArray, x0: FloatArray | None = None
    ) -> BackendResult:
        r"""Solve :math:`\min \tfrac12 x^T P x + q^T x` s.t. :math:`lb \le x \le ub`.

        Args:
            P: Dense symmetric positive-definite Hessian, shape (n, n).
            q: Linear term, shape (n,).
            lb: Lower bounds, shape (n,).
            ub: Upper bounds, shape (n,).
            x0: A warm start (for instance the previous step's rates), shape (n,), or None.

        Returns:
            The :class:`BackendResult`; solver failures are reported in it, not raised.
        """

    def reset(self) -> None:  # noqa: B027 - stateless backends keep nothing
        """Forget any state kept between solves (a workspace, a warm start)."""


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
