r"""Many states at once: :class:`StepBatch` and the input checks of ``law.rates_batch``.

``law.rates_batch(array, theta, hdot, t=0.0)`` evaluates a law at N states: ``theta`` of shape
(N, n) rad, ``hdot`` of shape (N, 3) or (3,) N m (one request for every state). The result has the
fields of :class:`~qpsteer.laws.Step`, each with a leading N axis, and row i equals
``law.rates(array, theta[i], hdot[i], t)``. A law without a vectorised form loops over the rows
(:attr:`StepBatch.vectorized` is then False); the laws that have one say so in their docstrings.

The vectorised laws share the kernels here: :func:`damped_step_batch` (the batched
:func:`~qpsteer.laws.base.damped_step`: the SR or pseudoinverse solve plus null motion),
:func:`finish_batch` (the torque error and the :class:`StepBatch`), :func:`sr_gain_batch` (the SR
schedule), :func:`check_request_batch` (the MagnitudeError check) and :class:`BatchedNull` (a
null-motion term with a vectorised form). They read the kinematics from
:class:`qpsteer.kinematics_batch.BatchState`.
"""

from __future__ import annotations

import os
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from qpsteer._validate import HDOT_MAX_RATIO, FloatArray, check_finite, check_request, real_array
from qpsteer.errors import ParameterError, ShapeError
from qpsteer.kinematics_batch import BatchState
from qpsteer.laws.batch_extras import concat_extras, row_extras, stack_extras

if TYPE_CHECKING:
    from qpsteer.array import CMGArray
    from qpsteer.laws.base import NullMotion, Step

__all__ = [
    "BatchState", "BatchedNull", "StepBatch", "as_batch", "check_request_batch", "damped_step_batch",
    "chunked", "damped_step_state", "finish_batch", "sr_gain_batch", "status_array",
]  # fmt: skip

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
        from qpsteer.laws.base import Step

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


class BatchedNull(ABC):
    """Mixin of a :class:`~qpsteer.laws.base.NullMotion` with a vectorised form (:meth:`compute_batch`).

    A law whose null term is not a BatchedNull (a user's own NullMotion) loops over the rows.
    """

    @abstractmethod
    def compute_batch(self, state: BatchState) -> tuple[FloatArray, FloatArray]:
        """Null rates (shape (n, N), rad/s) and the gain used (N,), for N states; row j equals ``compute``."""


def check_request_batch(hdot: FloatArray, h_ref: float) -> None:
    """Raise :class:`~qpsteer.errors.MagnitudeError` when some ``|hdot[j, i]| > HDOT_MAX_RATIO * h_ref``.

    The error is the one :func:`qpsteer._validate.check_request` raises for the largest request.

    Args:
        hdot: The torque requests, N m, shape (N, 3), finite.
        h_ref: The array's largest rotor momentum, N m s.
    """
    if max(float(np.max(hdot)), -float(np.min(hdot))) > HDOT_MAX_RATIO * h_ref:
        check_request(hdot[int(np.argmax(np.max(np.abs(hdot), axis=1)))].tolist(), h_ref)


