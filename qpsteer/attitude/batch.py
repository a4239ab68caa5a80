"""Many closed-loop runs at once: one spacecraft and law, one controller per run, in lockstep.

:func:`simulate_attitude_batch` flies N controllers (N slews, say) with one steering law: at every
control instant the N controllers give their moments, the law gives all N rate commands in one
``rates_batch`` call (vectorised or compiled for the closed-form laws), and each run's plant steps
on (the compiled RK4 of :mod:`qpsteer.native`, or Python). Run i is
``simulate_attitude(spacecraft, law, controllers[i], ...)`` with run i's initial state: the same
steps, statuses, messages and stopping samples, and the same series to round-off (the momenta and
Jacobians of all runs are one computation, and a law's ``rates_batch`` agrees with its ``rates``
to 1e-12 relative per step; ``tests/attitude/test_attitude_batch.py``). A QP law's solver
bookkeeping (``iterations``, ``step_status``) is its batched active set's.

Runs that cannot share a step run one after the other with :func:`simulate_attitude` (the result
is the same; ``traj.meta["batched"]`` says which): a law that carries state between steps
(``law.stateful``) or plans ahead (``set_preview``: ``qp-mpc``), the multibody plant (CMG
inertias), an external moment, the adaptive methods.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_vector, positive_number
from qpsteer.attitude.controllers import Controller
from qpsteer.attitude.plant import Plant
from qpsteer.attitude.quaternion import IDENTITY, as_quaternion
from qpsteer.attitude.servo import Servo
from qpsteer.attitude.simulate import _checked, _external, _pack, _Record, simulate_attitude
from qpsteer.attitude.spacecraft import Spacecraft
from qpsteer.attitude.trajectory import AttitudeTrajectory
from qpsteer.errors import InputTypeError, NonFiniteError, ParameterError, ShapeError
from qpsteer.laws.protocol import SteeringLaw, Step, StepBatch
from qpsteer.sim.sampled import LAW_FAILURES, blocked

__all__ = ["MAX_BATCH_VALUES", "simulate_attitude_batch"]

#: The most recorded values (runs x samples x values per sample) one call keeps: 2**28 floats, 2 GiB.
MAX_BATCH_VALUES = 2**28

#: The recorded series and their widths (n: the array's CMGs), as simulate_attitude records them.
_SERIES = (
    ("q", 4), ("q_ref", 4), ("omega", 3), ("torque_cmd", 3), ("torque", 3), ("theta", "n"),
    ("theta_dot", "n"), ("h", 3), ("hdot", 3), ("theta_dot_cmd", "n"), ("theta_dot_null", "n"),
    ("m", 1), ("k", 1), ("lam", 1), ("torque_error", 3), ("singular", 1), ("fallback", 1),
    ("bound_active", 1), ("iterations", 1),
)  # fmt: skip


def _rows(value: Any, runs: int, size: int, name: str, unit: str, default: FloatArray) -> FloatArray:
    """``value`` as (runs, size): None (the default), one vector for every run, or one row per run."""
    if value is None:
        return np.tile(default, (runs, 1))
    if np.ndim(value) == 2:
        rows = np.array(value, dtype=float) if np.isrealobj(value) else None
        if rows is None or rows.shape != (runs, size):
            raise ShapeError(
                f"{name} must have shape ({size},) or ({runs}, {size}) (one row per controller){unit}, "
                f"got shape {np.shape(value)}"
            )
        return np.array([as_vector(r, size, f"{name}[{i}]", unit) for i, r in enumerate(rows)])
    return np.tile(as_vector(value, size, name, unit), (runs, 1))


def _keep(rows: np.ndarray, *arrays: Any) -> list[Any]:
    """Each array's rows where ``rows`` is True."""
    return [a[rows] for a in arrays]


