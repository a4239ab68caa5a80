"""Every law's expression builder, registered, and the lookup: :func:`law_function`, :func:`registered`.

Importing this module imports CasADi and the builder modules (:mod:`qpsteer.codegen.paper_expressions`,
:mod:`qpsteer.codegen.canon_expressions`), whose import registers their laws in
:mod:`qpsteer.codegen.expressions`. :func:`qpsteer.codegen.generate` imports it when it generates.
"""

from __future__ import annotations

from typing import Any

from qpsteer.codegen import canon_expressions, paper_expressions
from qpsteer.codegen.expressions import builders, parts_builders
from qpsteer.errors import ParameterError
from qpsteer.laws.protocol import SteeringLaw
from qpsteer.model.array import CMGArray

__all__ = ["BUILDER_MODULES", "law_function", "law_parts", "registered"]

#: The modules whose builders are registered.
BUILDER_MODULES = (paper_expressions, canon_expressions)


def registered(law: SteeringLaw) -> bool:
    """True when some builder accepts ``law``."""
    return any(applies(law) for applies, _ in builders())


def law_function(law: SteeringLaw, array: CMGArray) -> Any:
    """The CasADi step function of ``law`` on ``array``.

    Raises:
        ParameterError: No builder accepts the law (it has no closed form to generate).
    """
    for applies, builder in builders():
        if applies(law):
            return builder(law, array)
    raise ParameterError(
        f"no C generator for law {law.name!r} ({type(law).__name__}): it has no closed form here"
    )


def law_parts(law: SteeringLaw, array: CMGArray) -> Any:
    """``(regular, branch)`` of ``law`` on ``array`` for the C, or None.

    See :data:`qpsteer.codegen.expressions.PartsBuilder`.

    :func:`law_function` is the same step joined by a switch; the C takes ``branch`` only where
    ``regular``'s last output ``needs_branch`` says so.
    """
    for applies, builder in parts_builders():
        if applies(law):
            return builder(law, array)
    return None
