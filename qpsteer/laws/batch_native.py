"""The damped step of N states on the compiled kernel of :mod:`qpsteer.native`: :func:`native_damped_step`.

``mp``, ``sr``, ``null`` and ``sr+null`` (and ``null:normalized``, ``sr+null:normalized``) call it
before their numpy path. It returns None (the law then runs numpy) when the kernel is unavailable or
the law is not one it computes: a weighted SR inverse, a null term other than
:class:`~qpsteer.laws.null.NondirectionalNull`, or more CMGs than the kernel takes.

The rows are split over the threads of :func:`qpsteer.laws.batch.chunked` (``WORKERS``); the kernel
releases the GIL, so they run in parallel. The rows the kernel flags (the truncated-SVD solve of
``mp`` and ``null`` within ``PINV_SVD_SWITCH`` of a singular state, and the unit null vector at
``m <= M_FLOOR``) are recomputed by the law's numpy block and written over, so every row is the
numpy row.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from qpsteer import native
from qpsteer._validate import FloatArray
from qpsteer.laws import batch
from qpsteer.laws.batch import check_request_batch, status_array
from qpsteer.laws.null import M_FLOOR, NondirectionalNull
from qpsteer.laws.protocol import StepBatch
from qpsteer.model.kinematics import PINV_SVD_SWITCH

if TYPE_CHECKING:
    from qpsteer.laws.protocol import NullMotion
    from qpsteer.model.array import CMGArray

__all__ = ["MIN_ROWS_PER_THREAD", "native_damped_step"]

#: A batch is split over threads only in parts of at least this many rows (a thread hand-off costs
#: about as much as a few thousand rows).
MIN_ROWS_PER_THREAD = 4096

Block = Callable[["CMGArray", FloatArray, FloatArray, float], StepBatch]


def _null_args(null: NullMotion | None, n: int) -> tuple[int, float, float, float] | None:
    """The kernel's null-motion arguments, or None if it does not compute this null term."""
    if null is None:
        return (0, 0.0, 0.0, M_FLOOR)
    if type(null) is NondirectionalNull and n == 4:
        return (2 if null.normalize else 1, null.lam_max, null.m_low, M_FLOOR)
    return None


def native_damped_step(
    array: CMGArray,
    theta: FloatArray,
    hdot: FloatArray,
    t: float,
    null: NullMotion | None,
    schedule: tuple[float, float, float] | None,
    block: Block,
) -> StepBatch | None:
    """The damped step of every row on the compiled kernel, or None if the law must run numpy.

    Args:
        array: The CMG array.
        theta: Gimbal angles, rad, (N, n), validated.
        hdot: Requests, N m, (N, 3), validated.
        t: Time, s (passed to ``block``).
        null: The law's null term (None or a NondirectionalNull).
        schedule: ``(k0, k_max, m_cr)`` of the SR schedule, or None for k = 0 (the pseudoinverse).
        block: The law's numpy block, run on the rows the kernel flags.

    Raises:
        MagnitudeError: ``max |hdot_ji| > HDOT_MAX_RATIO * max(h0)`` for some state.
    """
    kernel = native.damped_kernel()
    null_args = _null_args(null, array.n)
    if kernel is None or null_args is None or array.n > kernel.maxn:
        return None
    check_request_batch(hdot, array.h_ref)
    N, n = theta.shape
    th = np.ascontiguousarray(theta, dtype=float)
    hd = np.ascontiguousarray(hdot, dtype=float)
    R, T = (np.ascontiguousarray(np.array(x, dtype=float).reshape(3, n)) for x in array.float_rows)
    h_ref = array.h_ref
    scale3 = h_ref**3
    geometry = (R, T, scale3, h_ref * h_ref, PINV_SVD_SWITCH * scale3)
    sched = (0, 0.0, 0.0, 0.0) if schedule is None else (1, *schedule)
    out_c = kernel.outputs(N, n)
    run = kernel.prepare(geometry, th, hd, sched, null_args, out_c)
    parts = max(1, min(batch.WORKERS, N // MIN_ROWS_PER_THREAD))
    ranges = [range(N * i // parts, N * (i + 1) // parts) for i in range(parts)]
    others = [batch._pool().submit(run, rows) for rows in ranges[1:]]
    run(ranges[0])  # the first part on the calling thread: one hand-off fewer
    for future in others:
        future.result()
    _, theta_dot, particular, null_rates, m, k, lam, error, redo = out_c
    out: dict[str, Any] = {
        "theta_dot": theta_dot, "particular": particular, "null": null_rates, "m": m, "k": k,
        "torque_error": error, "singular": np.zeros(N, dtype=bool), "lam": lam,
        "fallback": np.zeros(N, dtype=bool), "status": status_array(N, "closed-form"),
        "iterations": np.zeros(N, dtype=np.int64), "solve_time": np.zeros(N),
        "bound_active": np.zeros(N, dtype=bool),
    }  # fmt: skip
    again = np.flatnonzero(redo)
    if again.size:
        sub = block(array, th[again], hd[again], t)
        for name in sub.field_names():
            out[name][again] = getattr(sub, name)
    return StepBatch(**out, vectorized=True, kernel="c")
