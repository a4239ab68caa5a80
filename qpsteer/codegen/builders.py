"""Every law's expression builder, registered, and the lookup: :func:`law_function`, :func:`registered`.

Importing this module imports CasADi and the builder modules (:mod:`qpsteer.codegen.paper_expressions`,
:mod:`qpsteer.codegen.canon_expressions`), whose import registers their laws in
:mod:`qpsteer.codegen.expressions`. :func:`qpsteer.codegen.generate` imports it when it generates.
"""

from __future__ import annotations

from typing import Any

from qpsteer.codegen import canon_expressions, paper_expressions
from qpsteer.codegen.expressions import builders
from qpsteer.errors import ParameterError
from qpsteer.laws.protocol import SteeringLaw
from qpsteer.model.array import CMGArray

__all__ = ["BUILDER_MODULES", "law_function", "registered"]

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
