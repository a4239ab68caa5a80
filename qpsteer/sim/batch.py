r"""N sampled runs in lockstep: :func:`simulate_batch`, each run equal to ``simulate(..., method="sampled")``.

Per control interval the law is evaluated once for all live runs (``law.rates_batch``, vectorised
where the law has a batched form) and its rates are held, :math:`\theta_{k+1} = \theta_k + w_k
\dot\theta_k` (:math:`w_k = dt`, the last step ends at ``t_end``), exactly as the sampled method of
:func:`qpsteer.simulate`: the same time grid, stop rule (:func:`qpsteer.sim.sampled.blocked`),
statuses and messages. A run ends (is masked out of later evaluations) when its status becomes
``"singular"`` or ``"failed"``. Without ``keep_steps`` only the running per-run metrics
(:mod:`qpsteer.sim.batch_metrics`) are kept, never an (N, steps, n) array.

**Stateful laws** (``law.stateful``: DSEA, a QP law with ``accel_limit``) carry each run's previous
step, so each run gets its own deep copy of the law (reset before the run), and the copies are
evaluated run by run: correct, but with no batching gain. Timed laws (GSR, o-DSR) get each sample's
time t.

**Failures after t = 0** end runs ``"failed"`` as in :func:`qpsteer.simulate`: a law failure
(``ArithmeticError``, ``LinAlgError``, a qpsteer error) in the batched call is retried run by run,
and only the runs whose own evaluation fails end; a request callable that raises or returns a
value of the wrong shape ends every live run, a non-finite row of its value ends that row's run.
At t = 0 the same failures raise.
"""

from __future__ import annotations

import copy
import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._rows import row_abs_max, row_finite
from qpsteer._validate import FloatArray, check_finite, positive_number, real_array, reject_unknown
from qpsteer.errors import MethodError, ParameterError, ShapeError, UnknownNameError
from qpsteer.laws.protocol import SteeringLaw, Step, StepBatch
from qpsteer.maneuvers import Maneuver, check_grid
from qpsteer.model.array import CMGArray
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT
from qpsteer.sim.batch_metrics import DEFAULT_M_THRESHOLD, RunningMetrics
from qpsteer.sim.batch_requests import BatchHdot, BatchRequests
from qpsteer.sim.request import RequestFailed
from qpsteer.sim.sampled import LAW_FAILURES, ProgressFn, blocked
from qpsteer.sim.simulator import METHODS, TIME_TOL, law_evaluator, resolve_law, time_grid
from qpsteer.sim.trajectory_batch import TrajectoryBatch

__all__ = ["DEFAULT_M_THRESHOLD", "MAX_KEPT_SAMPLES", "TrajectoryBatch", "simulate_batch"]

#: The most run-samples ``keep_steps=True`` keeps (runs x samples; about 1.4 GB for 4 CMGs).
MAX_KEPT_SAMPLES = 10_000_000


def _subset(mask: np.ndarray, *arrays: Any) -> tuple[Any, ...]:
    """The rows ``mask`` of each array (the arrays themselves when every row is kept)."""
    return arrays if mask.all() else tuple(a[mask] for a in arrays)


def _theta0(th: FloatArray | None, requests: BatchRequests, n_runs: int, n: int) -> FloatArray:
    """The initial angles (N, n) rad from ``theta0`` (as a real array), or the maneuvers', or zeros."""
    if th is None:
        return np.zeros((n_runs, n)) if requests.theta0 is None else requests.theta0.copy()
    if th.shape == (n,):
        th = np.broadcast_to(th, (n_runs, n))
    if th.shape != (n_runs, n):
        raise ShapeError(f"theta0 must have shape ({n},) or ({n_runs}, {n}) rad, got shape {th.shape}")
    check_finite(th, "theta0")
    return np.array(th, dtype=float)


def _grids(t_end: FloatArray, dt: float) -> tuple[FloatArray, np.ndarray, np.ndarray, FloatArray]:
    """Per run: the time table row (G, S) s, its index (N,), last sample index (N,), last step (N,) s."""
    ends, which = np.unique(t_end, return_inverse=True)
    grids, lasts, finals = [], [], []
    for end in ends.tolist():
        grid, _ = time_grid(*check_grid(end, dt))
        final = grid[-1] - grid[-2]
        grids.append(grid)
        lasts.append(len(grid) - 1)
        finals.append(dt if abs(final - dt) <= TIME_TOL * dt else final)
    width = max(lasts) + 1
    table = np.array([g + [g[-1]] * (width - len(g)) for g in grids])
    which = which.reshape(-1)
    return table, which, np.array(lasts)[which], np.array(finals)[which]


