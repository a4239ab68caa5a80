"""Steering laws: one module per law, a common protocol (:class:`SteeringLaw`), a registry by name.

>>> import qpsteer
>>> law = qpsteer.laws.get("sr+null")
>>> step = law.rates(qpsteer.pyramid(), [0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0])

Registered names (see :func:`available`):

=====================  ===========================================================================
``"mp"``               Moore-Penrose pseudoinverse, :class:`PseudoInverse`
``"sr"``               singularity-robust inverse, :class:`SRInverse`
``"null"``             pseudoinverse plus nondirectional null motion, the paper's eq. (5)
``"sr+null"``          SR inverse plus nondirectional null motion
``"gsr"``              Wie's generalized SR inverse with a dither, :class:`GeneralizedSR` (2001)
``"o-dsr"``            Wie's off-diagonal SR inverse with gimbal weights, :class:`OffDiagonalSR` (2005)
``"sda"``              Ford and Hall's singular direction avoidance, :class:`SingularDirectionAvoidance`
``"lg"``               pseudoinverse plus local gradient null motion, :class:`GradientNull` (any n >= 4)
``"sr+lg"``            SR inverse plus local gradient null motion
``"dsea"``             Valk et al.'s directional singularity escape and avoidance, :class:`DSEA` (2018)
``"qp-sr"``            SR inverse as a rate-limited QP, :class:`QPSteering` (``laws/qp/law.py``)
``"qp-sr+null"``       the same with the nondirectional null-motion preference (n = 4)
``"qp-sr+lg"``         the same with the local-gradient null-motion preference (any array)
``"extended-jacobian"``  extended-Jacobian method with CasADi derivatives, :class:`ExtendedJacobian`
=====================  ===========================================================================

Every law lives in a module of this package; the registry names only those modules. Importing it
imports neither OSQP nor CasADi: the QP backends and the symbolic kinematics are imported by the
law instance that needs them.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from qpsteer.errors import ParameterError, UnknownKeywordError, UnknownNameError, did_you_mean
from qpsteer.laws.dsea import DSEA
from qpsteer.laws.extended_jacobian import ExtendedJacobian
from qpsteer.laws.gradient import GradientNull
from qpsteer.laws.gsr import GeneralizedSR
from qpsteer.laws.mpc import PredictiveQP
from qpsteer.laws.null import NondirectionalNull
from qpsteer.laws.odsr import OffDiagonalSR
from qpsteer.laws.protocol import NullMotion, SteeringLaw, Step, StepBatch
from qpsteer.laws.pseudoinverse import PseudoInverse
from qpsteer.laws.qp import QPSteering, make_qp_sr, make_qp_sr_lg, make_qp_sr_null
from qpsteer.laws.schedules import sr_gain
from qpsteer.laws.sda import SingularDirectionAvoidance
from qpsteer.laws.sr import SRInverse
from qpsteer.model.array import CMGArray

__all__ = [
    "COMPARISON_LAWS",
    "DSEA",
    "DESCRIPTIONS",
    "GRADIENT_TWINS",
    "PAPER_LAWS",
    "ExtendedJacobian",
    "GeneralizedSR",
    "GradientNull",
    "NondirectionalNull",
    "NullMotion",
    "OffDiagonalSR",
    "PredictiveQP",
    "PseudoInverse",
    "QPSteering",
    "SRInverse",
    "SingularDirectionAvoidance",
    "SteeringLaw",
    "Step",
    "StepBatch",
    "applies",
    "applies_to",
    "available",
    "comparison_laws",
    "get",
    "parameters",
    "register",
    "sr_gain",
    "unregister",
]


def _null_law(lam_max: float = 3.0, normalize: bool = False) -> SteeringLaw:
    return PseudoInverse(null=NondirectionalNull(lam_max, normalize))


def _sr_null_law(
    k0: float = 0.1, k_max: float = 0.2, m_cr: float = 1.0, lam_max: float = 3.0, normalize: bool = False
) -> SteeringLaw:
    return SRInverse(k0, k_max, m_cr, null=NondirectionalNull(lam_max, normalize))


def _mp_law() -> SteeringLaw:
    return PseudoInverse()


def _lg_law(gamma: float = 1.0) -> SteeringLaw:
    return PseudoInverse(null=GradientNull(gamma))


def _sr_lg_law(k0: float = 0.1, k_max: float = 0.2, m_cr: float = 1.0, gamma: float = 1.0) -> SteeringLaw:
    return SRInverse(k0, k_max, m_cr, null=GradientNull(gamma))


_REGISTRY: dict[str, Callable[..., SteeringLaw]] = {
    "mp": _mp_law,
    "sr": SRInverse,
    "null": _null_law,
    "sr+null": _sr_null_law,
    "qp-sr": make_qp_sr,
    "qp-sr+null": make_qp_sr_null,
    "qp-sr+lg": make_qp_sr_lg,
    "extended-jacobian": ExtendedJacobian,
    "gsr": GeneralizedSR,
    "o-dsr": OffDiagonalSR,
    "sda": SingularDirectionAvoidance,
    "lg": _lg_law,
    "sr+lg": _sr_lg_law,
    "dsea": DSEA,
    "qp-mpc": PredictiveQP,
}

#: The factories that build a QPSteering (their ``**settings`` also take QPSteering's keywords).
_QP_FACTORIES = (make_qp_sr, make_qp_sr_null, make_qp_sr_lg)

#: The paper's four laws, in the order of its figures.
PAPER_LAWS = ("mp", "sr", "null", "sr+null")

#: The laws ``qpsteer reproduce`` and ``qpsteer optimize`` compare by default: the paper's four,
#: then the rate-limited QP laws.
COMPARISON_LAWS = (*PAPER_LAWS, "qp-sr", "qp-sr+null")

#: Each nondirectional null-motion law (n = 4 only) and its local-gradient twin (any array).
GRADIENT_TWINS = {"null": "lg", "sr+null": "sr+lg", "qp-sr+null": "qp-sr+lg"}


def comparison_laws(array: CMGArray) -> list[str]:
    """:data:`COMPARISON_LAWS` for ``array``, each null-motion law that does not apply replaced by its twin.

    The twin is the local-gradient form (:data:`GRADIENT_TWINS`), so a failed cone compares sr+lg
    and qp-sr+lg where the pyramid compares sr+null and qp-sr+null.
    """
    out: list[str] = []
    for name in COMPARISON_LAWS:
        if applies(name, array) is not None:
            name = GRADIENT_TWINS.get(name, name)
        if name not in out and applies(name, array) is None:
            out.append(name)
    return out


#: One line per registered law, for ``qpsteer laws`` and the docs.
DESCRIPTIONS = {
    "mp": "Moore-Penrose pseudoinverse",
    "sr": "singularity-robust (SR) inverse",
    "null": "pseudoinverse + nondirectional null motion, eq. (5)",
    "sr+null": "SR inverse + nondirectional null motion",
    "qp-sr": "SR inverse as a rate-limited QP (OSQP)",
    "qp-sr+null": "rate-limited QP with the nondirectional null-motion preference",
    "qp-sr+lg": "rate-limited QP with the local-gradient null-motion preference",
    "extended-jacobian": "extended-Jacobian method (CasADi derivatives)",
    "gsr": "Wie's generalized SR inverse with a time-varying dither (2001)",
    "o-dsr": "Wie's off-diagonal SR inverse with gimbal weights (2005)",
    "sda": "Ford and Hall's singular direction avoidance (2000)",
    "lg": "pseudoinverse + local gradient null motion",
    "sr+lg": "SR inverse + local gradient null motion",
    "dsea": "Valk et al.'s directional singularity escape and avoidance (2018; stateful: sampled only)",
    "qp-mpc": "receding-horizon QP over the previewed request (stateful: sampled only)",
}


def register(name: str, factory: Callable[..., SteeringLaw]) -> Callable[..., SteeringLaw] | None:
    """Register a law factory under ``name`` (it receives the keyword parameters of :func:`get`).

    Returns:
        The factory ``name`` had before (None if it was not registered), for :func:`unregister`.
    """
    previous = _REGISTRY.get(name)
    _REGISTRY[name] = factory
    return previous


def unregister(name: str, previous: Callable[..., SteeringLaw] | None = None) -> None:
    """Remove the law ``name``, or give it back ``previous`` (what :func:`register` returned).

    Raises:
        UnknownNameError: ``name`` is not registered; the message lists the valid names.
    """
    _factory(name)
    if previous is None:
        del _REGISTRY[name]
    else:
        _REGISTRY[name] = previous


def available() -> list[str]:
    """The registered law names."""
    return list(_REGISTRY)


def _factory(name: str) -> Callable[..., SteeringLaw]:
    """The factory of ``name``; names are case-insensitive (``"SR+Null"`` is ``"sr+null"``)."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        pass
    if isinstance(name, str) and name.lower() in _REGISTRY:
        return _REGISTRY[name.lower()]
    hint = did_you_mean(name, _REGISTRY)
    raise UnknownNameError(f"unknown steering law {name!r}{hint}; valid: {', '.join(_REGISTRY)}") from None


