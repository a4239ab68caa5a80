"""The registered QP laws: :func:`make_qp_sr` (``"qp-sr"``) and :func:`make_qp_sr_null` (``"qp-sr+null"``)."""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from qpsteer.laws.null import NondirectionalNull
from qpsteer.laws.qp.law import QPSteering
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT

__all__ = ["make_qp_sr", "make_qp_sr_null"]


def make_qp_sr(
    rate_limit: ArrayLike = DEFAULT_RATE_LIMIT,
    k0: float = 0.1,
    k_max: float = 0.2,
    m_cr: float = 1.0,
    solver: str = "osqp",
    weights: ArrayLike | None = None,
    accel_limit: ArrayLike | None = None,
    **solver_settings: Any,
) -> QPSteering:
    """The ``"qp-sr"`` law: :class:`QPSteering` without null motion.

    Other :class:`QPSteering` keywords (``dt``, ``bounds``, ``locked``, ``refine``, ``step_budget``)
    and solver settings pass through; unknown ones raise :class:`~qpsteer.errors.UnknownKeywordError`.
    """
    return QPSteering(rate_limit, k0, k_max, m_cr, None, solver, weights, accel_limit, **solver_settings)


def make_qp_sr_null(
    lam_max: float = 3.0,
    rate_limit: ArrayLike = DEFAULT_RATE_LIMIT,
    k0: float = 0.1,
    k_max: float = 0.2,
    m_cr: float = 1.0,
    solver: str = "osqp",
    weights: ArrayLike | None = None,
    accel_limit: ArrayLike | None = None,
    normalize: bool = False,
    **solver_settings: Any,
) -> QPSteering:
    """The ``"qp-sr+null"`` law: :class:`QPSteering` preferring ``NondirectionalNull(lam_max, normalize)``.

    ``normalize`` is the null term's form (:class:`~qpsteer.laws.NondirectionalNull`): False is eq. (5)
    as printed, ``lambda(m) n``; True is ``lambda(m) n / m``. Other keywords pass through as in
    :func:`make_qp_sr`.
    """
    null = NondirectionalNull(lam_max, normalize)
    return QPSteering(rate_limit, k0, k_max, m_cr, null, solver, weights, accel_limit, **solver_settings)
