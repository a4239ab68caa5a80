r"""Integrate the gimbal kinematics :math:`\dot\theta = \mathrm{law}(\theta, \dot h(t))` under a law.

Two methods (``method=``):

``"continuous"`` (alias ``"dop853"``)
    The paper's set-up: the law is evaluated continuously inside an adaptive high-order
    Runge-Kutta integrator (scipy's DOP853 standing in for IMSL's Runge-Kutta-Verner 5(6) DIVPRK),
    with output every ``dt`` and steps no longer than ``dt``. Each constant-torque segment of a
    :class:`~qpsteer.maneuvers.Maneuver` is integrated separately, so the switch is exact.
``"sampled"`` (alias ``"zoh"``)
    A flight computer's set-up: the law is evaluated once per ``dt`` and its rates are held
    (zero-order hold), so :math:`\theta_{k+1} = \theta_k + \dt\, \dot\theta_k` exactly.

Like ``scipy.integrate.solve_ivp``, numerical trouble does not raise: the :class:`Trajectory` ends
early with ``status`` and ``message``. A run ends with ``status = "singular"`` when the law reaches a
state it cannot leave: the rates exceed ``max_rate`` (the pseudoinverse approaching a singular state
whose singular direction is along the request) or an exact law meets an exactly singular Jacobian
that blocks the request. No NaN or inf is ever stored in a Trajectory.
"""

from __future__ import annotations

import collections
import csv
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from qpsteer import laws as _laws
from qpsteer._validate import FloatArray, as_vector, reject_unknown
from qpsteer.array import CMGArray
from qpsteer.errors import ParameterError, ShapeError, UnknownNameError
from qpsteer.laws.base import SteeringLaw, Step
from qpsteer.maneuvers import Maneuver
from qpsteer.singularity import measure_gradient, null_projection, torque_projection

__all__ = ["METHODS", "Trajectory", "simulate"]

#: Method names and their aliases.
METHODS = {"continuous": "continuous", "dop853": "continuous", "sampled": "sampled", "zoh": "sampled"}

ProgressFn = Callable[[float, float], None]

#: Law evaluations allowed per output interval, on average, before a continuous run is "failed".
EVALUATIONS_PER_DT = 500


class _Stalled(Exception):
    """The integrator used up its evaluation budget (chattering or discontinuous rates)."""

    def __init__(self, t: float) -> None:
        super().__init__(t)
        self.t = t


