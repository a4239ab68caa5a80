r"""The shared kernels of the closed-form laws at one state: the damped step, the SR schedule, checks.

The protocol (:class:`~qpsteer.laws.protocol.SteeringLaw`, :class:`~qpsteer.laws.protocol.Step`,
:class:`~qpsteer.laws.protocol.NullMotion`) is in :mod:`qpsteer.laws.protocol`. The per-state
kinematics (J, m, the null vector, the damped solves) come from
:class:`qpsteer.model.kinematics.ArrayState`; :func:`damped_step` and :func:`finish_step` assemble them
into a :class:`~qpsteer.laws.protocol.Step`.

**Normalised parameters.** Every schedule of the closed-form laws reads the normalised Jacobian
:math:`J_n = J / h_{ref}` (:math:`h_{ref}` = ``array.h_ref``, the largest rotor momentum, N m s), so
that the published parameters (stated for unit rotor momentum) mean the same on any array: the
measure a schedule sees is :math:`m_n = m / h_{ref}^3` (dimensionless), and a weighting factor k
applies as :math:`J_n J_n^T + k I`, i.e. :math:`k\, h_{ref}^2` on :math:`J J^T`. ``Step.k`` is that
normalised k; ``Step.m`` stays the physical :math:`m = \sqrt{\det(J J^T)}` (N^3 m^3 s^3), and the
request and the torque error stay in N m. An array with ten times the rotor momentum under a ten
times larger request therefore gets exactly the rates of the unit array. For h_ref = 1 nothing
changes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, check_request, positive_number
from qpsteer.errors import ParameterError
from qpsteer.laws.protocol import STEP_DEFAULTS, NullMotion, Step
from qpsteer.model.array import CMGArray
from qpsteer.model.kinematics import ArrayState

__all__ = ["check_null", "check_positive", "damped_step", "finish_step"]


def check_positive(value: float, name: str, allow_zero: bool = False) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` if it is not a finite positive number.

    Python and numpy ints and floats are accepted; bools and strings (``"0.1"``) are not
    (:func:`qpsteer._validate.positive_number`).
    """
    return positive_number(value, name, allow_zero=allow_zero)


def check_null(null: NullMotion | None) -> NullMotion | None:
    """Return ``null`` or raise :class:`ParameterError` if it is neither a NullMotion nor None."""
    if null is not None and not isinstance(null, NullMotion):
        raise ParameterError(f"null must be a NullMotion (e.g. NondirectionalNull()) or None, got {null!r}")
    return null


def damped_step(
    array: CMGArray,
    theta: FloatArray,
    hdot: FloatArray,
    null: NullMotion | None,
    gain: Callable[[float], float] | None = None,
) -> Step:
    r"""One closed-form step :math:`J^T (J J^T + k I)^{-1} \dot h` plus null motion.

    ``gain`` maps m to k (the SR schedule); None means k = 0, the pseudoinverse, which switches to
    the truncated SVD of J near singular states (``Step.singular`` at an exact one).

    Raises:
        MagnitudeError: ``max |hdot_i| > HDOT_MAX_RATIO * max(h0)``: beyond it the near-singular
            rates (up to ``1e12 |hdot| / h0``) and the torque error could overflow.
    """
    b = hdot.tolist()
    check_request(b, array.h_ref)
    state = ArrayState(array, theta)
    k = 0.0 if gain is None else gain(state.m / state.scale3)
    h_ref = array.h_ref
    particular, singular = state.solve(b, k * (h_ref * h_ref))
    if null is None:
        null_rates, lam = [0.0] * array.n, 0.0
    else:
        null_rates, lam = null.compute(state)
    return finish_step(state, hdot, particular, null_rates, k, lam, singular)


def finish_step(
    geometry: ArrayState,
    hdot: FloatArray,
    particular: list[float],
    null: list[float],
    k: float,
    lam: float,
    singular: bool,
    total: list[float] | None = None,
    **fields: Any,
) -> Step:
    """Assemble a :class:`Step`: the rates, the torque error ``hdot - J theta_dot``, the diagnostics.

    ``total`` is ``particular + null`` unless given (a QP law passes its solution, exactly as
    clipped onto the box); ``fields`` are further :class:`Step` fields (``status``, ``fallback``, ...).
    """
    n = geometry.n
    if total is None:
        total = [p + q for p, q in zip(particular, null)]
    r0, r1, r2 = geometry.rows
    h0, h1, h2 = hdot.tolist()
    if n == 4:
        x0, x1, x2, x3 = total
        error = [
            h0 - (r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * x3),
            h1 - (r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * x3),
            h2 - (r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * x3),
        ]
    else:
        error = [
            h0 - sum([a * x for a, x in zip(r0, total)]),
            h1 - sum([a * x for a, x in zip(r1, total)]),
            h2 - sum([a * x for a, x in zip(r2, total)]),
        ]
    # One allocation for all four vectors; each field is its own non-overlapping slice.
    flat = np.array(total + particular + null + error)
    return Step._of({
        **STEP_DEFAULTS,
        "theta_dot": flat[:n],
        "particular": flat[n : 2 * n],
        "null": flat[2 * n : 3 * n],
        "m": geometry.m,
        "k": k,
        "torque_error": flat[3 * n :],
        "singular": singular,
        "lam": lam,
        "extras": {},
        **fields,
    })  # fmt: skip
