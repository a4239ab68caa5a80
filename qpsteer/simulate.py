r"""Integrate the gimbal kinematics :math:`\dot\theta = \mathrm{law}(\theta, \dot h(t))` under a law.

Two methods (``method=``):

``"continuous"`` (alias ``"dop853"``)
    The paper's set-up: the law is evaluated continuously inside an adaptive high-order
    Runge-Kutta integrator (scipy's DOP853 standing in for IMSL's Runge-Kutta-Verner 5(6) DIVPRK).
    A step ends at every output time (every ``dt``), so no step is longer than ``dt`` and each
    output sample is a step's end, where the integrator has already evaluated the law (its last
    stage): the recorded rates are that evaluation, not a second one at an interpolated state.
    Each constant-torque segment of a :class:`~qpsteer.maneuvers.Maneuver` is integrated
    separately, so the switch is exact. A law whose rates depend on the previous step
    (``law.stateful``, e.g. an acceleration limit) is refused: inside Runge-Kutta stages its
    "previous step" would be another stage.
``"sampled"`` (alias ``"zoh"``)
    A flight computer's set-up: the law is evaluated once per ``dt`` and its rates are held
    (zero-order hold), so :math:`\theta_{k+1} = \theta_k + \Delta t\, \dot\theta_k` exactly.

Like ``scipy.integrate.solve_ivp``, numerical trouble does not raise: the :class:`Trajectory` ends
early with ``status`` and ``message``. A run ends with ``status = "singular"`` when the law reaches a
state it cannot leave: the rates exceed ``max_rate`` (the pseudoinverse approaching a singular state
whose singular direction is along the request) or an exact law meets an exactly singular Jacobian
that blocks the request. No NaN or inf is ever stored in a Trajectory.

The inputs (``theta0``, the request) are checked once per call, and the law is called on its
validated path (its ``_step``, what :meth:`~qpsteer.laws.SteeringLaw.rates` calls after checking
its inputs). The diagnostics (:math:`\nabla m`, the null and torque projections) are computed for
all samples at once, after the run.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from operator import attrgetter
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import DOP853

from qpsteer import laws as _laws
from qpsteer._validate import FloatArray, as_vector, reject_unknown
from qpsteer.array import CMGArray
from qpsteer.errors import MethodError, ParameterError, ShapeError, UnknownNameError
from qpsteer.laws.base import SteeringLaw, Step
from qpsteer.maneuvers import Maneuver
from qpsteer.singularity import measure_gradient, null_projections
from qpsteer.trajectory import Trajectory

__all__ = ["EVALUATIONS_PER_DT", "METHODS", "Trajectory", "simulate"]

#: Method names and their aliases.
METHODS = {"continuous": "continuous", "dop853": "continuous", "sampled": "sampled", "zoh": "sampled"}

ProgressFn = Callable[[float, float], None]
#: A law evaluation on checked inputs: ``(theta (n,) rad, hdot (3,) N m) -> Step``.
Evaluate = Callable[[FloatArray, FloatArray], Step]

#: Law evaluations allowed per output interval, on average, before a continuous run is "failed".
EVALUATIONS_PER_DT = 500

#: Output times closer than this fraction of ``dt`` to a segment's ends count as those ends.
_TIME_TOL = 1e-9
#: Machine epsilon: a stop time is located to ``4 eps`` relative, as scipy locates events.
_EPS = float(np.finfo(float).eps)

#: The :class:`Step` fields a Trajectory stores, fetched from every Step in one pass.
_STEP_FIELDS = attrgetter(
    "theta_dot", "particular", "null", "torque_error", "m", "k", "lam", "singular", "fallback"
)


class _Stalled(Exception):
    """The integrator used up its evaluation budget (chattering or discontinuous rates)."""

    def __init__(self, t: float) -> None:
        super().__init__(t)
        self.t = t


@dataclass
class _Run:
    """What a method hands to :func:`_assemble`: one (t, theta, hdot, Step) per sample."""

    ts: list[float] = field(default_factory=list)
    thetas: list[FloatArray] = field(default_factory=list)
    hdots: list[FloatArray] = field(default_factory=list)
    steps: list[Step] = field(default_factory=list)
    status: str = "success"
    message: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def add(self, t: float, theta: FloatArray, hdot: FloatArray, step: Step) -> None:
        self.ts.append(t)
        self.thetas.append(theta)
        self.hdots.append(hdot)
        self.steps.append(step)

    def end(self, status: str, message: str) -> _Run:
        self.status, self.message = status, message
        return self


def _resolve_law(law: SteeringLaw | str) -> SteeringLaw:
    if isinstance(law, SteeringLaw):
        return law
    if isinstance(law, str):
        return _laws.get(law)
    raise ParameterError(f"law must be a SteeringLaw or a registered name, got {law!r}")


def _evaluator(law: SteeringLaw, array: CMGArray) -> Evaluate:
    """The law as ``(theta, hdot) -> Step`` for inputs the simulator has checked.

    :meth:`SteeringLaw.rates` checks shapes and finiteness on every call; the simulator checks
    ``theta0`` and the request once, and its gimbal angles stay finite (finite rates, finite steps),
    so it calls the law's validated internal path ``_step`` directly. A law that overrides
    ``rates`` itself is called through it.
    """
    if type(law).rates is SteeringLaw.rates:
        return partial(law._step, array)
    return partial(law.rates, array)


def _resolve_hdot(hdot: Any) -> tuple[Callable[[float], FloatArray], list[float] | None]:
    """The request as a function of time, and the breakpoints when it is piecewise constant.

    A callable is checked in full at t = 0; later outputs get a cheap shape-and-finite check that
    falls back to the full check (and its named error) only when it fails.
    """
    if isinstance(hdot, Maneuver):
        return hdot.hdot, hdot.breakpoints()
    if callable(hdot):
        as_vector(hdot(0.0), 3, "hdot(0)", " N m")

        def call(t: float) -> FloatArray:
            value = hdot(t)
            if isinstance(value, np.ndarray) and value.shape == (3,) and value.dtype == np.float64:
                if math.isfinite(sum(value.tolist())):
                    return value
            return as_vector(value, 3, f"hdot({t:g})", " N m")

        return call, None
    const = as_vector(hdot, 3, "hdot", " N m")
    return (lambda t: const), []


def simulate(
    array: CMGArray,
    law: SteeringLaw | str,
    hdot: ArrayLike | Callable[[float], ArrayLike] | Maneuver,
    t_end: float | None = None,
    dt: float | None = None,
    theta0: ArrayLike | None = None,
    method: str = "continuous",
    *,
    max_rate: float = 100.0,
    rtol: float = 1e-9,
    atol: float = 1e-10,
    progress: ProgressFn | None = None,
    **unknown: Any,
) -> Trajectory:
    r"""Simulate the gimbal angles under ``law`` for a torque request ``hdot``.

    A stateful law (``law.stateful`` is True: its rates depend on the previous step's, as with
    the QP law's ``accel_limit``) runs only under ``method="sampled"``, where one evaluation is one
    control step; under ``"continuous"`` it raises :class:`~qpsteer.errors.MethodError`.

    Args:
        array: The CMG array.
        law: A :class:`~qpsteer.laws.SteeringLaw` or a registered name (``"sr+null"``).
        hdot: The request, N m: a constant of shape (3,), a callable ``t -> (3,)``, or a
            :class:`~qpsteer.maneuvers.Maneuver` (which also supplies ``t_end``, ``dt`` and
            ``theta0`` unless given here).
        t_end: Final time, s.
        dt: Output interval (continuous) or control interval (sampled), s; default 0.01.
        theta0: Initial gimbal angles, rad, shape (n,); default zeros.
        method: ``"continuous"`` (the paper's adaptive DOP853) or ``"sampled"`` (zero-order hold).
        max_rate: Rates above this (rad/s) end the run as ``"singular"``: an unbounded
            pseudoinverse solution; 50 times the 2 rad/s hardware limit by default.
        rtol: Relative tolerance of the integrator (continuous method).
        atol: Absolute tolerance of the integrator, rad (continuous method).
        progress: Called as ``progress(t, t_end)`` as the run advances.
        **unknown: Rejected with :class:`~qpsteer.errors.UnknownKeywordError` (misspelled keywords).

    Returns:
        A :class:`Trajectory`; check ``status`` (it never raises for numerical trouble).

    Raises:
        ShapeError, NonFiniteError: Bad ``theta0`` or ``hdot``.
        ParameterError: Non-positive ``t_end``, ``dt`` or ``max_rate``.
        UnknownNameError: Unknown ``method`` or law name.
        MethodError: A stateful law under ``method="continuous"`` (use ``method="sampled"``).
        UnknownKeywordError: A misspelled keyword.
    """
    reject_unknown(unknown, ["max_rate", "rtol", "atol", "progress"], "simulate()")
    if not isinstance(array, CMGArray):
        raise ParameterError(f"array must be a CMGArray, got {type(array).__name__}")
    if method not in METHODS:
        raise UnknownNameError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    kind = METHODS[method]
    steer = _resolve_law(law)
    if kind == "continuous" and getattr(steer, "stateful", False):
        raise MethodError(
            f"law {steer.name!r} is stateful (its rates depend on the previous step, e.g. an "
            "acceleration limit), so the continuous method would apply that to Runge-Kutta stages; "
            'use method="sampled"'
        )
    man = hdot if isinstance(hdot, Maneuver) else None
    if man is not None:
        if man.array.n != array.n:
            raise ShapeError(f"maneuver {man.name!r} is for {man.array.n} CMGs, the array has {array.n}")
        t_end = man.t_end if t_end is None else t_end
        dt = man.dt if dt is None else dt
        theta0 = man.theta0 if theta0 is None else theta0
    if t_end is None:
        raise ParameterError("t_end is required unless hdot is a Maneuver")
    dt = 0.01 if dt is None else dt
    for name, value in (("t_end", t_end), ("dt", dt), ("max_rate", max_rate)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ParameterError(f"{name} must be a finite number > 0, got {value!r}")
    th0 = np.zeros(array.n) if theta0 is None else as_vector(theta0, array.n, "theta0", " rad")
    request, breaks = _resolve_hdot(hdot)
    evaluate = _evaluator(steer, array)
    steer.reset()
    wall = time.perf_counter()
    if kind == "continuous":
        run = _run_continuous(
            evaluate, steer, request, breaks, float(t_end), float(dt), th0, max_rate, rtol, atol, progress
        )
    else:
        run = _run_sampled(evaluate, steer, request, float(t_end), float(dt), th0, max_rate, progress)
    traj = _assemble(array, steer.name, run)
    steer.reset()
    traj.law = steer.name
    traj.maneuver = man.name if man is not None else ""
    traj.method = kind
    traj.t_end = float(t_end)
    traj.wall_time = time.perf_counter() - wall
    if progress is not None:
        progress(float(traj.t[-1]), float(t_end))
    return traj


def _blocked(step: Step, law: SteeringLaw, max_rate: float) -> str | None:
    """Why the run must stop at this step, or None."""
    rates = step.theta_dot.tolist()
    if not math.isfinite(sum(rates)):
        return "the law returned non-finite rates"
    rate = max(map(abs, rates))
    if rate > max_rate:
        return f"|theta_dot| = {rate:.3g} rad/s exceeds max_rate = {max_rate:g} rad/s (m = {step.m:.3g})"
    if step.singular and law.exact and float(np.linalg.norm(step.torque_error)) > 1e-9:
        return f"the Jacobian is singular (m = {step.m:.3g}) and blocks the requested torque"
    return None


def _run_sampled(
    evaluate: Evaluate,
    law: SteeringLaw,
    request: Callable[[float], FloatArray],
    t_end: float,
    dt: float,
    theta0: FloatArray,
    max_rate: float,
    progress: ProgressFn | None,
) -> _Run:
    """Zero-order hold: one law evaluation per sample, the Step applied over the next ``dt``.

    The last sample's Step is the law at the final state (the command the next step would apply).
    """
    n_steps = math.floor(t_end / dt + 1e-9)
    run = _Run()
    th = theta0
    every = max(1, n_steps // 20)
    for i in range(n_steps):
        t = i * dt
        hd = request(t)
        step = evaluate(th, hd)
        run.add(t, th, hd, step)
        reason = _blocked(step, law, max_rate)
        if reason is not None:
            return run.end("singular", f"{law.name}: stopped at t = {t:.4f} s: {reason}")
        th = th + dt * step.theta_dot
        if progress is not None and i % every == 0:
            progress(t, t_end)
    t = n_steps * dt
    hd = request(t)
    run.add(t, th, hd, evaluate(th, hd))
    return run.end("success", f"{law.name}: reached t_end = {t_end:g} s")


def _advance_to(solver: DOP853, t_stop: float) -> None:
    """Let ``solver`` step on until ``t_stop``; its last step is then shortened to end there.

    scipy's Runge-Kutta solvers shorten the step that would pass ``t_bound`` so that it ends exactly
    on it, and then report ``"finished"``; moving ``t_bound`` on makes every output time a step end.
    """
    solver.t_bound = t_stop
    solver.status = "running"


def _run_continuous(
    evaluate: Evaluate,
    law: SteeringLaw,
    request: Callable[[float], FloatArray],
    breaks: list[float] | None,
    t_end: float,
    dt: float,
    theta0: FloatArray,
    max_rate: float,
    rtol: float,
    atol: float,
    progress: ProgressFn | None,
) -> _Run:
    """DOP853 with a step end at every output time; each sample is its step end's evaluation."""
    n_out = math.floor(t_end / dt + 1e-9)
    grid = [i * dt for i in range(n_out + 1)]
    if grid[-1] < t_end - 1e-12:
        grid.append(t_end)
    edges = [0.0, *(breaks or []), t_end]
    tol = _TIME_TOL * dt
    run = _Run()
    counts = run.meta
    counts["integrator_evaluations"] = counts["integrator_steps"] = 0
    # DOP853 needs 12 evaluations a step and takes at least one step per dt; allow 40 steps per dt.
    budget = [EVALUATIONS_PER_DT * (len(grid) + len(edges))]
    every = max(1, len(grid) // 20)
    y = theta0
    for a, b in itertools.pairwise(edges):
        hd_a = request(a)
        # A maneuver's request is constant on each segment [a, b); a callable is sampled at t.
        seg_hd = hd_a if breaks is not None else None
        start = evaluate(y, hd_a)
        reason = _blocked(start, law, max_rate)
        # An output at a segment's start (t = 0 or a breakpoint on the grid) is this evaluation.
        if reason is not None or any(abs(t - a) <= tol for t in grid):
            run.add(a, y, hd_a, start)
        if reason is not None:
            return run.end("singular", f"{law.name}: stopped at t = {a:.4f} s: {reason}")
        # (theta, hdot, Step) of the latest evaluation; DOP853's first one, at (a, y), is ``start``.
        last: list[tuple[FloatArray, FloatArray, Step]] = [(y, hd_a, start)]

        def rhs(
            t: float,
            th: FloatArray,
            seg_hd: FloatArray | None = seg_hd,
            last: list[tuple[FloatArray, FloatArray, Step]] = last,
        ) -> FloatArray:
            hd = seg_hd if seg_hd is not None else request(t)
            prev_th, prev_hd, prev = last[0]
            if th is prev_th and (hd is prev_hd or np.array_equal(hd, prev_hd)):
                return prev.theta_dot
            budget[0] -= 1
            if budget[0] < 0:
                raise _Stalled(t)
            step = evaluate(th, hd)
            last[0] = (th, hd, step)
            return step.theta_dot

        targets = [t for t in grid if a + tol < t < b - tol]
        targets.append(b)
        solver: DOP853 | None = None
        try:
            solver = DOP853(rhs, a, y, targets[0], rtol=rtol, atol=atol)
            for target in targets:
                _advance_to(solver, target)
                while solver.status == "running" and target - solver.t > tol:
                    message = solver.step()
                    counts["integrator_steps"] += 1
                    if solver.status == "failed":
                        return run.end("failed", f"{law.name}: integrator failed: {message}")
                    th, hd, step = last[0]
                    if th is not solver.y:
                        # DOP853 evaluates f(t_new, y_new) last (its first-same-as-last stage).
                        hd = seg_hd if seg_hd is not None else request(solver.t)
                        step = evaluate(solver.y, hd)
                        last[0] = (solver.y, hd, step)
                    if _blocked(step, law, max_rate) is not None:
                        return _stop(run, evaluate, law, solver, step, seg_hd, request, max_rate)
                # An output at b < t_end is the next segment's start, under the next request.
                if target < b or b == t_end:
                    th, hd, step = last[0]
                    hd_out = request(solver.t)
                    if hd_out is not hd and not np.array_equal(hd_out, hd):
                        step = evaluate(th, hd_out)
                    run.add(solver.t, th, hd_out, step)
                    if progress is not None and len(run.ts) % every == 0:
                        progress(solver.t, t_end)
        except _Stalled as stall:
            return run.end(
                "failed",
                (
                    f"{law.name}: integrator stalled near t = {stall.t:.4f} s (more than "
                    f"{EVALUATIONS_PER_DT} law evaluations per dt on average: "
                    "discontinuous or chattering rates)"
                ),
            )
        except (ArithmeticError, np.linalg.LinAlgError) as exc:
            return run.end("failed", f"{law.name}: law failed after t = {a:g} s: {exc}")
        finally:
            if solver is not None:
                counts["integrator_evaluations"] += solver.nfev
        y = solver.y
    return run.end("success", f"{law.name}: reached t_end = {t_end:g} s")


def _stop(
    run: _Run,
    evaluate: Evaluate,
    law: SteeringLaw,
    solver: DOP853,
    blocked: Step,
    seg_hd: FloatArray | None,
    request: Callable[[float], FloatArray],
    max_rate: float,
) -> _Run:
    """End a continuous run at the first blocked state of the solver's last step.

    The law was not blocked at the step's start and is at its end (``blocked``): bisect on the
    step's dense output, to the resolution of scipy's event location (``4 eps`` relative).
    """
    dense = solver.dense_output()
    lo, hi = solver.t_old, solver.t
    th_hi, step_hi = solver.y, blocked
    hd_hi = seg_hd if seg_hd is not None else request(hi)
    while hi - lo > 4.0 * _EPS * (1.0 + abs(hi)):
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        th = np.asarray(dense(mid))
        hd = seg_hd if seg_hd is not None else request(mid)
        step = evaluate(th, hd)
        if _blocked(step, law, max_rate) is None:
            lo = mid
        else:
            hi, th_hi, hd_hi, step_hi = mid, th, hd, step
    run.add(hi, th_hi, hd_hi, step_hi)
    why = _blocked(step_hi, law, max_rate)
    return run.end("singular", f"{law.name}: stopped at t = {hi:.4f} s: {why}")


def _assemble(array: CMGArray, name: str, run: _Run) -> Trajectory:
    """Pack the samples and their Steps, with the diagnostics computed for all samples at once.

    Samples from the first non-finite gimbal angle or rate on are dropped (the run is then
    ``"failed"``); a first sample with non-finite rates keeps zeros in their place.
    """
    status, message = run.status, run.message
    t = np.array(run.ts)
    theta = np.array(run.thetas)
    hdot = np.array(run.hdots)
    theta_dot, particular, null, error, m, k, lam, singular, fallback = (
        np.array(column) for column in zip(*map(_STEP_FIELDS, run.steps))
    )
    good = np.isfinite(theta).all(axis=1) & np.isfinite(theta_dot).all(axis=1)
    if not good.all():
        bad = int(np.argmin(good))
        what = "gimbal angles" if not np.isfinite(theta[bad]).all() else "rates"
        status, message = "failed", f"{name}: non-finite {what} at t = {t[bad]:.4f} s"
        keep = max(bad, 1)
        t, theta, hdot, theta_dot, particular, null, error, m, k, lam, singular, fallback = (
            arr[:keep]
            for arr in (t, theta, hdot, theta_dot, particular, null, error, m, k, lam, singular, fallback)
        )
        if bad == 0:
            theta_dot, particular, null, error, m, k, lam = (
                np.nan_to_num(arr, nan=0.0, posinf=0.0, neginf=0.0)
                for arr in (theta_dot, particular, null, error, m, k, lam)
            )
    grads = measure_gradient(array, theta)
    return Trajectory(
        t=t,
        theta=theta,
        theta_dot=theta_dot,
        theta_dot_particular=particular,
        theta_dot_null=null,
        h=array.momentum(theta),
        hdot=hdot,
        m=m.astype(float),
        k=k.astype(float),
        lam=lam.astype(float),
        torque_error=error,
        null_projection=null_projections(grads, array.jacobian(theta)),
        torque_projection=np.einsum("ij,ij->i", grads, particular),
        singular=singular.astype(bool),
        fallback=fallback.astype(bool),
        status=status,
        message=message,
        meta=dict(run.meta),
    )