def _controllers(value: Any) -> list[Controller]:
    if isinstance(value, Controller) or not isinstance(value, Sequence) or isinstance(value, str):
        raise InputTypeError(
            "controllers must be a sequence of qpsteer.attitude.Controller, one per run "
            f"(for one run use simulate_attitude), got {type(value).__name__}"
        )
    if len(value) == 0:
        raise ShapeError("controllers must hold at least one Controller, got an empty sequence")
    for i, c in enumerate(value):
        if not isinstance(c, Controller):
            raise InputTypeError(
                f"controllers[{i}] must be a qpsteer.attitude.Controller, got {type(c).__name__}"
            )
    return list(value)


def simulate_attitude_batch(
    spacecraft: Spacecraft,
    law: SteeringLaw | str,
    controllers: Sequence[Controller],
    t_end: float,
    control_dt: float = 0.01,
    dt: float = 0.001,
    servo: Servo | None = None,
    q0: Any = IDENTITY,
    omega0: Any = None,
    theta0: Any = None,
    theta_dot0: Any = None,
    method: str = "rk4",
    rtol: float = 1e-9,
    atol: float = 1e-12,
    external_moment: Any = None,
    max_rate: float = 100.0,
    progress: Callable[[float, float], Any] | None = None,
) -> list[AttitudeTrajectory]:
    """Fly each of ``controllers`` with ``law`` on ``spacecraft`` from ``t = 0`` to ``t_end``, together.

    The arguments are :func:`~qpsteer.attitude.simulate_attitude`'s, with one controller per run;
    each initial state (``q0``, ``omega0``, ``theta0``, ``theta_dot0``) is one vector for every run
    or one row per run. One servo (its parameters; it is stateless) serves every run.

    Args:
        spacecraft: The body and its CMG array.
        law: A steering law or a registered name; reset before the runs.
        controllers: One :class:`~qpsteer.attitude.controllers.Controller` per run (each reset).
        t_end: Duration of every run, s, a multiple of ``control_dt``.
        control_dt: Sample time of the controllers and the law, s.
        dt: RK4 step, s.
        servo: The gimbal servo (default ``GimbalServo()``).
        q0: Initial attitude, (4,) or (N, 4).
        omega0: Initial body rate, rad/s, (3,) or (N, 3); default zero.
        theta0: Initial gimbal angles, rad, (n,) or (N, n); default zero.
        theta_dot0: Initial gimbal rates, rad/s, (n,) or (N, n); default zero.
        method: ``"rk4"`` (batched) or an adaptive method (run by run).
        rtol: The adaptive methods' relative tolerance.
        atol: The adaptive methods' absolute tolerance.
        external_moment: As in simulate_attitude (then run by run).
        max_rate: A commanded rate beyond this (rad/s) ends that run ``"singular"``.
        progress: Called as ``progress(t, t_end)`` (s) about 20 times as the runs advance, and at the end.

    Returns:
        One :class:`AttitudeTrajectory` per controller, in their order; each ``meta`` has
        ``batched`` (True: run in lockstep) and ``batch_size``; ``wall_time`` is the batch's
        divided by N.

    Raises:
        InputTypeError: ``controllers`` is not a sequence of Controllers; and simulate_attitude's.
        ShapeError: No controllers; an initial state of the wrong shape.
        ParameterError: ``progress`` not callable, more than :data:`MAX_BATCH_VALUES` values to
            record; and simulate_attitude's.
        UnknownNameError, NonFiniteError, SignatureError, TorqueRequestError: As simulate_attitude.
    """
    runs = _controllers(controllers)
    steer, servo_, grid = _checked(spacecraft, law, runs[0], servo, method, t_end, control_dt, dt)
    if progress is not None and not callable(progress):
        raise ParameterError(f"progress must be callable as progress(t, t_end) or None, got {progress!r}")
    n, count = spacecraft.array.n, len(runs)
    if np.ndim(q0) == 2:  # one attitude per run, each named by its row
        q = np.array(
            [as_quaternion(r, f"q0[{i}]") for i, r in enumerate(_rows(q0, count, 4, "q0", "", IDENTITY))]
        )
    else:
        q = np.tile(as_quaternion(q0, "q0"), (count, 1))
    zeros = np.zeros(n)
    omega = _rows(omega0, count, 3, "omega0", " rad/s", np.zeros(3))
    theta = _rows(theta0, count, n, "theta0", " rad", zeros)
    states = np.hstack([q, omega, theta, _rows(theta_dot0, count, n, "theta_dot0", " rad/s", zeros)])
    external = _external(external_moment)
    plant = Plant(spacecraft, servo_, external)
    lockstep = (
        method == "rk4" and not plant.multibody and external is None and not steer.stateful
        and not callable(getattr(steer, "set_preview", None))
    )  # fmt: skip
    wall = time.perf_counter()
    if not lockstep:
        trajs = []
        for i, c in enumerate(runs):
            x = states[i]
            trajs.append(
                simulate_attitude(
                    spacecraft,
                    steer,
                    c,
                    t_end,
                    control_dt,
                    dt,
                    servo_,
                    x[:4],
                    x[4:7],
                    x[7 : 7 + n],
                    x[7 + n :],
                    method,
                    rtol,
                    atol,
                    external_moment,
                    max_rate,
                )
            )
            if progress is not None:
                progress(t_end * (i + 1) / count, t_end)
    else:
        t_end_, control_dt_, dt_, substeps, samples = grid
        values = count * (samples + 1) * (24 + 4 * n)
        if values > MAX_BATCH_VALUES:
            raise ParameterError(
                f"{count} runs of {samples + 1} samples would record {values:,} values, more than "
                f"MAX_BATCH_VALUES = {MAX_BATCH_VALUES:,}: split the controllers into smaller batches"
            )
        cap = positive_number(max_rate, "max_rate", "rad/s")
        loop = _Lockstep(
            spacecraft, steer, runs, servo_, plant, states, (control_dt_, dt_, substeps, samples), cap
        )
        loop.run(t_end_, progress)
        trajs = loop.pack(method, wall)
    share = (time.perf_counter() - wall) / count
    for traj in trajs:
        traj.meta["batched"] = lockstep
        traj.meta["batch_size"] = count
        traj.wall_time = share
    return trajs


