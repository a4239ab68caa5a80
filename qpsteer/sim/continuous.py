r"""The continuous method of :func:`qpsteer.simulate`: the law inside scipy's adaptive DOP853.

A step ends at every output time, so each output sample is a step's end, where DOP853 has already
evaluated the law (its first-same-as-last stage): the sample records that evaluation. Each
constant-torque segment of a maneuver is integrated separately from its start state, however
short: a segment shorter than the time tolerance (``1e-9 dt``) is one explicit Euler step, whose
error (of order its length squared) is far below the integrator's.

A run that spends too many law evaluations is ``"failed"`` as stalled (chattering or
discontinuous rates): more than :data:`STALL_EVALUATIONS` inside one output interval, or more than
:data:`EVALUATIONS_PER_DT` per output interval on average over the run. Either way the samples
computed before the stall are kept.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.laws.protocol import SteeringLaw, Step
from qpsteer.sim.request import Request, RequestFailed
from qpsteer.sim.sampled import LAW_FAILURES, Evaluate, ProgressFn, Run, blocked, law_failed

__all__ = ["EVALUATIONS_PER_DT", "STALL_EVALUATIONS", "Evaluate", "run_continuous"]

#: Law evaluations allowed per output interval, on average over the run, before it is "failed".
EVALUATIONS_PER_DT = 500
#: Law evaluations allowed inside any one output interval before the run is "failed" as stalled.
#: The paper runs (every comparison law on the three maneuvers) need at most 432; DOP853 spends 12
#: per step, so this allows about 250 steps inside one interval.
STALL_EVALUATIONS = 3000
#: Machine epsilon: a stop time is located to ``4 eps`` relative, as scipy locates events.
_EPS = float(np.finfo(float).eps)


class _Stalled(Exception):
    """The integrator used up an evaluation budget (chattering or discontinuous rates)."""

    def __init__(self, t: float, why: str) -> None:
        super().__init__(t, why)
        self.t = t
        self.why = why


class _Budget:
    """Counts law evaluations: per output interval and over the run."""

    def __init__(self, intervals: int) -> None:
        self.left = EVALUATIONS_PER_DT * intervals
        self.interval = 0
        self.peak = 0

    def spend(self, t: float) -> None:
        self.left -= 1
        self.interval += 1
        if self.interval > STALL_EVALUATIONS:
            raise _Stalled(t, f"more than {STALL_EVALUATIONS} law evaluations inside one output interval")
        if self.left < 0:
            raise _Stalled(t, f"more than {EVALUATIONS_PER_DT} law evaluations per dt on average")

    def output(self) -> None:
        """An output time was reached: a new interval starts."""
        self.peak = max(self.peak, self.interval)
        self.interval = 0


@dataclass
class _Continuous:
    """One continuous run's fixed inputs; :meth:`run` integrates it."""

    evaluate: Evaluate
    law: SteeringLaw
    request: Request
    grid: list[float]
    tol: float
    max_rate: float
    rtol: float
    atol: float
    progress: ProgressFn | None

    def run(self, theta0: FloatArray) -> Run:
        grid, tol, request = self.grid, self.tol, self.request
        t_end = grid[-1]
        edges = [0.0, *(request.breaks or []), t_end]
        run = Run()
        counts = run.meta
        counts["integrator_evaluations"] = counts["integrator_steps"] = 0
        budget = _Budget(len(grid) + len(edges))
        # The first evaluation is outside the error handling: a law that fails at t = 0 raises.
        y, hd = theta0, request.first
        start = self.evaluate(y, hd, 0.0)
        run.add(0.0, y, hd, start)
        k = 1  # the next output time, grid[k]; grid[-1] = t_end is the last segment's end
        name = self.law.name
        try:
            for i, (a, b) in enumerate(itertools.pairwise(edges)):
                if i > 0:
                    hd = request.at(a)
                    start = self.evaluate(y, hd, a)
                reason = blocked(start, self.law, self.max_rate)
                # An output at a segment's start (a breakpoint on the grid) is this evaluation.
                if i > 0 and (reason is not None or (k < len(grid) - 1 and grid[k] <= a + tol)):
                    run.add(a, y, hd, start)
                    k += 1 if grid[k] <= a + tol else 0
                    budget.output()
                if reason is not None:
                    return run.end("singular", f"{name}: stopped at t = {a:.4f} s: {reason}")
                j = k
                while j < len(grid) - 1 and grid[j] < b - tol:
                    j += 1
                end = self._segment(run, budget, a, b, y, hd, start, grid[k:j])
                if isinstance(end, Run):
                    return end
                y, hd, step = end
                k = j
                if b == t_end and (stopped := self._last_output(run, y, hd, step)) is not None:
                    return stopped
        except _Stalled as stall:
            message = f"{name}: integrator stalled near t = {stall.t:.4f} s ({stall.why}: chattering rates?)"
            counts["stalled_at"] = float(stall.t)
            return run.end("failed", message)
        except RequestFailed as exc:
            return run.end("failed", f"{name}: {exc.error}", exc.error)
        except TimeoutError:  # a time limit's alarm (qpsteer's RunTimeoutError too) is the caller's
            raise
        except LAW_FAILURES as exc:
            return law_failed(run, name, exc)
        finally:
            counts["max_interval_evaluations"] = max(budget.peak, budget.interval)
        return run.end("success", f"{name}: reached t_end = {t_end:g} s")

    def _last_output(self, run: Run, y: FloatArray, hd: FloatArray, step: Step) -> Run | None:
        """Record the sample at t_end (the law evaluated again if the request changes there).

        Returns the ended run if the law is blocked there, else None.
        """
        t_end = self.grid[-1]
        hd_out = self.request.at(t_end)
        if hd_out is not hd and not np.array_equal(hd_out, hd):
            step = self.evaluate(y, hd_out, t_end)
        run.add(t_end, y, hd_out, step)
        reason = blocked(step, self.law, self.max_rate)
        if reason is None:
            return None
        return run.end("singular", f"{self.law.name}: stopped at t = {t_end:.4f} s: {reason}")

    def _segment(
        self,
        run: Run,
        budget: _Budget,
        a: float,
        b: float,
        y: FloatArray,
        hd_a: FloatArray,
        start: Step,
        outputs: list[float],
    ) -> tuple[FloatArray, FloatArray, Step] | Run:
        """Integrate ``[a, b]`` from ``(y, start)``, recording the ``outputs`` inside it.

        Returns the state at ``b`` with the request and the Step of its latest evaluation there, or
        the ended run when the law became blocked.
        """
        request, evaluate, tol = self.request, self.evaluate, self.tol
        if b - a <= tol:
            y_b = y + (b - a) * start.theta_dot
            return y_b, hd_a, evaluate(y_b, hd_a, b)
        # A maneuver's request is constant on [a, b); a callable is sampled at t.
        seg_hd = hd_a if request.breaks is not None else None
        # (theta, hdot, Step, t) of the latest evaluation; DOP853's first one, at (a, y), is ``start``.
        last: list[tuple[FloatArray, FloatArray, Step, float]] = [(y, hd_a, start, a)]
        timed = self.law.timed

        def rhs(t: float, th: FloatArray) -> FloatArray:
            hd = seg_hd if seg_hd is not None else request.at(t)
            prev_th, prev_hd, prev, prev_t = last[0]
            if (
                th is prev_th
                and (hd is prev_hd or np.array_equal(hd, prev_hd))
                and (not timed or t == prev_t)
            ):
                return prev.theta_dot
            budget.spend(t)
            step = evaluate(th, hd, t)
            last[0] = (th, hd, step, t)
            return step.theta_dot

        from scipy.integrate import DOP853  # on first use: scipy.integrate is most of import qpsteer

        solver = DOP853(rhs, a, y, outputs[0] if outputs else b, rtol=self.rtol, atol=self.atol)
        every = max(1, len(self.grid) // 20)
        try:
            for target in [*outputs, b]:
                solver.t_bound, solver.status = target, "running"
                # scipy shortens the step that would pass t_bound so that it ends there exactly.
                while solver.status == "running" and target - solver.t > tol:
                    message = solver.step()
                    run.meta["integrator_steps"] += 1
                    if solver.status == "failed":
                        return run.end("failed", f"{self.law.name}: integrator failed: {message}")
                    th, hd, step, t_last = last[0]
                    if th is not solver.y or (timed and t_last != solver.t):
                        # DOP853 evaluates f(t_new, y_new) last (its first-same-as-last stage).
                        hd = seg_hd if seg_hd is not None else request.at(solver.t)
                        step = evaluate(solver.y, hd, solver.t)
                        last[0] = (solver.y, hd, step, solver.t)
                    if blocked(step, self.law, self.max_rate) is not None:
                        return self._stop(run, solver, step, seg_hd)
                if target < b:
                    th, hd, step, _ = last[0]
                    hd_out = request.at(solver.t)
                    if hd_out is not hd and not np.array_equal(hd_out, hd):
                        step = evaluate(th, hd_out, solver.t)
                    run.add(solver.t, th, hd_out, step)
                    budget.output()
                    if self.progress is not None and len(run.ts) % every == 0:
                        self.progress(solver.t, self.grid[-1])
        finally:
            run.meta["integrator_evaluations"] += solver.nfev
        th, hd, step, _ = last[0]
        if solver.t < b:  # the last step ended within the time tolerance of b: an Euler step to b
            th = th + (b - solver.t) * step.theta_dot
            step = evaluate(th, hd, b)
        return th, hd, step

    def _stop(self, run: Run, solver: Any, blocked_step: Step, seg_hd: FloatArray | None) -> Run:
        """End the run at the first blocked state of the solver's last step.

        The law was not blocked at the step's start and is at its end (``blocked_step``): bisect on
        the step's dense output, to the resolution of scipy's event location (``4 eps`` relative).
        """
        request, law = self.request, self.law
        dense = solver.dense_output()
        lo, hi = solver.t_old, solver.t
        th_hi, step_hi = solver.y, blocked_step
        hd_hi = seg_hd if seg_hd is not None else request.at(hi)
        while hi - lo > 4.0 * _EPS * (1.0 + abs(hi)):
            mid = 0.5 * (lo + hi)
            if not lo < mid < hi:
                break
            th = np.asarray(dense(mid))
            hd = seg_hd if seg_hd is not None else request.at(mid)
            step = self.evaluate(th, hd, mid)
            if blocked(step, law, self.max_rate) is None:
                lo = mid
            else:
                hi, th_hi, hd_hi, step_hi = mid, th, hd, step
        run.add(hi, th_hi, hd_hi, step_hi)
        why = blocked(step_hi, law, self.max_rate)
        return run.end("singular", f"{law.name}: stopped at t = {hi:.4f} s: {why}")


def run_continuous(
    evaluate: Evaluate,
    law: SteeringLaw,
    request: Request,
    grid: list[float],
    tol: float,
    theta0: FloatArray,
    max_rate: float,
    rtol: float,
    atol: float,
    progress: ProgressFn | None,
) -> Run:
    """Integrate from ``theta0`` (rad) with an output at every ``grid`` time (s, ``grid[-1] = t_end``).

    Args:
        evaluate: The law on checked inputs.
        law: The law (its name, ``exact`` flag).
        request: The torque request.
        grid: Output times, s: ``0, dt, 2 dt, ...`` and ``t_end`` last.
        tol: Output times closer than this (s) to a segment's ends count as those ends.
        theta0: Initial gimbal angles, rad.
        max_rate: Rates above this (rad/s) end the run as ``"singular"``.
        rtol: Relative tolerance of DOP853.
        atol: Absolute tolerance of DOP853, rad.
        progress: Called as ``progress(t, t_end)`` about 20 times.
    """
    return _Continuous(evaluate, law, request, grid, tol, max_rate, rtol, atol, progress).run(theta0)