@dataclass
class Trajectory:
    """A simulated run, sampled every ``dt`` (plus the final instant of a run that ended early).

    Arrays (N samples): ``t`` (N,) s; ``theta`` (N, n) rad; ``theta_dot``, ``theta_dot_particular``,
    ``theta_dot_null`` (N, n) rad/s; ``h`` (N, 3) N m s; ``hdot`` (N, 3) requested, N m; ``m`` (N,);
    ``k`` (N,); ``lam`` (N,); ``torque_error`` (N, 3) N m (``hdot - J theta_dot``);
    ``null_projection`` (N,) (``grad m . n``, cofactor n); ``torque_projection`` (N,)
    (``grad m . theta_dot_particular``); ``singular`` and ``fallback`` (N,) booleans.

    ``status`` is ``"success"``, ``"singular"`` (ended early at a state the law cannot leave) or
    ``"failed"`` (the integrator or the law failed); ``message`` says what happened and when.
    """

    t: FloatArray
    theta: FloatArray
    theta_dot: FloatArray
    theta_dot_particular: FloatArray
    theta_dot_null: FloatArray
    h: FloatArray
    hdot: FloatArray
    m: FloatArray
    k: FloatArray
    lam: FloatArray
    torque_error: FloatArray
    null_projection: FloatArray
    torque_projection: FloatArray
    singular: NDArrayBool
    fallback: NDArrayBool
    status: str
    message: str
    law: str = ""
    maneuver: str = ""
    method: str = "continuous"
    t_end: float = 0.0
    wall_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)

    _ARRAYS = (
        "t", "theta", "theta_dot", "theta_dot_particular", "theta_dot_null", "h", "hdot", "m", "k",
        "lam", "torque_error", "null_projection", "torque_projection", "singular", "fallback",
    )  # fmt: skip

    @property
    def success(self) -> bool:
        """True when the run reached ``t_end``."""
        return self.status == "success"

    @property
    def fallbacks(self) -> int:
        """Number of samples where the law fell back from its primary method (QP laws)."""
        return int(np.count_nonzero(self.fallback))

    @property
    def max_rate(self) -> FloatArray:
        """Largest gimbal rate magnitude at each sample, rad/s, shape (N,)."""
        return np.max(np.abs(self.theta_dot), axis=1)

    @property
    def max_rate_particular(self) -> FloatArray:
        """Largest magnitude of the torque-producing part, rad/s, shape (N,)."""
        return np.max(np.abs(self.theta_dot_particular), axis=1)

    def time_above(self, limit: float = 2.0) -> float:
        """Time, s, the largest gimbal rate spends above ``limit`` rad/s (sample-and-hold)."""
        if self.t.size < 2:
            return 0.0
        widths = np.diff(self.t)
        return float(np.sum(widths[self.max_rate[:-1] > limit]))

    def integrated_torque_error(self) -> float:
        """Integral of ``|torque_error|`` over the run, N m s (trapezoidal)."""
        err = np.linalg.norm(self.torque_error, axis=1)
        if self.t.size < 2:
            return 0.0
        return float(np.sum(0.5 * (err[1:] + err[:-1]) * np.diff(self.t)))

    def summary(self, rate_limit: float = 2.0) -> dict[str, Any]:
        """The per-run figures of ``summary.csv``."""
        i = int(np.argmin(self.m))
        return {
            "maneuver": self.maneuver,
            "law": self.law,
            "method": self.method,
            "status": self.status,
            "t_final": float(self.t[-1]),
            "min_m": float(self.m[i]),
            "t_min_m": float(self.t[i]),
            "max_rate": float(np.max(self.max_rate)),
            "time_above_limit": self.time_above(rate_limit),
            "h_final_x": float(self.h[-1, 0]),
            "h_final_y": float(self.h[-1, 1]),
            "h_final_z": float(self.h[-1, 2]),
            "torque_error_integral": self.integrated_torque_error(),
            "max_torque_error": float(np.max(np.linalg.norm(self.torque_error, axis=1))),
            "fallbacks": self.fallbacks,
            "wall_time": self.wall_time,
            "message": self.message,
        }

    def columns(self) -> dict[str, FloatArray]:
        """Flat columns (``theta_1`` ... ``h_z``) for tables and CSV."""
        cols: dict[str, FloatArray] = {}
        for name in self._ARRAYS:
            arr = np.asarray(getattr(self, name))
            if arr.ndim == 1:
                cols[name] = arr
            else:
                suffixes = "xyz" if arr.shape[1] == 3 and name in ("h", "hdot", "torque_error") else None
                for j in range(arr.shape[1]):
                    tag = suffixes[j] if suffixes else str(j + 1)
                    cols[f"{name}_{tag}"] = arr[:, j]
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write one row per sample (header = :meth:`columns` names); returns the path."""
        p = Path(path)
        cols = self.columns()
        with p.open("w", newline="", encoding="utf-8") as fh:
            fh.write(
                f"# law={self.law} maneuver={self.maneuver} method={self.method} "
                f"status={self.status} message={self.message}\n"
            )
            w = csv.writer(fh)
            w.writerow(cols)
            for row in zip(*(c.tolist() for c in cols.values())):
                w.writerow(row)
        return p

    def to_npz(self, path: str | Path) -> Path:
        """Write all arrays and the status to a compressed ``.npz``; returns the path."""
        p = Path(path)
        data: dict[str, Any] = {name: np.asarray(getattr(self, name)) for name in self._ARRAYS}
        for name in ("status", "message", "law", "maneuver", "method"):
            data[name] = np.asarray(getattr(self, name))
        np.savez_compressed(p, **data)
        return p


NDArrayBool = np.ndarray  # boolean arrays (kept loose for older numpy typing)


def _resolve_law(law: SteeringLaw | str) -> SteeringLaw:
    if isinstance(law, SteeringLaw):
        return law
    if isinstance(law, str):
        return _laws.get(law)
    raise ParameterError(f"law must be a SteeringLaw or a registered name, got {law!r}")


def _resolve_hdot(hdot: Any) -> tuple[Callable[[float], FloatArray], list[float] | None]:
    """The request as a function of time, and the breakpoints when it is piecewise constant."""
    if isinstance(hdot, Maneuver):
        return hdot.hdot, hdot.breakpoints()
    if callable(hdot):

        def call(t: float) -> FloatArray:
            return as_vector(hdot(t), 3, f"hdot({t:g})", " N m")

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
        UnknownKeywordError: A misspelled keyword.
    """
    reject_unknown(unknown, ["max_rate", "rtol", "atol", "progress"], "simulate()")
    if not isinstance(array, CMGArray):
        raise ParameterError(f"array must be a CMGArray, got {type(array).__name__}")
    if method not in METHODS:
        raise UnknownNameError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    kind = METHODS[method]
    steer = _resolve_law(law)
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
    steer.reset()
    wall = time.perf_counter()
    if kind == "continuous":
        ts, thetas, status, message = _run_continuous(
            array, steer, request, breaks, float(t_end), float(dt), th0, max_rate, rtol, atol, progress
        )
        # The outputs are interpolated states: the diagnostics are evaluated on them afresh.
        steer.reset()
        applied: list[Step | None] | None = None
    else:
        ts, thetas, status, message, applied = _run_sampled(
            array, steer, request, float(t_end), float(dt), th0, max_rate, progress
        )
    traj = _assemble(array, steer, request, ts, thetas, status, message, applied)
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
    rate = float(np.max(np.abs(step.theta_dot)))
    if not math.isfinite(rate):
        return "the law returned non-finite rates"
    if rate > max_rate:
        return f"|theta_dot| = {rate:.3g} rad/s exceeds max_rate = {max_rate:g} rad/s (m = {step.m:.3g})"
    if step.singular and law.exact and float(np.linalg.norm(step.torque_error)) > 1e-9:
        return f"the Jacobian is singular (m = {step.m:.3g}) and blocks the requested torque"
    return None