class _Lockstep:
    """N closed loops advancing together: the live runs' states, the records, each run's outcome."""

    def __init__(
        self,
        spacecraft: Spacecraft,
        law: SteeringLaw,
        controllers: list[Controller],
        servo: Servo,
        plant: Plant,
        states: FloatArray,
        grid: tuple[float, float, int, int],
        max_rate: float,
    ) -> None:
        self.sc, self.law, self.controllers, self.servo, self.plant = (
            spacecraft,
            law,
            controllers,
            servo,
            plant,
        )
        self.x = states
        self.q_initial = states[:, :4].copy()
        self.control_dt, self.dt, self.substeps, self.samples = grid
        self.max_rate = max_rate
        count, n = len(controllers), spacecraft.array.n
        width = {name: int(n if w == "n" else w) for name, w in _SERIES}
        self.series = {name: np.zeros((self.samples + 1, count, w)) for name, w in width.items()}
        self.step_status = np.empty((self.samples + 1, count), dtype=object)
        self.t = np.zeros(self.samples + 1)
        self.kept = np.zeros(count, dtype=np.int64)  # samples recorded per run
        self.status = ["success"] * count
        self.message = [""] * count
        self.error: list[BaseException | None] = [None] * count
        law.reset()
        for c in controllers:
            c.reset()

    def _stop(self, i: int, status: str, message: str, error: BaseException | None = None) -> None:
        self.status[i], self.message[i], self.error[i] = status, message, error

    def _steps(
        self, live: np.ndarray, theta: FloatArray, hdot: FloatArray, t: float, k: int
    ) -> tuple[Any, np.ndarray]:
        """The law's rows for the live runs, and which of them it failed on (row by row, then)."""
        array = self.sc.array
        try:
            return self.law.rates_batch(array, theta, hdot, t), np.ones(len(live), dtype=bool)
        except LAW_FAILURES:
            pass
        steps: list[Step] = []
        good = np.ones(len(live), dtype=bool)
        for j, i in enumerate(live.tolist()):
            try:
                steps.append(self.law.rates(array, theta[j], hdot[j], t))
            except LAW_FAILURES as exc:
                if k == 0:
                    raise
                good[j] = False
                self._stop(i, "failed", f"failed at t = {t:.4f} s: {type(exc).__name__}: {exc}", exc)
        return (StepBatch.from_steps(steps, array.n) if steps else None), good

    def run(self, t_end: float, progress: Callable[[float, float], Any] | None) -> None:
        sc, array, n, servo = self.sc, self.sc.array, self.sc.array.n, self.servo
        live = np.arange(len(self.controllers))
        report = max(1, self.samples // 20)
        with np.errstate(over="ignore", invalid="ignore"):
            for k in range(self.samples + 1):
                t = t_end if k == self.samples else k * self.control_dt
                self.t[k] = t
                x = self.x[live]
                q, omega, theta, theta_dot = x[:, :4], x[:, 4:7], x[:, 7 : 7 + n], x[:, 7 + n :].copy()
                h, J = array.momentum(theta), array.jacobian(theta)
                tau, good = self._moments(live, t, q, omega, h, k)
                if not good.all():
                    live, x, q, omega, theta, theta_dot, h, J, tau = _keep(
                        good, live, x, q, omega, theta, theta_dot, h, J, tau
                    )
                if len(live) == 0:
                    break
                hdot = sc.request(tau, omega, h)
                batch, good = self._steps(live, theta, hdot, t, k)
                if not good.all():
                    live, x, q, omega, theta, theta_dot, h, J, tau, hdot = _keep(
                        good, live, x, q, omega, theta, theta_dot, h, J, tau, hdot
                    )
                if batch is None or len(live) == 0:
                    break
                stops = self._blocked(live, batch, t)
                command = servo.saturate(batch.theta_dot)
                if servo.ideal:  # the rates jump to the command (not where the run stops)
                    go = ~stops
                    theta_dot[go] = command[go]
                    x[go, 7 + n :] = command[go]
                delivered = sc.internal_moment(omega, h, np.einsum("bij,bj->bi", J, theta_dot))
                self._record(k, live, t, q, omega, tau, delivered, theta, theta_dot, h, hdot, batch)
                self.kept[live] += 1
                if stops.any():
                    go = ~stops
                    live, x, command = _keep(go, live, x, command)
                if k == self.samples or len(live) == 0:
                    break
                live = self._integrate(live, x, command, t)
                if progress is not None and (k + 1) % report == 0:
                    progress(min((k + 1) * self.control_dt, t_end), t_end)
        if progress is not None:
            progress(t_end, t_end)

    def _moments(
        self, live: np.ndarray, t: float, q: FloatArray, omega: FloatArray, h: FloatArray, k: int
    ) -> tuple[FloatArray, np.ndarray]:
        """The live controllers' moments (N, 3), and which gave one (the others' runs end "failed").

        Controllers of one class: their class's ``torques`` (vectorised for the slews and PDs).
        Mixed classes, or a ``torques`` that raises or gives a non-finite row: one by one, which
        names the runs that failed.
        """
        controllers = [self.controllers[i] for i in live.tolist()]
        kind = type(controllers[0])
        good = np.ones(len(live), dtype=bool)
        if all(type(c) is kind for c in controllers):
            try:
                tau = np.asarray(kind.torques(controllers, t, q, omega, h, self.sc), dtype=float)
                if tau.shape == (len(live), 3) and np.isfinite(tau).all():
                    return tau, good
            except LAW_FAILURES:
                pass
        tau = np.zeros((len(live), 3))
        for j, c in enumerate(controllers):
            try:
                moment = c.torque(t, q[j], omega[j], h[j], self.sc)
                tau[j] = as_vector(moment, 3, "controller torque", " N m")
            except LAW_FAILURES as exc:
                if k == 0:
                    raise
                good[j] = False
                message = f"failed at t = {t:.4f} s: {type(exc).__name__}: {exc}"
                self._stop(int(live[j]), "failed", message, exc)
        return tau, good

    def _blocked(self, live: np.ndarray, batch: StepBatch, t: float) -> np.ndarray:
        """Which live runs stop here (as simulate_attitude's ``blocked``); their statuses set."""
        rates = batch.theta_dot
        size = np.max(np.abs(rates), axis=1)
        maybe = ~np.isfinite(rates.sum(axis=1)) | (size > self.max_rate)
        if self.law.exact:
            maybe |= batch.singular.astype(bool)
        stops = np.zeros(len(live), dtype=bool)
        for j in np.flatnonzero(maybe).tolist():
            why = blocked(batch[j], self.law, self.max_rate)
            if why is not None:
                stops[j] = True
                self._stop(int(live[j]), "singular", f"stopped at t = {t:.4f} s: {why}")
        return stops

    def _record(self, k: int, live: np.ndarray, t: float, *values: Any) -> None:
        q, omega, tau, delivered, theta, theta_dot, h, hdot, batch = values
        s = self.series
        refs = []
        for i in live.tolist():
            ref = self.controllers[i].reference(t)
            refs.append(self.q_initial[i] if ref is None else ref)
        for name, v in (
            ("q", q), ("omega", omega), ("torque_cmd", tau), ("torque", delivered), ("theta", theta),
            ("theta_dot", theta_dot), ("h", h), ("hdot", hdot), ("theta_dot_cmd", batch.theta_dot),
            ("theta_dot_null", batch.null), ("torque_error", batch.torque_error),
        ):  # fmt: skip
            s[name][k, live] = v
        s["q_ref"][k, live] = np.array(refs, dtype=float) if refs else 0.0
        for name in ("m", "k", "lam", "singular", "fallback", "bound_active", "iterations"):
            s[name][k, live, 0] = getattr(batch, name)
        self.step_status[k, live] = batch.status

    def _integrate(self, live: np.ndarray, x: FloatArray, command: FloatArray, t: float) -> np.ndarray:
        """Each live run's plant over one control interval; the runs that failed leave."""
        y, errors = self.plant.rk4_rows(t, x, command, self.dt, self.substeps)
        finite = np.isfinite(y.sum(axis=1))  # as simulate_attitude's check (a NaN, an inf, a sum past 1e308)
        keep = np.ones(len(live), dtype=bool)
        for j, i in enumerate(live.tolist()):
            exc = errors[j] or (None if finite[j] else NonFiniteError("the state became non-finite"))
            if exc is not None:
                keep[j] = False
                self._stop(
                    i, "failed", f"integration failed after t = {t:.4f} s: {type(exc).__name__}: {exc}", exc
                )
        self.x[live[keep]] = y[keep]
        return live[keep]

    def pack(self, method: str, wall: float) -> list[AttitudeTrajectory]:
        """Each run's :class:`AttitudeTrajectory`, as simulate_attitude packs it."""
        trajs = []
        for i, c in enumerate(self.controllers):
            m = int(self.kept[i])
            rec = _Record()
            rec.rows["t"] = self.t[:m]
            for name, _ in _SERIES:
                v = self.series[name][:m, i]
                rec.rows[name] = v[:, 0] if v.shape[1] == 1 else v
            rec.rows["step_status"] = list(self.step_status[:m, i])
            trajs.append(
                _pack(
                    rec,
                    self.sc,
                    self.law,
                    c,
                    self.servo,
                    method,
                    self.status[i],
                    self.message[i],
                    self.error[i],
                    wall,
                    self.control_dt,
                    self.dt,
                )
            )
        return trajs
