r"""A generic box-QP toolkit for per-step steering: problem, limits, exact active set, backends.

=============================  =====================================================================
:mod:`qpsteer.qp.problem`      :class:`BoxQP` (P, q, lb, ub) and :func:`sr_qp`, the SR inverse as a
                               box QP (the formulation and its accuracy are explained there)
:mod:`qpsteer.qp.limits`       :class:`RateLimit`, :class:`Bounds`, :class:`Hold`,
                               :class:`AccelerationLimit`: each gives a :class:`Box`; :func:`intersect`
:mod:`qpsteer.qp.active_set`   :func:`refine_active_set` (exact refinement of a solver's answer),
                               :func:`solve_exact` (reference solution by active-set enumeration) and
                               :func:`solve_exact_batch` (N QPs at once, the same method over rows)
:mod:`qpsteer.qp.tolerances`   every tolerance of the toolkit, in one block
:mod:`qpsteer.qp.scaling`      :func:`~qpsteer.qp.scaling.scale_qp`: the QP normalised (rates by the
                               box, objective by its size) before any backend sees it; zero-width boxes
:mod:`qpsteer.qp.verify`       :func:`~qpsteer.qp.verify.kkt_ok` (the check every answer passes) and
                               :func:`~qpsteer.qp.verify.as_solution` (a solver's answer as floats)
:mod:`qpsteer.qp.backends`     one module per solver (persistent OSQP, DAQP, quadprog, any qpsolvers
                               backend) and the table of ``solver=`` names, :func:`available_solvers`;
                               :data:`~qpsteer.qp.backends.UNSAFE_FOR_FLIGHT`
=============================  =====================================================================

The steering law built from these pieces, :class:`~qpsteer.laws.qp.QPSteering` (``"qp-sr"``,
``"qp-sr+null"``), lives with the other laws in :mod:`qpsteer.laws.qp`; this package imports no
law. Importing this package
imports no solver package (osqp, daqp, quadprog, qpsolvers): a backend imports its solver when it
is created.
"""

from __future__ import annotations

from qpsteer.qp.active_set import ActiveSetResult, refine_active_set, solve_exact
from qpsteer.qp.active_set_batch import BatchBoxResult, solve_exact_batch
from qpsteer.qp.backends import OSQP_DEFAULTS, BackendResult, available_solvers, make_backend
from qpsteer.qp.limits import AccelerationLimit, Bounds, Box, Hold, Limit, RateLimit, intersect
from qpsteer.qp.problem import K_FLOOR, BoxQP, sr_qp
from qpsteer.qp.tolerances import BOX_SLACK

__all__ = [
    "BOX_SLACK",
    "K_FLOOR",
    "OSQP_DEFAULTS",
    "AccelerationLimit",
    "ActiveSetResult",
    "BackendResult",
    "BatchBoxResult",
    "Bounds",
    "Box",
    "BoxQP",
    "Hold",
    "Limit",
    "RateLimit",
    "available_solvers",
    "intersect",
    "make_backend",
    "refine_active_set",
    "solve_exact",
    "solve_exact_batch",
    "sr_qp",
]