def _run_continuous(
    array: CMGArray,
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
) -> tuple[list[float], list[FloatArray], str, str]:
    n_out = math.floor(t_end / dt + 1e-9)
    grid = [i * dt for i in range(n_out + 1)]
    if grid[-1] < t_end - 1e-12:
        grid.append(t_end)
    edges = [0.0, *(breaks or []), t_end]
    ts: list[float] = []
    thetas: list[FloatArray] = []
    y = theta0.copy()
    # DOP853 needs 12 evaluations a step and takes at least one step per dt; allow 40 steps per dt.
    budget = [EVALUATIONS_PER_DT * (len(grid) + len(edges))]
    # (t, theta, Step) of the latest right-hand-side evaluations (a step's last stages).
    recent: collections.deque[tuple[float, FloatArray, Step]] = collections.deque(maxlen=4)
    for a, b in itertools.pairwise(edges):
        # A maneuver's request is constant on each segment [a, b); a callable is sampled at t.
        seg_hd = request(a) if breaks is not None else None

        def hd_at(t: float, seg_hd: FloatArray | None = seg_hd) -> FloatArray:
            return seg_hd if seg_hd is not None else request(t)

        def rhs(t: float, th: FloatArray) -> FloatArray:
            budget[0] -= 1
            if budget[0] < 0:
                raise _Stalled(t)
            step = law.rates(array, th, hd_at(t))
            recent.append((t, th.copy(), step))
            return step.theta_dot

        def margin(t: float, th: FloatArray) -> float:
            # DOP853 evaluates the law at the step's end (before its dense-output stages), where
            # the event is checked: reuse that evaluation rather than running the law twice.
            step = next((st for tr, yr, st in recent if tr == t and np.array_equal(yr, th)), None)
            if step is None:
                step = law.rates(array, th, hd_at(t))
            return 1.0 if _blocked(step, law, max_rate) is None else -1.0

        margin.terminal = True  # type: ignore[attr-defined]
        reason = _blocked(law.rates(array, y, hd_at(a)), law, max_rate)
        if reason is not None:
            ts.append(a)
            thetas.append(y.copy())
            return ts, thetas, "singular", f"{law.name}: stopped at t = {a:.4f} s: {reason}"
        seg_grid = [t for t in grid if a <= t <= b and (not ts or t > ts[-1])]
        try:
            sol = solve_ivp(
                rhs,
                (a, b),
                y,
                method="DOP853",
                t_eval=seg_grid,
                rtol=rtol,
                atol=atol,
                max_step=dt,
                events=margin,
                dense_output=True,
            )
        except _Stalled as stall:
            return (
                ts or [a],
                thetas or [y],
                "failed",
                (
                    f"{law.name}: integrator stalled near t = {stall.t:.4f} s (more than "
                    f"{EVALUATIONS_PER_DT} law evaluations per dt on average: "
                    "discontinuous or chattering rates)"
                ),
            )
        except (ArithmeticError, np.linalg.LinAlgError) as exc:
            return ts or [a], thetas or [y], "failed", f"{law.name}: law failed after t = {a:g} s: {exc}"
        ts.extend(sol.t.tolist())
        thetas.extend(sol.y.T.copy())
        if sol.status == 1:
            t_stop = float(sol.t_events[0][0])
            y_stop = np.asarray(sol.y_events[0][0])
            if not ts or t_stop > ts[-1]:
                ts.append(t_stop)
                thetas.append(y_stop)
            step = law.rates(array, y_stop, hd_at(t_stop))
            why = _blocked(step, law, max_rate) or (
                f"|theta_dot| reached max_rate = {max_rate:g} rad/s (m = {step.m:.3g})"
            )
            return ts, thetas, "singular", f"{law.name}: stopped at t = {t_stop:.4f} s: {why}"
        if sol.status != 0:
            return ts or [a], thetas or [y], "failed", f"{law.name}: integrator failed: {sol.message}"
        y = np.asarray(sol.sol(b))
        if progress is not None:
            progress(b, t_end)
    return ts, thetas, "success", f"{law.name}: reached t_end = {t_end:g} s"


