r"""The steering-law protocol, the per-step result :class:`Step`, and the shared kernels.

A steering law maps the gimbal angles :math:`\theta` (rad, shape (n,)) and the torque request
:math:`\dot h` (N m = N m s / s, shape (3,)) to gimbal rates :math:`\dot\theta` (rad/s, shape (n,)):

.. math:: \dot\theta = \dot\theta_P + \dot\theta_N, \qquad J \dot\theta_N = 0 .

The per-state kinematics (J, m, the null vector, the damped solves) come from
:class:`qpsteer.kinematics.ArrayState`; this module assembles them into a :class:`Step`.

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

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import HDOT_MAX_RATIO, FloatArray, as_vector, check_request, real_number
from qpsteer.array import CMGArray, check_array
from qpsteer.errors import ParameterError
from qpsteer.kinematics import PINV_SVD_SWITCH, SINGULAR_RCOND, ArrayState
from qpsteer.laws.batch import StepBatch, as_batch

__all__ = [
    "HDOT_MAX_RATIO", "PINV_SVD_SWITCH", "SINGULAR_RCOND", "Geometry", "NullMotion", "SteeringLaw", "Step",
    "StepBatch", "check_array", "sr_gain",
]  # fmt: skip


@dataclass(frozen=True)
class Step:
    """One evaluation of a steering law.

    Attributes:
        theta_dot: Commanded gimbal rates, rad/s, shape (n,); always finite.
        particular: Torque-producing part (pseudoinverse or SR inverse of the request), rad/s, (n,).
        null: Null-motion part (``J null = 0``), rad/s, shape (n,).
        m: Singularity measure ``sqrt(det(J J^T))`` at this state.
        k: SR weighting factor used, normalised (on ``J_n J_n^T = J J^T / h_ref^2``; 0 for the
            pseudoinverse; GSR's and o-DSR's lambda, SDA's lambda).
        torque_error: ``hdot - J theta_dot``, N m, shape (3,).
        singular: The Jacobian is singular to working precision (smallest singular value below
            ``1e-12`` of the largest); an exact law then returns the truncated-SVD least-squares
            rates and cannot meet the request.
        lam: Null-motion gain lambda used (0 without null motion).
        fallback: The law could not use its primary method and fell back (QP laws).
        status: ``"closed-form"`` for the closed-form laws; the solver's status for QP laws.
        iterations: Solver iterations (0 for closed-form laws).
        solve_time: Solver wall time, s (0 for closed-form laws).
        bound_active: A rate bound is active at the solution (QP laws).
    """

    theta_dot: FloatArray
    particular: FloatArray
    null: FloatArray
    m: float
    k: float
    torque_error: FloatArray
    singular: bool = False
    lam: float = 0.0
    fallback: bool = False
    status: str = "closed-form"
    iterations: int = 0
    solve_time: float = 0.0
    bound_active: bool = False
    extras: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def _fast(cls, **values: Any) -> Step:
        """Build a Step without the frozen dataclass' per-field ``__setattr__`` (hot path)."""
        d = dict(_STEP_DEFAULTS)
        d["extras"] = {}
        d.update(values)
        obj = object.__new__(cls)
        object.__setattr__(obj, "__dict__", d)
        return obj


_STEP_DEFAULTS: dict[str, Any] = {
    "singular": False,
    "lam": 0.0,
    "fallback": False,
    "status": "closed-form",
    "iterations": 0,
    "solve_time": 0.0,
    "bound_active": False,
}


def sr_gain(m: float, k0: float = 0.1, k_max: float = 0.2, m_cr: float = 1.0) -> float:
    """The paper's SR weighting schedule: 0 above ``m_cr``, else ``min(k0 / m, k_max)``."""
    if m > m_cr:
        return 0.0
    if m <= 0.0 or k0 >= k_max * m:
        return k_max
    return k0 / m


#: The per-step kinematics were called ``Geometry`` here; :class:`qpsteer.kinematics.ArrayState`
#: is the one type (kept under this name for code written against it).
Geometry = ArrayState


class NullMotion(ABC):
    """A null-motion term added to a law's torque-producing rates (``J null = 0``)."""

    @abstractmethod
    def compute(self, state: ArrayState) -> tuple[list[float], float]:
        """Null rates (n floats, rad/s) and the gain used, for the state ``state``."""

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {}


class SteeringLaw(ABC):
    """The protocol every steering law follows: ``law.rates(array, theta, hdot, t=0.0) -> Step``.

    Subclasses set ``name`` (the registry name) and implement :meth:`_step`; input checking is done
    here once. A law whose rates depend on time (``timed = True``, GSR's dither) overrides
    :meth:`_step_at`, which receives t; the others ignore it. The simulator calls ``_step_at`` with
    each sample's (sampled method) or each Runge-Kutta stage's (continuous method) time. Stateful
    laws (QP laws with an acceleration limit or a warm-started workspace) override :meth:`reset`,
    which :func:`qpsteer.simulate` calls before a run.
    """

    #: The registry name (``"sr+null"``); set per instance by the laws and by :func:`qpsteer.laws.get`.
    name: str = "law"
    #: True when the law solves ``J theta_dot = hdot`` exactly and so cannot leave a singular
    #: state that blocks the requested torque (the simulator then ends the run).
    exact: ClassVar[bool] = False
    #: True when the rates depend on the previous step's (an acceleration limit): such a law is
    #: meant for sampled (zero-order-hold) control, where one evaluation is one control step.
    stateful: bool = False
    #: True when the rates depend on the time t (a dither): the law overrides :meth:`_step_at`.
    timed: ClassVar[bool] = False

    def rates(self, array: CMGArray, theta: ArrayLike, hdot: ArrayLike, t: float = 0.0) -> Step:
        """Gimbal rates for torque request ``hdot`` at gimbal angles ``theta`` and time ``t``.

        Args:
            array: The CMG array.
            theta: Gimbal angles, rad, shape (n,).
            hdot: Requested momentum rate (torque on the array), N m, shape (3,).
            t: Time, s (a finite real number); only the ``timed`` laws read it.

        Raises:
            InputTypeError: ``array`` is not a CMGArray, or ``theta`` or ``hdot`` is not real
                numbers (strings, bools, complex, dates).
            ShapeError: ``theta`` is not (n,) or ``hdot`` is not (3,).
            NonFiniteError: ``theta`` or ``hdot`` has NaN or inf.
            ParameterError: ``t`` is not a finite real number.
            MagnitudeError: The closed-form laws: ``max |hdot_i| > HDOT_MAX_RATIO * max(h0)``
                (1e12 times the largest rotor momentum, N m).
        """
        check_array(array)
        th = as_vector(theta, array.n, "theta", " rad")
        hd = as_vector(hdot, 3, "hdot", " N m")
        return self._step_at(array, th, hd, real_number(t, "t", unit="s"))

    def rates_batch(self, array: CMGArray, theta: ArrayLike, hdot: ArrayLike, t: float = 0.0) -> StepBatch:
        """Gimbal rates at N states at once: row i equals ``rates(array, theta[i], hdot[i], t)``.

        Args:
            array: The CMG array.
            theta: Gimbal angles, rad, shape (N, n).
            hdot: Requested momentum rates, N m, shape (N, 3), or (3,) for one request at every state.
            t: Time, s; only the ``timed`` laws read it.

        Returns:
            A :class:`~qpsteer.laws.batch.StepBatch`. This default loops over the rows
            (``vectorized=False``); laws with a vectorised form override :meth:`_step_batch`.

        Raises:
            The errors of :meth:`rates`, for the whole batch (a MagnitudeError names no row).
        """
        check_array(array)
        th, hd = as_batch(theta, hdot, array.n)
        return self._step_batch(array, th, hd, real_number(t, "t", unit="s"))

    def _step_batch(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> StepBatch:
        """N steps from validated (N, n) and (N, 3) inputs: a loop over :meth:`_step_at` unless overridden."""
        steps = [self._step_at(array, theta[i], np.ascontiguousarray(hdot[i]), t) for i in range(len(theta))]
        return StepBatch.from_steps(steps, array.n, vectorized=False)

    @abstractmethod
    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        """Compute one step from validated inputs."""

    def _step_at(self, array: CMGArray, theta: FloatArray, hdot: FloatArray, t: float) -> Step:
        """One step from validated inputs at time ``t`` (s): :meth:`_step`, unless the law is timed."""
        return self._step(array, theta, hdot)

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless laws need nothing
        """Forget any state carried between steps (no-op for stateless laws)."""

    def params(self) -> dict[str, Any]:
        """The law's parameters, for summaries and reprs."""
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"


def check_positive(value: float, name: str, allow_zero: bool = False) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` if it is not a finite positive number.

    Python and numpy ints and floats are accepted; bools and strings (``"0.1"``) are not.
    """
    v = real_number(value, name)
    if v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{name} must be finite and {bound}, got {value!r}")
    return v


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
    return Step._fast(
        theta_dot=flat[:n],
        particular=flat[n : 2 * n],
        null=flat[2 * n : 3 * n],
        m=geometry.m,
        k=k,
        torque_error=flat[3 * n :],
        singular=singular,
        lam=lam,
        **fields,
    )