def sr_gain_batch(m: FloatArray, k0: float, k_max: float, m_cr: float) -> FloatArray:
    """:func:`~qpsteer.laws.base.sr_gain` for measures m (N,): 0 above m_cr, else min(k0/m, k_max).

    ``fmin(k0 / m, k_max)`` (k_max at m = 0, where k0 / m is inf or NaN), without masks (a boolean
    assignment costs ten times a multiply): equal to ``sr_gain`` except where ``k0 / m`` rounds across
    k_max, where the two differ by 1 ulp.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.divide(k0, m)
    np.fmin(k, k_max, out=k)
    k *= m <= m_cr
    return k


#: Rows per pass of a vectorised law: a block's (4, CHUNK) float arrays (512 kB) stay in the CPU
#: cache; on 2 threads 16384 measured 10-20 % faster than 8192 (fewer numpy calls and GIL hand-offs)
#: and than 32768 (sr+null, N = 100,000).
CHUNK = 16384


def chunked(
    fn: Callable[[CMGArray, FloatArray, FloatArray, float], StepBatch],
    array: CMGArray,
    theta: FloatArray,
    hdot: FloatArray,
    t: float,
) -> StepBatch:
    """``fn(array, theta, hdot, t)`` over blocks of :data:`CHUNK` rows, the results stacked in order.

    ``fn`` must be a pure function of its arguments (it reads no law state that it changes): the
    blocks run on :data:`WORKERS` threads (numpy releases the GIL in its loops). Every row is
    computed from its own inputs only, so neither the blocks nor the threads change a number.

    Each block is copied into the outputs as soon as it is done, on its own thread: the copies run
    in parallel, the block is still in the cache, and its memory is freed for the next block (kept
    until the end, every block's arrays were fresh pages: this made sr+null 1.2 to 1.4 times faster).
    """
    N = theta.shape[0]
    if N <= CHUNK:
        one = fn(array, theta, hdot, t)
        return StepBatch(
            **{f: np.ascontiguousarray(getattr(one, f)) for f in one.field_names()},
            vectorized=one.vectorized,
            kernel=one.kernel,
            extras=one.extras,
        )
    starts = range(0, N, CHUNK)

    def block(i: int) -> StepBatch:
        return fn(array, theta[i : i + CHUNK], hdot[i : i + CHUNK], t)

    out: dict[str, np.ndarray] = {}
    lock = threading.Lock()

    def block_into(i: int) -> tuple[bool, str, int, dict[str, np.ndarray]]:
        """Evaluate block i and copy it into ``out`` (on the worker thread: the copies run in parallel)."""
        part = block(i)
        names = part.field_names()
        with lock:  # the first block to finish allocates the outputs
            if not out:
                out.update(
                    {f: np.empty((N, *getattr(part, f).shape[1:]), getattr(part, f).dtype) for f in names}
                )
        for f in names:
            value, dest = getattr(part, f), out[f][i : i + CHUNK]
            if value.ndim == 2 and not value.flags.c_contiguous:  # a transposed (n, CHUNK) block:
                for j in range(value.shape[1]):  # a column at a time reads it contiguously (2x faster)
                    dest[:, j] = value[:, j]
            else:
                dest[...] = value
        return part.vectorized, part.kernel, len(part), part.extras

    done = list(_pool().map(block_into, starts)) if WORKERS > 1 else [block_into(i) for i in starts]
    extras = concat_extras([(size, e) for _, _, size, e in done])
    return StepBatch(**out, vectorized=all(d[0] for d in done), kernel=done[0][1], extras=extras)


def _workers() -> int:
    """``QPSTEER_BATCH_THREADS`` if set (an integer >= 1), else the CPUs this process may use, at most 4."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    value = os.environ.get("QPSTEER_BATCH_THREADS", "")
    return max(1, int(value)) if value.strip().isdigit() else max(1, min(4, cpus))


#: Threads :func:`chunked` runs its blocks on: ``QPSTEER_BATCH_THREADS`` or the usable CPUs (at most
#: 4). Set it to 1 (the variable, or this attribute) in each process of a process pool or Dask
#: worker that already uses every core.
WORKERS = _workers()
_POOL: list[ThreadPoolExecutor] = []
_POOL_LOCK = threading.Lock()


def _pool() -> ThreadPoolExecutor:
    """The shared thread pool of :func:`chunked`, created on first use."""
    with _POOL_LOCK:
        if not _POOL:
            _POOL.append(ThreadPoolExecutor(WORKERS, thread_name_prefix="qpsteer-batch"))
        return _POOL[0]


def _forget_pool_after_fork() -> None:
    """In a forked child: the parent's pool threads do not exist there, so start a new pool on use.

    (Without this, a child forked after a batched call, a process pool's worker for instance,
    queued its blocks on threads that do not exist and waited for ever.)
    """
    global _POOL_LOCK
    _POOL_LOCK = threading.Lock()
    _POOL.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool_after_fork)


def status_array(size: int, status: str) -> np.ndarray:
    """An object array of ``size`` copies of ``status`` (``fill`` is ten times faster than ``np.full``)."""
    out = np.empty(size, dtype=object)
    out.fill(status)
    return out


