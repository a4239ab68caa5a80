r"""The shared kernels of the vectorised laws: N states at once.

``law.rates_batch`` (:class:`~qpsteer.laws.protocol.SteeringLaw`) returns a
:class:`~qpsteer.laws.protocol.StepBatch`. The vectorised laws share the kernels here:
:func:`damped_step_batch` (the batched :func:`~qpsteer.laws.base.damped_step`: the SR or
pseudoinverse solve plus null motion), :func:`finish_batch` (the torque error and the
:class:`~qpsteer.laws.protocol.StepBatch`), :func:`~qpsteer.laws.schedules.sr_gain_batch` (the SR schedule),
:func:`check_request_batch` (the MagnitudeError check) and :func:`chunked` (blocks of rows over
threads). They read the kinematics from :class:`qpsteer.model.kinematics_batch.BatchState`.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any

import numpy as np

from qpsteer._validate import HDOT_MAX_RATIO, FloatArray, check_request
from qpsteer.errors import ParameterError
from qpsteer.laws.batch_extras import concat_extras
from qpsteer.laws.protocol import BatchedNull, NullMotion, StepBatch
from qpsteer.model.kinematics_batch import BatchState

if TYPE_CHECKING:
    from qpsteer.model.array import CMGArray

__all__ = [
    "CHUNK", "WORKERS", "check_request_batch", "chunked", "damped_step_batch", "damped_step_state",
    "finish_batch", "status_array",
]  # fmt: skip


def check_request_batch(hdot: FloatArray, h_ref: float) -> None:
    """Raise :class:`~qpsteer.errors.MagnitudeError` when some ``|hdot[j, i]| > HDOT_MAX_RATIO * h_ref``.

    The error is the one :func:`qpsteer._validate.check_request` raises for the largest request.

    Args:
        hdot: The torque requests, N m, shape (N, 3), finite.
        h_ref: The array's largest rotor momentum, N m s.
    """
    if max(float(np.max(hdot)), -float(np.min(hdot))) > HDOT_MAX_RATIO * h_ref:
        check_request(hdot[int(np.argmax(np.max(np.abs(hdot), axis=1)))].tolist(), h_ref)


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
