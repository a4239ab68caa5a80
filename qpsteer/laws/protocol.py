r"""The steering-law protocol: :class:`SteeringLaw`, its results :class:`Step` and :class:`StepBatch`.

A steering law maps the gimbal angles :math:`\theta` (rad, shape (n,)) and the torque request
:math:`\dot h` (N m = N m s / s, shape (3,)) to gimbal rates :math:`\dot\theta` (rad/s, shape (n,)):

.. math:: \dot\theta = \dot\theta_P + \dot\theta_N, \qquad J \dot\theta_N = 0 .

``law.rates(array, theta, hdot, t=0.0)`` returns one :class:`Step`; ``law.rates_batch(array, theta,
hdot, t=0.0)`` evaluates N states at once (``theta`` (N, n) rad, ``hdot`` (N, 3) or (3,) N m) and
returns a :class:`StepBatch`, the fields of :class:`Step` with a leading N axis, row i equal to
``law.rates(array, theta[i], hdot[i], t)``. A law without a vectorised form loops over the rows
(:attr:`StepBatch.vectorized` is then False). A null-motion term is a :class:`NullMotion`; one with
a vectorised form is also a :class:`BatchedNull`. The shared kernels that compute the steps are in
:mod:`qpsteer.laws.base` (one state) and :mod:`qpsteer.laws.batch` (N states).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector, check_finite, real_array, real_number
from qpsteer.errors import ShapeError
from qpsteer.laws.batch_extras import row_extras, stack_extras
from qpsteer.model.array import CMGArray, check_array
from qpsteer.model.kinematics import ArrayState
from qpsteer.model.kinematics_batch import BatchState

__all__ = [
    "BatchedNull", "NullMotion", "SteeringLaw", "Step", "StepBatch", "as_batch", "check_step", "previewing",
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
        extras: The law's own diagnostics by name (GSR's and o-DSR's ``epsilon``, SDA's ``sigma``,
            DSEA's ``perturbation``, a QP law's ``refine_iterations``, ...); empty for the paper's laws.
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
    def _of(cls, fields: dict[str, Any]) -> Step:
        """A Step whose ``__dict__`` is ``fields``, which must hold every field (hot path, no copy)."""
        obj = object.__new__(cls)
        object.__setattr__(obj, "__dict__", fields)
        return obj

    @classmethod
    def _fast(cls, **values: Any) -> Step:
        """Build a Step without the frozen dataclass' per-field ``__setattr__`` (hot path)."""
        d = {**STEP_DEFAULTS, "extras": {}, **values}
        obj = object.__new__(cls)
        object.__setattr__(obj, "__dict__", d)
        return obj


#: The defaults of :class:`Step`'s fields, read from the dataclass (``extras`` gets a new dict each).
STEP_DEFAULTS: dict[str, Any] = {f.name: f.default for f in fields(Step) if f.default is not MISSING}


def check_step(step: Any, n: int, law: str) -> Step:
    """``step`` if it is a valid :class:`Step` for ``n`` gimbals, else :class:`StepError` naming ``law``.

    Checked: the type; ``theta_dot``, ``particular``, ``null`` (n,) and ``torque_error`` (3,) float
    arrays; ``m``, ``k`` and ``lam`` real numbers; all finite. The simulators check every Step of a
    law written outside qpsteer with it, so nothing they store is NaN or inf.

    Raises:
        StepError: What is wrong, and with which law.
    """
    from qpsteer.errors import StepError

    if not isinstance(step, Step):
        raise StepError(f"law {law!r} returned {type(step).__name__}, not a qpsteer.laws.Step")
    for name, size in (("theta_dot", n), ("particular", n), ("null", n), ("torque_error", 3)):
        value = getattr(step, name)
        if not isinstance(value, np.ndarray) or value.shape != (size,) or value.dtype.kind not in "fiu":
            raise StepError(
                f"law {law!r} returned a Step whose {name} is {type(value).__name__} "
                f"{getattr(value, 'shape', '')}, not a float array of shape ({size},)"
            )
        if not np.isfinite(value).all():
            raise StepError(f"law {law!r} returned a Step whose {name} is not finite: {value.tolist()}")
    for name in ("m", "k", "lam"):
        value = getattr(step, name)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise StepError(f"law {law!r} returned a Step whose {name} is {value!r}, not a real number")
        if not np.isfinite(value):
            raise StepError(f"law {law!r} returned a Step whose {name} is not finite: {value!r}")
    return step