def simulate_batch(
    array: CMGArray,
    law: SteeringLaw | str,
    hdot: BatchHdot,
    t_end: float | None = None,
    dt: float = 0.01,
    theta0: ArrayLike | None = None,
    method: str = "sampled",
    *,
    keep_steps: bool = False,
    rate_limit: float = DEFAULT_RATE_LIMIT,
    m_threshold: float = DEFAULT_M_THRESHOLD,
    max_rate: float = 100.0,
    progress: ProgressFn | None = None,
    **unknown: Any,
) -> TrajectoryBatch:
    """Simulate N sampled runs at once; run i equals ``simulate(array, law, hdot_i, ..., method="sampled")``.

    Args:
        array: The CMG array.
        law: A :class:`~qpsteer.laws.SteeringLaw` or a registered name (``"sr+null"``).
        hdot: The requests, N m: a constant of shape (N, 3) (or (3,) with ``theta0`` of shape
            (N, n): one request from N initial states), a callable ``t -> (N, 3)`` (checked at
            ``t = 0`` like :func:`qpsteer.simulate`'s), or a list of N
            :class:`~qpsteer.maneuvers.Maneuver` (each also supplies its run's ``theta0`` unless
            given, and its ``t_end`` when ``t_end`` is None; past a maneuver's end its request is zero).
        t_end: Final time, s, for every run; required unless ``hdot`` is a list of maneuvers.
        dt: Control interval, s (one law evaluation per run per ``dt``), for maneuvers too.
        theta0: Initial gimbal angles, rad: (n,) for every run or (N, n); default zeros.
        method: ``"sampled"`` (alias ``"zoh"``), the only method batched.
        keep_steps: Also keep every run's series (``t``, ``theta``, ``theta_dot``, ``h``, ``m``,
            ``hdot``, ``torque_error``): N x samples x (2 n + 8) floats, at most
            :data:`MAX_KEPT_SAMPLES` run-samples.
        rate_limit: The gimbal rate limit of ``reach_rate`` and ``time_over_limit``, rad/s (default
            :data:`~qpsteer.qp.limits.DEFAULT_RATE_LIMIT`, 2 rad/s, as in the problem files).
        m_threshold: The normalised measure ``m / h_ref^3`` below which ``reach_singular`` counts
            a state as singular (:data:`DEFAULT_M_THRESHOLD`).
        max_rate: Rates above this (rad/s) end a run ``"singular"``, as in :func:`qpsteer.simulate`.
        progress: Called as ``progress(t, t_end)`` (s) about 20 times as the runs advance, and at the end.
        **unknown: Rejected with :class:`~qpsteer.errors.UnknownKeywordError`.

    Returns:
        A :class:`~qpsteer.sim.trajectory_batch.TrajectoryBatch` (check ``status``: numerical trouble
        never raises).

    Raises:
        ShapeError, InputTypeError, NonFiniteError: Bad ``hdot`` or ``theta0`` (N = 0 included, a
            callable's value at ``t = 0``, mismatched N).
        SignatureError, TorqueRequestError: A callable ``hdot`` that cannot be called as ``hdot(t)``
            or raises at ``t = 0``.
        MagnitudeError: A request beyond the physical range (a maneuver segment's, or the law's
            check at ``t = 0``).
        ParameterError: ``t_end``, ``dt``, ``rate_limit``, ``m_threshold`` or ``max_rate`` not a
            finite number > 0, ``dt > t_end``, too many samples, a missing ``t_end``, a bad
            ``array``, ``law``, ``keep_steps`` or ``progress``, a single Maneuver as ``hdot``,
            more than :data:`MAX_KEPT_SAMPLES` run-samples kept.
        UnknownNameError: Unknown ``method`` or law name.
        MethodError: ``method="continuous"`` (batched runs are sampled only).
        UnknownKeywordError: A misspelled keyword.
    """
    reject_unknown(
        unknown, ["keep_steps", "rate_limit", "m_threshold", "max_rate", "progress"], "simulate_batch()"
    )
    if not isinstance(array, CMGArray):
        raise ParameterError(f"array must be a CMGArray, got {type(array).__name__}")
    if not isinstance(method, str) or method not in METHODS:
        raise UnknownNameError(f"unknown method {method!r}; valid: sampled, zoh")
    if METHODS[method] != "sampled":
        raise MethodError(
            f'simulate_batch runs the sampled method only, got method={method!r}; use method="sampled"'
        )
    steer = resolve_law(law)
    if not isinstance(keep_steps, (bool, np.bool_)):
        raise ParameterError(f"keep_steps must be True or False, got {keep_steps!r}")
    limit = positive_number(rate_limit, "rate_limit", "rad/s")
    threshold = positive_number(m_threshold, "m_threshold", "normalised m")
    cap = positive_number(max_rate, "max_rate", "rad/s")
    if progress is not None and not callable(progress):
        raise ParameterError(f"progress must be callable as progress(t, t_end) or None, got {progress!r}")
    if t_end is not None:
        t_end, dt = check_grid(t_end, dt)
    elif not (isinstance(hdot, (list, tuple)) and any(isinstance(x, Maneuver) for x in hdot)):
        raise ParameterError("t_end is required unless hdot is a list of Maneuvers")
    th = None if theta0 is None else real_array(theta0, "theta0", f"shape ({array.n},) or (N, {array.n}) rad")
    requests = BatchRequests(hdot, th.shape[0] if th is not None and th.ndim == 2 else None, t_end, array.n)
    n_runs = requests.n_runs
    th0 = _theta0(th, requests, n_runs, array.n)
    ends = requests.t_end if requests.t_end is not None else np.full(n_runs, t_end, dtype=float)
    dt = check_grid(float(ends.min()), dt)[1]
    wall = time.perf_counter()
    run = _Lockstep(array, steer, requests, th0, ends, dt, cap, bool(keep_steps))
    run.metrics = RunningMetrics(array, n_runs, limit, threshold, requests.constant)
    steer.reset()
    try:
        run.loop(progress)
    finally:
        steer.reset()
    return run.result(limit, threshold, time.perf_counter() - wall)


