r"""The QP laws at N states at once: :func:`qp_step_batch`, what ``QPSteering.rates_batch`` runs.

Each row poses the box QP of :func:`qpsteer.qp.sr_qp` that :class:`~qpsteer.laws.QPSteering` poses
at one state (:math:`P = J^T J + (k + \varepsilon) I`, :math:`q = -J^T \dot h - (k + \varepsilon)
x_{ref}`, the law's box), and answers it as the per-call law does, vectorised over the rows:

1. **Box inactive.** The closed-form SR (+ null) rates with :math:`k + \varepsilon`, from
   :class:`~qpsteer.model.kinematics_batch.BatchState`; where they lie in the box they are the optimum:
   ``status`` is the law's ``BOX_INACTIVE``, ``iterations`` 0, as per call.
2. **Box active.** The other rows' QPs are solved exactly together by
   :func:`qpsteer.qp.active_set_batch.solve_exact_batch` (the bounds the closed form violates are the
   first working set): ``status`` is :data:`BATCH_EXACT`, ``iterations`` the active-set
   iterations of the row, ``solve_time`` the batched solve's wall time divided by the number of
   rows it solved, ``fallback`` False (the exact solve does not fail on these positive-definite
   QPs), ``bound_active`` as per call. A box with no free gimbal is answered as per call
   (the law's ``ZERO_WIDTH_BOX``). The per-call law's backend answer is refined to this same exact
   minimiser, so the rates agree to round-off times the QP's conditioning.
3. **Per call.** Rows whose request lies outside 1e-3..1e3 N m (the per-call law divides those by a
   power of two and may take its nearly-linear-program path) are passed to the per-call step; so
   is the whole batch for a law with a torque-error weight ``weights=``, ``gimbal_weights=``,
   failed gimbals ``locked=`` (the schedule on the free gimbals) or a null term without a
   vectorised form (``StepBatch.vectorized`` is then False). The box and its tolerance are the
   law's own for this step (a :class:`BatchBox` the law passes in), so ``hold=`` and ``bounds=``
   are vectorised.

**State.** This module reads no law: :meth:`QPSteering._step_batch` passes the values of one step
(:class:`BatchBox`, the SR schedule, the null term) and a function for the per-call rows, and
keeps its own state as it was: with ``accel_limit`` every row's box is the one around the previous
rates of the last :meth:`rates` call (the same for every row), and no row's rates become another
row's previous rates. (A per-call row may warm-start or reset the backend's workspace, which
changes no answer: the backends' answers are verified or refined to the exact minimiser.)
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.laws.batch import finish_batch, status_array
from qpsteer.laws.batch_extras import set_rows
from qpsteer.laws.protocol import NullMotion, Step, StepBatch
from qpsteer.laws.schedules import sr_gain_batch
from qpsteer.model.kinematics_batch import BatchState
from qpsteer.qp.active_set_batch import solve_exact_columns
from qpsteer.qp.problem import K_FLOOR, sr_terms
from qpsteer.qp.tolerances import MODERATE_REQUEST

if TYPE_CHECKING:
    from qpsteer.model.array import CMGArray

__all__ = ["BATCH_EXACT", "BatchBox", "qp_step_batch"]

#: ``StepBatch.status`` of a row whose box is active, solved by the batched exact active set.
BATCH_EXACT = "exact (batched active set)"

#: Per-call steps of some rows: ``(theta (M, n), hdot (M, 3)) -> M Steps``, each from the law's state.
PerCall = Callable[[FloatArray, FloatArray], list[Step]]


class BatchBox(NamedTuple):
    """The law's box for this step, the same for every row.

    Attributes:
        lb, ub: Bounds, rad/s, shape (n,).
        d: The half-width when the box is ``[-d, d]^n`` (its margins from ``|x|``), else 0.
        active_tol: Rates within this of a bound count as on it (``Step.bound_active``), rad/s.
    """

    lb: FloatArray
    ub: FloatArray
    d: float
    active_tol: float


def qp_step_batch(
    array: CMGArray,
    theta: FloatArray,
    hdot: FloatArray,
    box: BatchBox,
    schedule: tuple[float, float, float],
    null: NullMotion | None,
    per_call: PerCall,
    statuses: tuple[str, str],
) -> StepBatch:
    """N steps of the QP law from validated inputs (see the module docstring).

    Args:
        array: The CMG array.
        theta: Gimbal angles, rad, (N, n).
        hdot: Requests, N m, (N, 3).
        box: The law's box for this step.
        schedule: The SR schedule ``(k0, k_max, m_cr)``.
        null: The null preference (a :class:`~qpsteer.laws.protocol.BatchedNull`) or None.
        per_call: The law's per-call steps, for the rows this module does not vectorise.
        statuses: The law's status of a closed-form row and of a box of zero width
            (``qpsteer.laws.qp.BOX_INACTIVE``, ``qpsteer.laws.qp.ZERO_WIDTH_BOX``).
    """
    box_inactive, zero_width = statuses
    n, N = array.n, theta.shape[0]
    lb0, ub0, d, active_tol = box
    state = BatchState(array, theta)
    h2 = array.h_ref**2
    k_n = sr_gain_batch(state.m / state.scale3, *schedule)
    k = k_n * h2
    if null is None:
        xr, lam = np.zeros((n, N)), np.zeros(N)
    else:
        xr, lam = null.compute_batch(state)  # type: ignore[attr-defined]
    peak = np.max(np.abs(hdot), axis=1)
    moderate = (peak >= MODERATE_REQUEST[0]) & (peak <= MODERATE_REQUEST[1])
    b = (hdot[:, 0], hdot[:, 1], hdot[:, 2])
    part = state.solve_damped(b, k + K_FLOOR * h2)
    x = part + xr
    lb, ub = lb0[:, None], ub0[:, None]
    inside = (
        d - np.max(np.abs(x), axis=0) if d else np.minimum(np.min(x - lb, axis=0), np.min(ub - x, axis=0))
    )
    closed = moderate & (inside >= 0.0)
    total, null_rates = x.copy(), xr.copy()
    status = status_array(N, box_inactive)
    iterations = np.zeros(N, dtype=np.int64)
    solve_time = np.zeros(N)
    rows = np.flatnonzero(moderate & ~closed)
    if rows.size:
        t0 = time.perf_counter()
        if np.all(lb0 == ub0):
            xs = np.broadcast_to(lb0, (rows.size, n)).copy()
            status[rows] = zero_width
        else:
            Pl, ql = sr_terms(
                [r[:, rows] for r in state.rows], hdot[rows].T, k[rows] + K_FLOOR * h2, xr[:, rows]
            )
            P, q = np.array(Pl), np.array(ql)  # (n, n, M) and (n, M): rows last
            xc = x[:, rows]
            hint = np.where(xc > ub, 1.0, np.where(xc < lb, -1.0, 0.0))
            M = rows.size
            lbc, ubc = np.repeat(lb, M, axis=1), np.repeat(ub, M, axis=1)
            xs_cols, iterations[rows], _ = solve_exact_columns(P, q, lbc, ubc, hint)
            xs = xs_cols.T
            status[rows] = BATCH_EXACT
        solve_time[rows] = (time.perf_counter() - t0) / rows.size
        total[:, rows] = xs.T
        null_rates[:, rows] = _null_part(state, rows, xs.T)
        part[:, rows] = total[:, rows] - null_rates[:, rows]
    xa = total
    inside_all = (
        d - np.max(np.abs(xa), axis=0) if d else np.minimum(np.min(xa - lb, axis=0), np.min(ub - xa, axis=0))
    )
    out = finish_batch(
        state, hdot, part, null_rates, k_n, lam, False, total=total, status=status, iterations=iterations,
        solve_time=solve_time, bound_active=inside_all <= active_tol,
        extras={"refine_iterations": np.zeros(N, dtype=np.int64)},  # exact or closed form: no refinement
    )  # fmt: skip
    other = np.flatnonzero(~moderate)
    if other.size:
        _fill(out, other, per_call(theta[other], hdot[other]))
    fields: dict[str, Any] = {f: np.ascontiguousarray(getattr(out, f)) for f in out.field_names()}
    return StepBatch(**fields, vectorized=True, extras=out.extras)


def _null_part(state: BatchState, rows: np.ndarray, x: FloatArray) -> FloatArray:
    """:meth:`BatchState.null_part` of rates ``x`` (n, len(rows)) at the states ``rows``."""
    sub = BatchState(state.array, state.theta[rows])
    return sub.null_part(x)


def _fill(out: StepBatch, rows: np.ndarray, steps: list[Any]) -> None:
    """Write per-call :class:`~qpsteer.laws.Step` results into the rows ``rows`` of ``out``."""
    for f in out.field_names():
        column = getattr(out, f)
        for r, s in zip(rows.tolist(), steps):
            column[r] = getattr(s, f)
    set_rows(out.extras, len(out), rows, [s.extras for s in steps])