def parameters(name: str) -> list[str]:
    """The keyword parameters of the law registered as ``name``, in order (what :func:`get` takes).

    A law whose factory also passes on solver settings (the QP laws) accepts more keywords than
    these; the law itself validates them.

    Raises:
        UnknownNameError: ``name`` is not registered; the message lists the valid names.
    """
    named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return [p.name for p in inspect.signature(_factory(name)).parameters.values() if p.kind in named]


def get(name: str, **params: Any) -> SteeringLaw:
    """A new instance of the law registered as ``name``, with keyword ``params``.

    The names (case-insensitive) are those of :func:`available`: ``mp``, ``sr``, ``null``,
    ``sr+null``, ``qp-sr``, ``qp-sr+null``, ``qp-sr+lg``, ``extended-jacobian``, ``gsr``, ``o-dsr``,
    ``sda``, ``lg``, ``sr+lg``, ``dsea``, ``qp-mpc`` (:data:`DESCRIPTIONS` says what each is).
    :func:`parameters` lists a law's keywords; they are documented on its class
    (:class:`SRInverse`, :class:`PseudoInverse` with :class:`NondirectionalNull` or
    :class:`GradientNull`, :class:`QPSteering`, :class:`GeneralizedSR`, :class:`OffDiagonalSR`,
    :class:`SingularDirectionAvoidance`, :class:`DSEA`, :class:`ExtendedJacobian`,
    :class:`PredictiveQP`). A QP law passes keywords that are not its own to its solver as settings.

    Raises:
        UnknownNameError: ``name`` is not registered; the message suggests the likely name and lists
            the valid ones.
        UnknownKeywordError: A parameter the law does not take; the message suggests the likely one
            and lists the law's own.
    """
    factory = _factory(name)
    name = name if name in _REGISTRY else name.lower()
    sig = inspect.signature(factory)
    accepts_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values())
    own = [p for p in sig.parameters if sig.parameters[p].kind is not inspect.Parameter.VAR_KEYWORD]
    if accepts_any and factory in _QP_FACTORIES:  # their own keywords, QPSteering's; others: the solver
        more = inspect.signature(QPSteering).parameters  # less what the factory sets itself (null)
        own += [p for p in more if p not in own and p not in ("null", "solver_settings")]
    bad = sorted(set(params) - set(own))
    if bad and not accepts_any:
        hints = "".join(did_you_mean(b, own) for b in bad)
        raise UnknownKeywordError(
            f"law {name!r} got unknown parameter(s) {', '.join(bad)}{hints}; its parameters: {', '.join(own)}"
        )
    if bad:
        try:
            factory(**params)
        except UnknownKeywordError:  # not a solver setting either: name the law's own first
            hints = "".join(did_you_mean(b, own) for b in bad)
            solver = params.get("solver", "osqp")
            raise UnknownKeywordError(
                f"law {name!r} got unknown parameter(s) {', '.join(bad)}{hints}; its parameters: "
                f"{', '.join(own)}; nor is it a setting of its solver {solver!r} "
                "(qpsteer.qp.backends.make_backend lists those)"
            ) from None
    law = factory(**params)
    law.name = name
    return law


def applies(law: SteeringLaw | str, array: CMGArray) -> str | None:
    """Why ``law`` (an instance or a registered name) is not defined on ``array``, or None if it is.

    What the commands print when they leave a law out (:meth:`SteeringLaw.check_applies`): for
    instance the nondirectional null motion on an array without four free CMGs.

    Raises:
        UnknownNameError: ``law`` is a name that is not registered.
        SolverUnavailableError: ``law`` is a name whose solver is not installed.
    """
    instance = get(law) if isinstance(law, str) else law
    try:
        instance.check_applies(array)
    except ParameterError as exc:
        return str(exc)
    return None


def applies_to(name: str) -> str:
    """The arrays the law registered as ``name`` (with its defaults) is defined on, in words."""
    return get(name).applies_to
