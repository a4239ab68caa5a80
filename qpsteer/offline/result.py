"""The result of an offline solve: :class:`OfflineResult`, and its conversion to a core Trajectory.

The global IKP (:func:`qpsteer.offline.solve_ikp`) and the pointwise IKP
(:meth:`qpsteer.offline.PointwiseResult.as_offline`) both return one; :meth:`OfflineResult.to_trajectory`
turns it into a :class:`~qpsteer.Trajectory`, so the figures and summary tables treat an offline
plan like any simulated run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, check_finite, real_array
from qpsteer.errors import ShapeError
from qpsteer.model.array import CMGArray, check_array, locked_meta
from qpsteer.model.singularity import measure_gradient, null_projection, torque_projection
from qpsteer.sim.simulator import Trajectory

__all__ = ["OfflineResult"]


@dataclass(frozen=True)
class OfflineResult:
    """An offline (IKP) gimbal-angle trajectory and how the solve went.

    Attributes:
        t: Sample times, s, shape (N,).
        theta: Gimbal angles, rad, shape (N, n).
        theta_dot: Forward-difference gimbal rates ``(theta_{k+1} - theta_k) / dt``, rad/s, shape
            (N, n), the last row repeated. With the gimbals moving linearly between samples these
            are the rates actually flown, and the rate constraint bounds them exactly.
        h: Momentum achieved ``f(theta_k)``, N m s, shape (N, 3).
        h_ref: Momentum requested ``h_k``, N m s, shape (N, 3).
        m: Singularity measure at each sample, shape (N,).
        constraint_violation: ``max_k |f(theta_k) - h_k|_inf``, N m s.
        status: IPOPT's return status (``"Solve_Succeeded"``), or a qpsteer status for a request
            rejected before solving (``"Outside_Envelope"``).
        success: IPOPT reported success.
        iterations: IPOPT iterations.
        solve_time: IPOPT wall time, s.
        objective: Final objective value.
        dt: Sample interval, s.
        rate_limit: The gimbal rate limit imposed, rad/s.
        build_time: Time to build the problem and the initial guess (including simulating a local
            law for the warm start), s.
        method: ``"ikp"`` (global) or ``"pointwise"``.
        maneuver: The maneuver name, if built from one.
        info: Other details (objective name, weights, initial guess used).
    """

    t: FloatArray
    theta: FloatArray
    theta_dot: FloatArray
    h: FloatArray
    h_ref: FloatArray
    m: FloatArray
    constraint_violation: float
    status: str
    success: bool
    iterations: int
    solve_time: float
    objective: float
    dt: float
    rate_limit: float
    build_time: float = 0.0
    method: str = "ikp"
    maneuver: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def min_m(self) -> float:
        """Smallest singularity measure along the path."""
        return float(np.min(self.m))

    @property
    def max_rate(self) -> float:
        """Largest gimbal rate magnitude, rad/s."""
        return float(np.max(np.abs(self.theta_dot)))

    @property
    def total_time(self) -> float:
        """Build (including warm start) plus solve time, s."""
        return self.build_time + self.solve_time

    def torque_error(self) -> FloatArray:
        r"""Torque error per sample interval, N m, shape (N, 3), the last row repeated.

        ``(h_ref[k+1] - h_ref[k]) / dt - (h[k+1] - h[k]) / dt``: the requested minus the delivered
        mean torque over each interval. It is of the order of ``constraint_violation / dt``: the
        momentum is exact at the samples, which is what attitude control integrates.
        """
        if self.t.size < 2:
            return np.zeros((self.t.size, 3))
        err = (np.diff(self.h_ref, axis=0) - np.diff(self.h, axis=0)) / self.dt
        return np.vstack([err, err[-1:]])

    def to_trajectory(self, array: CMGArray, hdot: ArrayLike | None = None, name: str = "ikp") -> Trajectory:
        """This result as a core :class:`~qpsteer.Trajectory` (for the plots and summary tables).

        The rates are split as a local law's would be: ``theta_dot_particular = J^+ J theta_dot``
        (row space of J) and ``theta_dot_null`` the rest.

        Args:
            array: The CMG array it was solved for.
            hdot: Requested torque per sample, N m, shape (N, 3); default the forward differences of
                ``h_ref``. The trajectory's ``torque_error`` is ``hdot`` minus the delivered mean
                torque ``(h[k+1] - h[k]) / dt`` (see :meth:`torque_error`).
            name: The ``law`` label.

        Returns:
            A Trajectory with ``method = "offline"``, status ``"success"`` when the solve succeeded
            and ``"failed"`` otherwise.

        Raises:
            InputTypeError: ``array`` is not a CMGArray, or ``hdot`` is not real numbers.
            ShapeError: ``array`` has another number of CMGs, or ``hdot`` is not (N, 3).
            NonFiniteError: ``hdot`` has NaN or inf.
        """
        check_array(array)
        if array.n != self.theta.shape[1]:
            raise ShapeError(f"array has {array.n} CMGs, this result {self.theta.shape[1]}")
        N = self.t.size
        if hdot is None:
            ref = np.diff(self.h_ref, axis=0) / self.dt if N > 1 else np.zeros((0, 3))
            hd = np.vstack([ref, ref[-1:] if N > 1 else np.zeros((1, 3))])
        else:
            hd = real_array(hdot, "hdot", f"shape ({N}, 3) N m")
            if hd.shape != (N, 3):
                raise ShapeError(f"hdot must have shape ({N}, 3) N m, got {hd.shape}")
            check_finite(hd, "hdot")
        delivered = np.diff(self.h, axis=0) / self.dt if N > 1 else np.zeros((0, 3))
        delivered = np.vstack([delivered, delivered[-1:] if N > 1 else np.zeros((1, 3))])
        J = array.jacobian(self.theta)
        particular = np.array([np.linalg.pinv(j) @ (j @ r) for j, r in zip(J, self.theta_dot, strict=True)])
        null = self.theta_dot - particular
        grads = np.array([measure_gradient(array, th) for th in self.theta])
        ok = self.success
        return Trajectory(
            t=self.t.copy(),
            theta=self.theta.copy(),
            theta_dot=self.theta_dot.copy(),
            theta_dot_particular=particular,
            theta_dot_null=null,
            h=self.h.copy(),
            hdot=hd,
            m=self.m.copy(),
            k=np.zeros(N),
            lam=np.zeros(N),
            torque_error=hd - delivered,
            null_projection=np.array([null_projection(g, j) for g, j in zip(grads, J, strict=True)]),
            torque_projection=np.array(
                [torque_projection(g, p) for g, p in zip(grads, particular, strict=True)]
            ),
            singular=self.m < 1e-9,
            fallback=np.zeros(N, dtype=bool),
            status="success" if ok else "failed",
            message=f"{name}: IPOPT {self.status} after {self.iterations} iterations, "
            f"constraint violation {self.constraint_violation:.2e} N m s",
            law=name,
            maneuver=self.maneuver,
            method="offline",
            t_end=float(self.t[-1]),
            wall_time=self.total_time,
            meta={
                "offline": self.method,
                "ipopt_status": self.status,
                "solve_time": self.solve_time,
                **locked_meta(array),
            },
        )