#: The Step fields that become (N, n) or (N, 3) arrays, and the scalar ones that become (N,).
VECTOR_FIELDS = ("theta_dot", "particular", "null", "torque_error")
SCALAR_FIELDS = (
    "m",
    "k",
    "singular",
    "lam",
    "fallback",
    "status",
    "iterations",
    "solve_time",
    "bound_active",
)
_DTYPES: dict[str, Any] = {
    "singular": bool, "fallback": bool, "bound_active": bool, "iterations": np.int64, "status": object,
}  # fmt: skip


@dataclass(frozen=True)
class StepBatch:
    """N evaluations of a steering law: the fields of :class:`~qpsteer.laws.Step` with a leading N axis.

    Attributes:
        theta_dot: Gimbal rates, rad/s, shape (N, n); always finite.
        particular: Torque-producing part, rad/s, (N, n).
        null: Null-motion part, rad/s, (N, n).
        m: Singularity measure ``sqrt(det(J J^T))`` per state, (N,).
        k: Normalised weighting factor used, (N,).
        torque_error: ``hdot - J theta_dot``, N m, (N, 3).
        singular: Exactly singular Jacobian, bool (N,).
        lam: Null-motion gain, (N,).
        fallback: The law fell back from its primary method, bool (N,).
        status: Per-state status strings, object array (N,).
        iterations: Solver iterations, int (N,).
        solve_time: Solver wall time per state, s, (N,).
        bound_active: A rate bound is active, bool (N,).
        vectorized: True when the law evaluated all rows at once; False when it looped over them.
        kernel: What evaluated the rows: ``"c"`` (the compiled kernel of :mod:`qpsteer.native`),
            ``"numpy"`` (vectorised numpy) or ``"loop"`` (one ``rates`` call per row).
        extras: ``Step.extras`` as columns: key -> an array with a leading N axis (numeric where
            every row has the key, else an object array with None where a row has not;
            :mod:`qpsteer.laws.batch_extras`). ``batch[i].extras`` is row i's dict.
    """

    theta_dot: FloatArray
    particular: FloatArray
    null: FloatArray
    m: FloatArray
    k: FloatArray
    torque_error: FloatArray
    singular: np.ndarray
    lam: FloatArray
    fallback: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    solve_time: FloatArray
    bound_active: np.ndarray
    vectorized: bool = True
    kernel: str = "numpy"
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.theta_dot.shape[0])

    def __getitem__(self, i: int) -> Step:
        """Row ``i`` as a :class:`~qpsteer.laws.Step`."""
        values = {f: getattr(self, f)[i] for f in VECTOR_FIELDS}
        for f in SCALAR_FIELDS:
            v = getattr(self, f)[i]
            values[f] = v.item() if isinstance(v, np.generic) else v
        return Step(**values, extras=row_extras(self.extras, i))

    @classmethod
    def from_steps(cls, steps: Sequence[Step], n: int, vectorized: bool = False) -> StepBatch:
        """Stack N :class:`~qpsteer.laws.Step` (the looping form of ``rates_batch``)."""
        values: dict[str, Any] = {}
        for f in VECTOR_FIELDS:
            width = 3 if f == "torque_error" else n
            values[f] = np.array([getattr(s, f) for s in steps], dtype=float).reshape(len(steps), width)
        for f in SCALAR_FIELDS:
            dtype = _DTYPES.get(f, float)
            values[f] = np.array([getattr(s, f) for s in steps], dtype=dtype).reshape(len(steps))
        kernel = "numpy" if vectorized else "loop"
        return cls(
            **values, vectorized=vectorized, kernel=kernel, extras=stack_extras([s.extras for s in steps])
        )

    def field_names(self) -> tuple[str, ...]:
        """The per-state array fields (every field but ``vectorized``, ``kernel`` and ``extras``)."""
        return tuple(f.name for f in fields(self) if f.name not in ("vectorized", "kernel", "extras"))


