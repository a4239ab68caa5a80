"""Exceptions raised by qpsteer.

Every error is a :class:`QpsteerError` and also an instance of the matching built-in exception, so
``except ValueError`` (or ``RuntimeError``, ``ImportError``, ``TypeError``) in user code still works,
as in python-control.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "CodegenUnavailableError",
    "CompileError",
    "ExtendedJacobianSingularError",
    "GeometryError",
    "InfeasibleError",
    "InfeasibleProblemError",
    "InputTypeError",
    "LockedGimbalError",
    "MagnitudeError",
    "MethodError",
    "NonFiniteError",
    "OptionalDependencyError",
    "OutputLockedError",
    "ParameterError",
    "ProblemFileError",
    "QpsteerError",
    "ShapeError",
    "SignatureError",
    "SolverError",
    "SolverUnavailableError",
    "StepError",
    "SweepIncompleteError",
    "SweepLockedError",
    "SweepMismatchError",
    "TorqueRequestError",
    "UnknownKeywordError",
    "UnknownNameError",
    "did_you_mean",
]


def did_you_mean(name: object, valid: Iterable[str]) -> str:
    """``" (did you mean 'sr+null'?)"`` for the valid names closest to ``name``, or ``""`` if none is close.

    For the messages of :class:`UnknownNameError` and :class:`UnknownKeywordError`: a misspelled law,
    parameter or key gets the likely name (``difflib``'s closeness, case ignored).
    """
    import difflib

    names = list(valid)
    if not isinstance(name, str) or not names:
        return ""
    lowered = {n.lower(): n for n in names}
    close = difflib.get_close_matches(name.lower(), list(lowered), n=2, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(lowered[c]) for c in close) + "?)"


class QpsteerError(Exception):
    """Base class of every error qpsteer raises on purpose."""


class ShapeError(QpsteerError, ValueError):
    """An array argument has the wrong shape; the message says which shape was expected."""


class NonFiniteError(QpsteerError, ValueError):
    """An input contains NaN or infinity (gimbal angles, torque request, limits)."""


class GeometryError(QpsteerError, ValueError):
    """A CMG array definition is invalid: non-unit or non-orthogonal axes, ``h0 <= 0``, too few CMGs."""


class LockedGimbalError(GeometryError):
    """``with_locked`` got bad gimbal indices (duplicate, out of range) or left fewer than 3 free."""


class ParameterError(QpsteerError, ValueError):
    """A steering-law, simulation or solver parameter is out of its valid range."""


class UnknownKeywordError(QpsteerError, TypeError):
    """A keyword argument is not one the function accepts (a misspelled parameter name)."""


class UnknownNameError(QpsteerError, ValueError):
    """An unknown law, solver, method or maneuver name; the message lists the valid names."""


class SolverUnavailableError(QpsteerError, ImportError):
    """A known QP solver whose Python package is not installed; the message lists installed ones."""


class OptionalDependencyError(QpsteerError, ImportError):
    """An optional package a call needs (pandas for ``to_pandas``) is missing; the message names it."""


class MethodError(QpsteerError, ValueError):
    """A simulation method that cannot run the given law (a stateful law under ``"continuous"``)."""


class InfeasibleError(QpsteerError, ValueError):
    """The constraints admit no solution (for instance a lower rate bound above the upper bound)."""


class ProblemFileError(QpsteerError, ValueError):
    """A problem (maneuver) TOML file is malformed; the message names the file and the key."""


class SolverError(QpsteerError, RuntimeError):
    """A numerical solver failed. ``status`` carries the solver's own status string."""

    def __init__(self, message: str, status: str = "", result: object | None = None) -> None:
        super().__init__(message)
        self.status = status
        #: Whatever the solver had when it stopped (for instance the best IPOPT iterate), or None.
        self.result = result


class ExtendedJacobianSingularError(SolverError):
    """The extended Jacobian ``[J; Dc]`` became singular, so the extended-Jacobian law has no solution."""


class InfeasibleProblemError(SolverError, InfeasibleError):
    """An optimisation problem has no feasible point; ``status`` and ``result`` as for SolverError.

    Raised by the offline IKP for a momentum path outside the envelope (``status`` =
    ``"Outside_Envelope"``, no solve) or when IPOPT reports infeasibility (for instance
    ``"Infeasible_Problem_Detected"`` for a rate limit too small for the path; ``result`` holds the
    best iterate).
    """


class InputTypeError(ShapeError, TypeError):
    """An argument of the wrong type: strings, bools, complex, dates or objects, or not a CMGArray.

    Also a figure job that cannot be pickled for a worker process (:mod:`qpsteer.plots.parallel`),
    and a sweep law group's parameter that is no JSON value (:class:`qpsteer.sweep.cases.LawGroup`).
    """


class MagnitudeError(QpsteerError, ValueError):
    """A value is finite but beyond the documented physical range (a torque request, a rotor momentum)."""


class SignatureError(QpsteerError, TypeError):
    """A callable argument cannot be called as documented (a torque request that does not take ``t``).

    Also a figure function that cannot be sent to a worker process (:mod:`qpsteer.plots.parallel`:
    a lambda, or a function defined inside another).
    """


class TorqueRequestError(QpsteerError, RuntimeError):
    """A torque-request callable raised when the simulator called it; ``__cause__`` is its exception."""


class SweepMismatchError(QpsteerError, ValueError):
    """A sweep's output directory holds the results of a different sweep spec (not resumed, not mixed)."""


class OutputLockedError(QpsteerError, RuntimeError):
    """Another writer holds the output directory's lock: a second one is refused (:mod:`qpsteer._outlock`)."""


class SweepLockedError(OutputLockedError):
    """Another sweep is writing to the same output directory (a second writer is refused)."""


class StepError(QpsteerError, TypeError):
    """A steering law (a user-written one) returned no valid Step; the message names the law and field.

    Not a :class:`~qpsteer.laws.Step`, a field of the wrong length or type, or a NaN or inf value.
    """


class SweepIncompleteError(QpsteerError, RuntimeError):
    """A sweep's table does not hold exactly its spec's cases (missing or extra ones): not written."""


class CompileError(QpsteerError, RuntimeError):
    """No C compiler was found, or it failed on generated code; the message carries its output."""


class CodegenUnavailableError(QpsteerError, NotImplementedError):
    """A law that qpsteer cannot (yet) generate as C in this install; the message says which can."""