def _run_sampled(
    array: CMGArray,
    law: SteeringLaw,
    request: Callable[[float], FloatArray],
    t_end: float,
    dt: float,
    theta0: FloatArray,
    max_rate: float,
    progress: ProgressFn | None,
) -> tuple[list[float], list[FloatArray], str, str, list[Step | None]]:
    """Zero-order hold; also returns the Step applied at each sample (None for the final one)."""
    n_steps = math.floor(t_end / dt + 1e-9)
    ts = [0.0]
    thetas = [theta0.copy()]
    steps: list[Step | None] = []
    th = theta0.copy()
    every = max(1, n_steps // 20)
    for i in range(n_steps):
        t = i * dt
        step = law.rates(array, th, request(t))
        steps.append(step)
        reason = _blocked(step, law, max_rate)
        if reason is not None:
            return ts, thetas, "singular", f"{law.name}: stopped at t = {t:.4f} s: {reason}", steps
        th = th + dt * step.theta_dot
        ts.append((i + 1) * dt)
        thetas.append(th.copy())
        if progress is not None and i % every == 0:
            progress(t, t_end)
    steps.append(None)
    return ts, thetas, "success", f"{law.name}: reached t_end = {t_end:g} s", steps


def _assemble(
    array: CMGArray,
    law: SteeringLaw,
    request: Callable[[float], FloatArray],
    ts: list[float],
    thetas: list[FloatArray],
    status: str,
    message: str,
    applied: list[Step | None] | None = None,
) -> Trajectory:
    """Pack the samples with the law's diagnostics (dropping non-finite samples).

    ``applied`` holds the Steps the sampled method commanded; other samples (the continuous
    method's interpolated outputs) are evaluated here.
    """
    rows: list[tuple[float, FloatArray, Step, FloatArray]] = []
    for i, (t, th) in enumerate(zip(ts, thetas)):
        if not np.all(np.isfinite(th)):
            status, message = "failed", f"{law.name}: non-finite gimbal angles at t = {t:.4f} s"
            break
        hd = np.asarray(request(t), dtype=float)
        known = applied[i] if applied is not None and i < len(applied) else None
        step = known if known is not None else law.rates(array, th, hd)
        if not np.all(np.isfinite(step.theta_dot)):
            status, message = "failed", f"{law.name}: non-finite rates at t = {t:.4f} s"
            break
        rows.append((t, th, step, hd))
    if not rows:
        th = np.asarray(thetas[0])
        hd = np.asarray(request(0.0), dtype=float)
        rows.append((0.0, th, law.rates(array, th, hd), hd))
    t_arr = np.array([r[0] for r in rows])
    theta = np.array([r[1] for r in rows])
    steps = [r[2] for r in rows]
    J = array.jacobian(theta)
    grads = np.array([measure_gradient(array, th) for th in theta])
    null_proj = np.array([null_projection(g, j) for g, j in zip(grads, J)])
    torque_proj = np.array([torque_projection(g, s.particular) for g, s in zip(grads, steps)])
    traj = Trajectory(
        t=t_arr,
        theta=theta,
        theta_dot=np.array([s.theta_dot for s in steps]),
        theta_dot_particular=np.array([s.particular for s in steps]),
        theta_dot_null=np.array([s.null for s in steps]),
        h=array.momentum(theta),
        hdot=np.array([r[3] for r in rows]),
        m=np.array([s.m for s in steps]),
        k=np.array([s.k for s in steps]),
        lam=np.array([s.lam for s in steps]),
        torque_error=np.array([s.torque_error for s in steps]),
        null_projection=null_proj,
        torque_projection=torque_proj,
        singular=np.array([s.singular for s in steps], dtype=bool),
        fallback=np.array([s.fallback for s in steps], dtype=bool),
        status=status,
        message=message,
    )
    return traj
