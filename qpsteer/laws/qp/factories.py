"""The registered QP laws: ``"qp-sr"``, ``"qp-sr+null"`` and ``"qp-sr+lg"``.

:func:`make_qp_sr`, :func:`make_qp_sr_null` and :func:`make_qp_sr_lg` build them.
"""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from qpsteer.laws.gradient import GradientNull
from qpsteer.laws.null import NondirectionalNull
from qpsteer.laws.qp.law import QPSteering
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT

__all__ = ["make_qp_sr", "make_qp_sr_lg", "make_qp_sr_null"]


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


def make_qp_sr_lg(
    gamma: float = 1.0,
    rate_limit: ArrayLike = DEFAULT_RATE_LIMIT,
    k0: float = 0.1,
    k_max: float = 0.2,
    m_cr: float = 1.0,
    solver: str = "osqp",
    weights: ArrayLike | None = None,
    accel_limit: ArrayLike | None = None,
    **solver_settings: Any,
) -> QPSteering:
    r"""The ``"qp-sr+lg"`` law: :class:`QPSteering` preferring the null motion ``GradientNull(gamma)``.

    The box-limited form of ``"sr+lg"`` for any array: the QP's preference :math:`x_{ref} = \gamma
    (I - J^+ J) \nabla m_n` moves the gimbals up the gradient of the singularity measure within the
    null space (for n = 4 the cofactor's projection, for n > 4 the pseudoinverse's; on three free
    gimbals there is no null space and the law is ``"qp-sr"``), and the box keeps every rate within
    ``rate_limit``. With ``locked=`` the gradient is the free array's. Other keywords pass through
    as in :func:`make_qp_sr`.
    """
    null = GradientNull(gamma)
    return QPSteering(rate_limit, k0, k_max, m_cr, null, solver, weights, accel_limit, **solver_settings)
