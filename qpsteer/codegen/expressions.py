r"""The registry of a steering law's CasADi expression: the one step function every generator emits.

A closed-form law is generated from a CasADi :class:`casadi.Function` with the fixed signature

    ``step(theta[n], hdot[3], t[1]) -> (theta_dot[n], particular[n], null[n], m, k, torque_error[3],
    singular, lam)``

(every output a dense column; ``m`` the physical ``sqrt(det(J J^T))``, ``k`` the normalised weighting
factor, ``singular`` 1.0 or 0.0, ``lam`` the null-motion gain: the fields of
:class:`qpsteer.laws.Step`). The function must equal the Python law's :meth:`rates` to round-off.

Builders register per law class with :func:`register_expression`; :func:`law_function` finds the
builder of a law instance (its parameters read from the instance) and builds the function for an array.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from qpsteer.array import CMGArray
from qpsteer.errors import ParameterError
from qpsteer.laws.protocol import SteeringLaw

__all__ = ["OUTPUTS", "Builder", "law_function", "register_expression", "registered"]

#: The outputs of every step function, in order (the names of :class:`qpsteer.laws.Step`).
OUTPUTS = ("theta_dot", "particular", "null", "m", "k", "torque_error", "singular", "lam")

#: A builder: ``(law, array) -> casadi.Function`` with inputs ``theta, hdot, t`` and :data:`OUTPUTS`
#: (optionally a 9th output ``fallback``, 1.0 where the law fell back, which the C passes to
#: ``info->fallback``).
Builder = Callable[[Any, CMGArray], Any]

_BUILDERS: list[tuple[Callable[[SteeringLaw], bool], Builder]] = []


def register_expression(applies: Callable[[SteeringLaw], bool]) -> Callable[[Builder], Builder]:
    """Register a builder for the laws ``applies(law)`` accepts (decorator; later registrations win)."""

    def decorate(builder: Builder) -> Builder:
        _BUILDERS.insert(0, (applies, builder))
        return builder

    return decorate


def registered(law: SteeringLaw) -> bool:
    """True when some builder accepts ``law``."""
    _load_builders()
    return any(applies(law) for applies, _ in _BUILDERS)


def law_function(law: SteeringLaw, array: CMGArray) -> Any:
    """The CasADi step function of ``law`` on ``array``.

    Raises:
        ParameterError: No builder accepts the law (it has no closed form to generate).
    """
    _load_builders()
    for applies, builder in _BUILDERS:
        if applies(law):
            return builder(law, array)
    raise ParameterError(
        f"no C generator for law {law.name!r} ({type(law).__name__}): it has no closed form here"
    )


def _load_builders() -> None:
    """Import the modules that register builders (their import registers them)."""
    import importlib

    for module in _BUILDER_MODULES:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:  # a builder module not written yet
            if exc.name != module:
                raise


#: The modules whose import registers builders.
_BUILDER_MODULES = ("qpsteer.codegen.paper_expressions", "qpsteer.codegen.canon_expressions")