class _Lockstep:
    """The state of N runs advancing together: angles, outcomes, running metrics, optional series."""

    metrics: RunningMetrics

    def __init__(
        self,
        array: CMGArray,
        law: SteeringLaw,
        requests: BatchRequests,
        theta0: FloatArray,
        ends: FloatArray,
        dt: float,
        max_rate: float,
        keep: bool,
    ) -> None:
        n_runs, n = theta0.shape
        self.array, self.law, self.requests, self.dt, self.max_rate = array, law, requests, dt, max_rate
        self.ends = ends
        self.table, self.which, self.last, self.final = _grids(ends, dt)
        self.uniform = len(self.table) == 1  # every run on one time grid
        width = self.table.shape[1]
        if keep and n_runs * width > MAX_KEPT_SAMPLES:
            raise ParameterError(
                f"keep_steps=True would keep {n_runs:,} runs x {width:,} samples, more than MAX_KEPT_SAMPLES "
                f"= {MAX_KEPT_SAMPLES:,}: simulate fewer runs per call, or without keep_steps"
            )
        self.theta = theta0.copy()
        self.final_theta = theta0.copy()
        self.t_final = np.zeros(n_runs)
        self.n_samples = np.zeros(n_runs, dtype=np.int64)
        self.status = np.full(n_runs, "success", dtype=object)
        self.message = np.full(n_runs, "", dtype=object)
        self.error = np.full(n_runs, None, dtype=object)
        self.live = np.ones(n_runs, dtype=bool)
        self.vectorized = False
        self.kernel = "loop"
        self.copies: list[SteeringLaw] | None = None
        if law.stateful:
            self.copies = [copy.deepcopy(law) for _ in range(n_runs)]
            for c in self.copies:
                c.reset()
        self.series: dict[str, FloatArray] | None = None
        if keep:
            shapes = {"t": (), "theta": (n,), "theta_dot": (n,), "m": (), "hdot": (3,), "torque_error": (3,)}
            self.series = {k: np.zeros((n_runs, width, *v)) for k, v in shapes.items()}

    def end(self, rows: np.ndarray, status: str, messages: list[str], error: Any = None) -> None:
        """End the runs ``rows`` with ``status`` and one message each."""
        self.status[rows] = status
        text = np.empty(len(messages), dtype=object)
        text[:] = messages
        self.message[rows] = text
        if error is not None:
            self.error[rows] = error
        self.live[rows] = False

    def evaluate(self, idx: np.ndarray, hdot: FloatArray, t: float, k: int) -> tuple[np.ndarray, StepBatch]:
        """The law at the runs ``idx``: which of them it succeeded at (bool (K,)), and their steps.

        At ``k = 0`` a failure raises; later the runs whose own evaluation fails end ``"failed"``.
        """
        theta, n = self.theta[self.rows(idx)], self.array.n
        if self.copies is None:
            try:
                batch = self.law.rates_batch(self.array, theta, hdot, t)
                self.vectorized = batch.vectorized
                self.kernel = batch.kernel
                return np.ones(len(idx), dtype=bool), batch
            except TimeoutError:  # a time limit's alarm (qpsteer's RunTimeoutError too) is the caller's
                raise
            except LAW_FAILURES:
                if k == 0:
                    raise
            laws = [self.law] * len(idx)
        else:
            laws = [self.copies[i] for i in idx.tolist()]
        ok = np.ones(len(idx), dtype=bool)
        steps: list[Step] = []
        for j, steer in enumerate(laws):
            try:
                steps.append(law_evaluator(steer, self.array)(theta[j], np.ascontiguousarray(hdot[j]), t))
            except TimeoutError:
                raise
            except LAW_FAILURES as exc:
                if k == 0:
                    raise
                ok[j] = False
                why = f"law failed after t = {self.t_final[idx[j]]:.4f} s: {type(exc).__name__}: {exc}"
                self.end(idx[j : j + 1], "failed", [f"{self.law.name}: {why}"], exc)
        return ok, StepBatch.from_steps(steps, n, vectorized=False)

    def rows(self, idx: np.ndarray) -> np.ndarray | slice:
        """``idx`` (increasing run indices) as an index of the per-run arrays: a slice when it is every run.

        A slice reads and writes views; fancy indexing copies (80 us for (10,000, 4)), and most samples
        have every run live.
        """
        return slice(None) if len(idx) == len(self.live) else idx

    def sample(self, idx: np.ndarray, t: float, k: int) -> None:
        """Sample ``k`` at time ``t`` (s) of the live runs ``idx``: evaluate, record, stop or step."""
        name = self.law.name
        try:
            hdot, bad = (self.requests.first[self.rows(idx)], {}) if k == 0 else self.requests.at(t, idx)
        except RequestFailed as exc:
            self.end(idx, "failed", [f"{name}: {exc.error}"] * len(idx), exc.error)
            return
        for j, err in bad.items():
            self.end(idx[j : j + 1], "failed", [f"{name}: {err}"], err)
        if bad:
            good = ~np.isin(np.arange(len(idx)), list(bad))
            idx, hdot = idx[good], hdot[good]
        ok, batch = self.evaluate(idx, hdot, t, k)
        idx, hdot = _subset(ok, idx, hdot)
        theta, rates = self.theta[self.rows(idx)], batch.theta_dot
        peak = row_abs_max(rates)
        finite = np.isfinite(peak)
        if not finite.all():
            rates, peak = np.where(finite[:, None], rates, 0.0), np.where(finite, peak, 0.0)
        flagged = peak > self.max_rate
        if self.law.exact:
            flagged |= batch.singular
        reasons = {
            j: blocked(batch[j], self.law, self.max_rate) for j in np.flatnonzero(flagged & finite).tolist()
        }
        stops = np.zeros(len(idx), dtype=bool)
        if reasons:
            stops[[j for j, r in reasons.items() if r is not None]] = True
        # Non-finite rates end a run "failed" (as Trajectory packing does); a first sample keeps zeros.
        m, error = np.asarray(batch.m, dtype=float), batch.torque_error
        if k > 0 and not finite.all():
            self._record(t, k, *_subset(finite, idx, theta, hdot, rates, peak, m, error, stops))
        else:
            self._record(t, k, idx, theta, hdot, rates, peak, m, error, stops)
        if not finite.all():
            bad = idx[~finite]
            self.end(bad, "failed", [f"{name}: non-finite rates at t = {t:.4f} s"] * len(bad))
        if stops.any():
            why = [f"{name}: stopped at t = {t:.4f} s: {r}" for r in reasons.values() if r is not None]
            self.end(idx[stops], "singular", why)
        idx, theta, hdot, rates = _subset(finite & ~stops, idx, theta, hdot, rates)
        last = self.last[self.rows(idx)]
        done = last == k
        if done.any():
            ends = self.t_final[idx[done]].tolist()
            self.end(idx[done], "success", [f"{name}: reached t_end = {e:g} s" for e in ends])
            idx, theta, hdot, rates, last = _subset(~done, idx, theta, hdot, rates, last)
        self._step_angles(idx, theta, hdot, rates, last, t, k)

    def _step_angles(
        self,
        idx: np.ndarray,
        theta: FloatArray,
        hdot: FloatArray,
        rates: FloatArray,
        last: np.ndarray,
        t: float,
        k: int,
    ) -> None:
        """Hold ``rates`` over the runs' next step from sample ``k``; non-finite angles end a run."""
        if self.uniform:  # one time grid: every step is dt but the last, which is the same for all
            width = np.full(len(idx), self.dt if k + 1 < self.last[0] else self.final[0])
        else:
            width = np.where(k + 1 < last, self.dt, self.final[self.rows(idx)])
        new = theta + width[:, None] * rates
        broken = ~row_finite(new)
        if broken.any():
            name = self.law.name
            self.end(
                idx[broken],
                "failed",
                [f"{name}: non-finite gimbal angles at t = {t + w:.4f} s" for w in width[broken]],
            )
            new = np.where(broken[:, None], theta, new)
        self.theta[self.rows(idx)] = new
        self.metrics.advance(idx, width, hdot)

    def _record(
        self,
        t: float,
        k: int,
        idx: np.ndarray,
        theta: FloatArray,
        hdot: FloatArray,
        rates: FloatArray,
        peak: FloatArray,
        m: FloatArray,
        error: FloatArray,
        stops: np.ndarray,
    ) -> None:
        self.metrics.record(idx, t, theta, hdot, peak, m, error, stops)
        rows = self.rows(idx)
        self.final_theta[rows] = theta
        self.t_final[rows] = t
        self.n_samples[rows] = k + 1
        if self.series is not None:
            for name, value in (("t", t), ("theta", theta), ("theta_dot", rates), ("m", m), ("hdot", hdot),
                                ("torque_error", error)):  # fmt: skip
                self.series[name][idx, k] = value

    def loop(self, progress: ProgressFn | None) -> None:
        """Advance every run to its end; ``table[which[i]]`` is run i's time grid (s)."""
        table, which = self.table, self.which
        steps = table.shape[1]
        every = max(1, (steps - 1) // 20)
        t_end = float(self.ends.max())
        for k in range(steps):
            live = np.flatnonzero(self.live)
            if live.size == 0:
                break
            times = table[0, k : k + 1] if self.uniform else table[which[live], k]
            if self.uniform or times.min() == times.max():
                self.sample(live, float(times[0]), k)
            else:
                for t in np.unique(times).tolist():
                    self.sample(live[times == t], t, k)
            if progress is not None and k % every == 0:
                progress(float(times.max()), t_end)
        if progress is not None:
            progress(float(self.t_final.max()), t_end)

    def result(self, limit: float, threshold: float, wall: float) -> TrajectoryBatch:
        """The :class:`TrajectoryBatch` of the finished runs."""
        final_h = self.array.momentum(self.final_theta)
        series: dict[str, Any] = {}
        if self.series is not None:
            steps = self.series["t"].shape[1]
            pick = np.minimum(np.arange(steps)[None, :], np.maximum(self.n_samples - 1, 0)[:, None])
            for name, value in self.series.items():
                grab = pick.reshape(pick.shape + (1,) * (value.ndim - 2))
                series[name] = np.take_along_axis(value, grab, axis=1)
            theta = series["theta"]
            series["h"] = self.array.momentum(theta.reshape(-1, theta.shape[2])).reshape(*theta.shape[:2], 3)
        return TrajectoryBatch(
            status=self.status,
            message=self.message,
            final_theta=self.final_theta,
            final_h=final_h,
            t_final=self.t_final,
            final_momentum=np.linalg.norm(final_h, axis=1),
            n_samples=self.n_samples,
            error=self.error,
            law=self.law.name,
            rate_limit=limit,
            m_threshold=threshold,
            dt=self.dt,
            t_end=self.ends,
            vectorized=self.vectorized,
            kernel=self.kernel,
            wall_time=wall,
            **self.metrics.finish(),
            **series,
        )
