r"""The registry of a steering law's CasADi expression: the one step function every generator emits.

A closed-form law is generated from a CasADi :class:`casadi.Function` with the fixed signature

    ``step(theta[n], hdot[3], t[1]) -> (theta_dot[n], particular[n], null[n], m, k, torque_error[3],
    singular, lam)``

(every output a dense column; ``m`` the physical ``sqrt(det(J J^T))``, ``k`` the normalised weighting
factor, ``singular`` 1.0 or 0.0, ``lam`` the null-motion gain: the fields of
:class:`qpsteer.laws.Step`). The function must equal the Python law's :meth:`rates` to round-off.

Builders register per law class with :func:`register_expression` when their module is imported
(:mod:`qpsteer.codegen.paper_expressions`, :mod:`qpsteer.codegen.canon_expressions`);
:mod:`qpsteer.codegen.builders` imports them and finds the builder of a law instance.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from qpsteer.laws.protocol import SteeringLaw
from qpsteer.model.array import CMGArray

__all__ = [
    "OUTPUTS",
    "Builder",
    "PartsBuilder",
    "builders",
    "parts_builders",
    "register_expression",
    "register_parts",
]

#: The outputs of every step function, in order (the names of :class:`qpsteer.laws.Step`).
OUTPUTS = ("theta_dot", "particular", "null", "m", "k", "torque_error", "singular", "lam")

#: A builder: ``(law, array) -> casadi.Function`` with inputs ``theta, hdot, t`` and :data:`OUTPUTS`
#: (optionally a 9th output ``fallback``, 1.0 where the law fell back, which the C passes to
#: ``info->fallback``).
Builder = Callable[[Any, CMGArray], Any]

Applies = Callable[[SteeringLaw], bool]
_BUILDERS: list[tuple[Applies, Builder]] = []

#: A parts builder: ``(law, array) -> (regular, branch)``, or None where the step has one branch.
#: ``regular`` is the step of the usual states with one more output, ``needs_branch`` (1.0 where the
#: step is ``branch``'s instead); ``branch`` has the step's inputs and outputs. The C calls
#: ``branch`` only where it is needed (the paper laws' SVD near singular states); the builder's
#: own function is the same two joined by a switch, so both forms are one expression.
PartsBuilder = Callable[[Any, CMGArray], Any]

_PARTS: list[tuple[Applies, PartsBuilder]] = []


def _registrar(registry: list[tuple[Applies, Any]], applies: Applies) -> Callable[[Any], Any]:
    """A decorator that registers its function for the laws ``applies`` accepts, first in ``registry``."""

    def decorate(builder: Any) -> Any:
        registry.insert(0, (applies, builder))
        return builder

    return decorate


def register_expression(applies: Applies) -> Callable[[Builder], Builder]:
    """Register a builder for the laws ``applies(law)`` accepts (decorator; later registrations win)."""
    return _registrar(_BUILDERS, applies)


def builders() -> list[tuple[Applies, Builder]]:
    """The registered builders, ``(applies, builder)``, the latest registration first."""
    return list(_BUILDERS)


def register_parts(applies: Applies) -> Callable[[PartsBuilder], PartsBuilder]:
    """Register a parts builder for the laws ``applies(law)`` accepts (decorator)."""
    return _registrar(_PARTS, applies)


def parts_builders() -> list[tuple[Applies, PartsBuilder]]:
    """The registered parts builders, ``(applies, builder)``, the latest registration first."""
    return list(_PARTS)
