r"""Every tolerance of the box-QP toolkit, in one block.

Each is a named constant here and nowhere else (the generated flight C takes its copies from these
names, :mod:`qpsteer.codegen.qp_sources`). "Relative" means relative to the problem's own scale as
the function that uses it says (the largest finite bound, the trace of P, the widest box).

=========================  ============  ====================================================================
name                       value         meaning
=========================  ============  ====================================================================
:data:`BOX_SLACK`          1e-6          a solver answer outside the box by more than this, relative to
                                         ``1 + max |bound|``, is a failure
:data:`KKT_TOL`            1e-10         the KKT check of every answer, on the normalised problem
:data:`KKT_EDGE`           1e-12         in that check a normalised rate within this of +-1 is on its bound
:data:`NEAR_BOUND`         1e-7          a starting guess within this (relative) of a bound starts on it
:data:`MULTIPLIER_RTOL`    1e-12         an active bound's multiplier of the wrong sign beyond this
                                         (relative to ``trace P (1 + 2 scale) + |q|``) is released
:data:`PRIMAL_RTOL`        1e-10         a candidate of the enumeration within this (relative) of the box
                                         is feasible
:data:`SYMMETRY_RTOL`      1e-12         P is symmetric to this, relative to its largest entry
:data:`ZERO_WIDTH`         1e-250        a half-width at or below this (rad/s) is a point: the gimbal is
                                         fixed at its box centre
:data:`REL_WIDTH`          1e-50         a half-width at or below this fraction of the widest is a point
:data:`QUAD_FLOOR`         1e-16         the smallest quadratic term relative to the linear one
:data:`NEAR_LINEAR`        1e-8          below this quadratic term relative to the linear one the QP is
                                         nearly a linear program
:data:`FLUSH`              1e-200        normalised coefficients below this are set to zero
:data:`TINY_FACTOR`        1e-150        a normalisation factor below this makes :data:`FLUSH` apply
:data:`HDOT_ZERO`          1e-100        a request whose largest component is below this (N m) is zero
:data:`MODERATE_REQUEST`   (1e-3, 1e3)   requests (largest component, N m) the QP takes as they are; others
                                         are divided by a power of two first
=========================  ============  ====================================================================
"""

from __future__ import annotations

__all__ = [
    "BOX_SLACK",
    "FLUSH",
    "HDOT_ZERO",
    "KKT_EDGE",
    "KKT_TOL",
    "MODERATE_REQUEST",
    "MULTIPLIER_RTOL",
    "NEAR_BOUND",
    "NEAR_LINEAR",
    "PRIMAL_RTOL",
    "QUAD_FLOOR",
    "REL_WIDTH",
    "SYMMETRY_RTOL",
    "TINY_FACTOR",
    "ZERO_WIDTH",
    "multiplier_tolerance",
]

#: A solver answer outside the box by more than ``BOX_SLACK * (1 + max |bound|)`` is a failure.
BOX_SLACK = 1e-6
#: The KKT tolerance on the normalised problem (absolute; :mod:`qpsteer.qp.verify`).
KKT_TOL = 1e-10
#: In the KKT check a normalised rate within ``KKT_EDGE`` of +-1 counts as on its bound.
KKT_EDGE = 1e-12
#: A guess within ``NEAR_BOUND * (1 + scale)`` of a bound starts the active set on it.
NEAR_BOUND = 1e-7
#: The multiplier tolerance of the active-set method, relative (:func:`multiplier_tolerance`).
MULTIPLIER_RTOL = 1e-12
#: The enumeration's feasibility tolerance, ``PRIMAL_RTOL * (1 + scale)``.
PRIMAL_RTOL = 1e-10
#: P must be symmetric to ``SYMMETRY_RTOL`` times its largest entry.
SYMMETRY_RTOL = 1e-12
#: A half-width at or below this (rad/s) is a point: the gimbal is fixed at its box centre.
ZERO_WIDTH = 1e-250
#: A half-width at or below this fraction of the widest one is a point too.
REL_WIDTH = 1e-50
#: The smallest quadratic term relative to the linear one (the linear-program limit).
QUAD_FLOOR = 1e-16
#: Below this quadratic term relative to the linear one the QP is nearly a linear program.
NEAR_LINEAR = 1e-8
#: Normalised coefficients below this are set to zero (no denormals reach a solver).
FLUSH = 1e-200
#: A normalisation factor below this can make coefficients fall below :data:`FLUSH`: they are flushed.
TINY_FACTOR = 1e-150
#: A torque request whose largest component is below this (N m) is zero to the array.
HDOT_ZERO = 1e-100
#: Requests whose largest component (N m) lies in this closed range are taken as they are.
MODERATE_REQUEST = (1e-3, 1e3)


def multiplier_tolerance(trace: float, scale: float, q_norm: float) -> float:
    """The active-set method's multiplier tolerance: ``MULTIPLIER_RTOL (trace P (1 + 2 scale) + |q|)``.

    ``|P_ij| <= trace P`` for a positive-definite P, so this bounds the rounding error of a gradient
    ``P x + q`` with ``|x| <= scale``. Floats or arrays (one value per row of a batch).
    """
    return MULTIPLIER_RTOL * (trace * (1.0 + 2.0 * scale) + q_norm)
