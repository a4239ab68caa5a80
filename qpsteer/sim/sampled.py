"""One run's samples as the simulator computes them, the stop rule, and their packing into a Trajectory.

Both simulation methods record one ``(t, theta, hdot, Step)`` per sample in a :class:`Run` and end
it with a status; :func:`assemble` packs the samples into a :class:`~qpsteer.sim.trajectory.Trajectory`
with the diagnostics computed for all samples at once. :func:`blocked` is the rule that ends a run
as ``"singular"``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from operator import attrgetter
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.errors import QpsteerError
from qpsteer.laws.protocol import SteeringLaw, Step
from qpsteer.model.array import CMGArray, locked_meta
from qpsteer.model.singularity import measure_gradient, null_projections
from qpsteer.sim.trajectory import Trajectory

__all__ = ["Evaluate", "ProgressFn", "Run", "assemble", "blocked"]

ProgressFn = Callable[[float, float], None]
#: A law evaluation on checked inputs: ``(theta (n,) rad, hdot (3,) N m, t s) -> Step``.
Evaluate = Callable[[FloatArray, FloatArray, float], Step]

#: The :class:`Step` fields a Trajectory stores, fetched from every Step in one pass.
_STEP_FIELDS = attrgetter(
    "theta_dot", "particular", "null", "torque_error", "m", "k", "lam", "singular", "fallback"
)


@dataclass
class Run:
    """What a method hands to :func:`assemble`: one (t, theta, hdot, Step) per sample, and the outcome."""

    ts: list[float] = field(default_factory=list)
    thetas: list[FloatArray] = field(default_factory=list)
    hdots: list[FloatArray] = field(default_factory=list)
    steps: list[Step] = field(default_factory=list)
    status: str = "success"
    message: str = ""
    error: BaseException | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def add(self, t: float, theta: FloatArray, hdot: FloatArray, step: Step) -> None:
        """Record one sample."""
        self.ts.append(t)
        self.thetas.append(theta)
        self.hdots.append(hdot)
        self.steps.append(step)

    def end(self, status: str, message: str, error: BaseException | None = None) -> Run:
        """Set the outcome; returns the run."""
        self.status, self.message, self.error = status, message, error
        return self


#: What a law may raise after t = 0 that ends a run ``"failed"`` with its samples (anything else is a
#: bug and propagates, and so does a ``TimeoutError``, a time limit's alarm).
LAW_FAILURES = (ArithmeticError, np.linalg.LinAlgError, QpsteerError)


def law_failed(run: Run, name: str, exc: BaseException) -> Run:
    """End ``run`` as ``"failed"`` for the law's exception ``exc`` (one of :data:`LAW_FAILURES`)."""
    why = f"law failed after t = {run.ts[-1]:.4f} s: {type(exc).__name__}: {exc}"
    return run.end("failed", f"{name}: {why}", exc)


def blocked(step: Step, law: SteeringLaw, max_rate: float) -> str | None:
    """Why the run must stop at this step (it ends ``"singular"``), or None."""
    rates = step.theta_dot.tolist()
    if not math.isfinite(sum(rates)):
        return "the law returned non-finite rates"
    rate = max(map(abs, rates))
    if rate > max_rate:
        return f"|theta_dot| = {rate:.3g} rad/s exceeds max_rate = {max_rate:g} rad/s (m = {step.m:.3g})"
    if step.singular and law.exact and float(np.linalg.norm(step.torque_error)) > 1e-9:
        return f"the Jacobian is singular (m = {step.m:.3g}) and blocks the requested torque"
    return None


def assemble(array: CMGArray, name: str, run: Run, t_end: float) -> Trajectory:
    """Pack the samples and their Steps, with the diagnostics computed for all samples at once.

    Samples from the first non-finite gimbal angle or rate on are dropped (the run is then
    ``"failed"``); a first sample with non-finite rates keeps zeros in their place. A run whose
    last sample is not at ``t_end`` is never ``"success"``.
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
    if status == "success" and float(t[-1]) != t_end:
        status = "failed"
        message = f"{name}: the last sample is at t = {float(t[-1]):.6g} s, not at t_end = {t_end:g} s"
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
        meta={**run.meta, **locked_meta(array)},
        error=run.error,
    )