def finish_batch(
    state: BatchState,
    hdot: FloatArray,
    particular: FloatArray,
    null: FloatArray,
    k: FloatArray | float,
    lam: FloatArray | float,
    singular: np.ndarray | bool,
    total: FloatArray | None = None,
    **values: Any,
) -> StepBatch:
    """Assemble a :class:`StepBatch` (the batched :func:`~qpsteer.laws.base.finish_step`).

    Args:
        state: The kinematics of the N states.
        hdot: The requests, N m, shape (N, 3).
        particular: Torque-producing rates, rad/s, shape (n, N).
        null: Null rates, rad/s, shape (n, N).
        k: The normalised weighting factor, per state (N,) or one value for all.
        lam: The null-motion gain, (N,) or one value.
        singular: Exactly singular Jacobian, bool (N,) or one value.
        total: The rates if not ``particular + null`` (a QP law's clipped solution), (n, N).
        **values: Further per-state fields (``status``, ``fallback``, ``iterations``, ...), (N,) each.

    The (N, n) fields are transposed views of the (n, N) inputs; :func:`chunked` makes them contiguous.
    """
    N = state.size
    x = particular + null if total is None else total
    j0, j1, j2 = state.apply(x)
    error = np.empty((N, 3))
    error[:, 0] = hdot[:, 0] - j0
    error[:, 1] = hdot[:, 1] - j1
    error[:, 2] = hdot[:, 2] - j2
    out: dict[str, Any] = {
        "theta_dot": x.T,
        "particular": particular.T,
        "null": null.T,
        "m": state.m,
        "k": np.broadcast_to(np.asarray(k, dtype=float), (N,)).copy(),
        "torque_error": error,
        "singular": np.broadcast_to(np.asarray(singular, dtype=bool), (N,)).copy(),
        "lam": np.broadcast_to(np.asarray(lam, dtype=float), (N,)).copy(),
        "fallback": np.zeros(N, dtype=bool),
        "status": status_array(N, "closed-form"),
        "iterations": np.zeros(N, dtype=np.int64),
        "solve_time": np.zeros(N),
        "bound_active": np.zeros(N, dtype=bool),
    }
    out.update(values)
    return StepBatch(**out, vectorized=True)


def damped_step_batch(
    array: CMGArray,
    theta: FloatArray,
    hdot: FloatArray,
    null: NullMotion | None,
    gain: Callable[[FloatArray], FloatArray] | None = None,
) -> StepBatch:
    r""":func:`~qpsteer.laws.base.damped_step` for N states: :math:`J^T (J J^T + k I)^{-1} \dot h` + null.

    Args:
        array: The CMG array.
        theta: Gimbal angles, rad, (N, n), validated.
        hdot: Requests, N m, (N, 3), validated.
        null: A :class:`BatchedNull` null term or None.
        gain: Maps the normalised measures (N,) to k (N,) (the SR schedule); None: k = 0, the
            pseudoinverse (the truncated SVD below ``PINV_SVD_SWITCH``, ``singular`` at exact ones).

    Raises:
        MagnitudeError: ``max |hdot_ji| > HDOT_MAX_RATIO * max(h0)`` for some state.
    """
    check_request_batch(hdot, array.h_ref)
    if null is not None and not isinstance(null, BatchedNull):
        raise ParameterError(f"{null!r} has no vectorised form (not a BatchedNull)")
    return damped_step_state(BatchState(array, theta), hdot, null, gain)


def damped_step_state(
    state: BatchState,
    hdot: FloatArray,
    null: BatchedNull | NullMotion | None,
    gain: Callable[[FloatArray], FloatArray] | None = None,
    k: FloatArray | None = None,
) -> StepBatch:
    """The step of :func:`damped_step_batch` on given kinematics (of either trig), no state redone.

    Args:
        state: The kinematics of the N states.
        hdot: Requests, N m, (N, 3), validated.
        null: A :class:`BatchedNull` null term or None.
        gain: As in :func:`damped_step_batch`.
        k: ``gain(m / h_ref^3)`` if already computed (N,).
    """
    if k is None:
        k = np.zeros(state.size) if gain is None else gain(state.m / state.scale3)
    h_ref = state.array.h_ref
    b = (hdot[:, 0], hdot[:, 1], hdot[:, 2])
    particular, singular = state.solve(b, k * (h_ref * h_ref))
    if null is None:
        null_rates, lam = np.zeros_like(particular), np.zeros(state.size)
    else:
        null_rates, lam = null.compute_batch(state)  # type: ignore[union-attr]
    return finish_batch(state, hdot, particular, null_rates, k, lam, singular)