def as_batch(theta: Any, hdot: Any, n: int) -> tuple[FloatArray, FloatArray]:
    """``theta`` as a finite (N, n) and ``hdot`` as a finite (N, 3) float array (a (3,) is repeated).

    Raises:
        InputTypeError: Not real numbers.
        ShapeError: ``theta`` is not (N, n) with N >= 1, or ``hdot`` is neither (3,) nor (N, 3).
        NonFiniteError: NaN or infinity in either.
    """
    th = real_array(theta, "theta", f"shape (N, {n}) rad")
    if th.ndim != 2 or th.shape[1] != n or th.shape[0] < 1:
        raise ShapeError(f"theta must have shape (N, {n}) rad with N >= 1, got shape {th.shape}")
    hd = real_array(hdot, "hdot", "shape (N, 3) or (3,) N m")
    if hd.shape == (3,):
        hd = np.broadcast_to(hd, (th.shape[0], 3))
    elif hd.shape != (th.shape[0], 3):
        raise ShapeError(f"hdot must have shape ({th.shape[0]}, 3) or (3,) N m, got shape {hd.shape}")
    check_finite(th, "theta")
    check_finite(hd, "hdot")
    return th, hd


def _is_many_states(theta: Any) -> bool:
    """Whether ``theta`` is a 2-D array of numbers (N states), for the hint to use ``rates_batch``."""
    if type(theta) is np.ndarray:  # the usual case: no conversion to ask
        return theta.ndim == 2
    try:
        return bool(np.ndim(theta) == 2)
    except (ValueError, TypeError):  # ragged or odd input: the usual checks name it
        return False


class NullMotion(ABC):
    """A null-motion term added to a law's torque-producing rates (``J null = 0``)."""

    #: The arrays the term is defined on, in words (``qpsteer laws`` prints it).
    applies_to: ClassVar[str] = "any array"

    def check_applies(self, n: int) -> None:  # noqa: B027 - the default term applies everywhere
        """Raise :class:`~qpsteer.errors.ParameterError` when the term is not defined on n free CMGs."""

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
    #: The arrays the law is defined on, in words, when no null term decides (``qpsteer laws``).
    base_applies_to: ClassVar[str] = "any array"

    @property
    def applies_to(self) -> str:
        """The arrays the law is defined on, in words: its own limit, else its null term's."""
        null = getattr(self, "null", None)
        if isinstance(null, NullMotion) and null.applies_to != "any array":
            return null.applies_to
        return self.base_applies_to

    def free_gimbals(self, array: CMGArray) -> int:
        """How many of ``array``'s gimbals the law steers (all; the QP law's ``locked=`` fewer)."""
        return array.n

    def check_applies(self, array: CMGArray) -> None:
        """Raise :class:`~qpsteer.errors.ParameterError` when the law is not defined on ``array``.

        The default asks the law's null term (``self.null``), if any, about the free gimbals; a law
        with a limit of its own (the extended Jacobian's n = 4) extends it. :func:`qpsteer.laws.applies`
        turns the error into the reason a command prints when it leaves the law out.
        """
        check_array(array)
        null = getattr(self, "null", None)
        if isinstance(null, NullMotion):
            null.check_applies(self.free_gimbals(array))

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
        if _is_many_states(theta):
            raise ShapeError(
                f"theta must have shape ({array.n},) rad for one step, got shape {np.shape(theta)}: "
                "for many states at once use law.rates_batch(array, theta, hdot)"
            )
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
            A :class:`~qpsteer.laws.protocol.StepBatch`. This default loops over the rows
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


@contextmanager
def previewing(law: SteeringLaw, preview: Callable[[float], Any] | None) -> Iterator[None]:
    """Give a law that plans ahead (one with ``set_preview``: ``qp-mpc``) the future request for a run.

    Inside the block ``law`` previews ``preview`` (``t -> (3,)`` N m); after it, whatever it had
    before. A law without ``set_preview``, or ``preview=None``, is left as it is.
    """
    set_preview = getattr(law, "set_preview", None)
    if preview is None or not callable(set_preview):
        yield
        return
    earlier = getattr(law, "preview", None)
    set_preview(preview)
    try:
        yield
    finally:
        set_preview(earlier)


class BatchedNull(ABC):
    """Mixin of a :class:`~qpsteer.laws.protocol.NullMotion` with a vectorised form (:meth:`compute_batch`).

    A law whose null term is not a BatchedNull (a user's own NullMotion) loops over the rows.
    """

    @abstractmethod
    def compute_batch(self, state: BatchState) -> tuple[FloatArray, FloatArray]:
        """Null rates (shape (n, N), rad/s) and the gain used (N,), for N states; row j equals ``compute``."""
