"""The result of a closed-loop attitude run: :class:`AttitudeTrajectory`.

:func:`~qpsteer.attitude.simulate_attitude` fills it, one row per control sample; the figures and
summaries read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from qpsteer._validate import FloatArray
from qpsteer.attitude.quaternion import rotate
from qpsteer.sim.trajectory import write_npz, write_series_csv

__all__ = ["AttitudeTrajectory"]

#: Names of the per-sample arrays, in CSV column order.
_ARRAYS = (
    "t", "q", "q_ref", "error_angle", "omega", "torque_cmd", "torque", "theta", "theta_dot_cmd", "theta_dot",
    "theta_dot_null", "h", "hdot", "m", "k", "lam", "torque_error", "singular", "fallback", "bound_active",
    "iterations",
)  # fmt: skip
#: Column suffixes of the (N, 3) and (N, 4) arrays.
_SUFFIXES = {3: "xyz", 4: "0123"}


@dataclass
class AttitudeTrajectory:
    """A closed-loop run, sampled at every control step (``control_dt``), leading axis = time.

    Arrays (N samples, the state at each control instant t_k):

    - ``t`` (N,) s; ``q`` (N, 4) attitude, scalar first, body to inertial; ``q_ref`` (N, 4) the
      controller's reference (the initial attitude for a controller without one);
      ``error_angle`` (N,) rad, the angle from ``q_ref`` to ``q`` (:attr:`error_angle_deg`);
    - ``omega`` (N, 3) body rate, rad/s, body frame;
    - ``torque_cmd`` (N, 3) the internal moment the controller asked for, N m, body frame;
      ``torque`` (N, 3) the internal moment the array delivers at t_k, ``-J(theta) theta_dot -
      omega x h``, N m (with the CMG inertias: the moment on the hub, ``J_B omega_dot + omega x
      J_B omega - M_ext``, every inertial reaction in it);
    - ``theta`` (N, n) rad; ``theta_dot_cmd`` (N, n) the law's commanded rates (before the servo's
      rate limit); ``theta_dot`` (N, n) the actual gimbal rates, rad/s (for an ideal servo the rate
      held from t_k on);
    - ``h`` (N, 3) array momentum, body frame, N m s; ``hdot`` (N, 3) the law's request
      ``-torque_cmd - omega x h``, N m;
    - the steering law's Step fields: ``theta_dot_null`` (N, n) the null-motion part of the command,
      rad/s; ``m``, ``k``, ``lam`` (N,); ``torque_error`` (N, 3) ``hdot - J theta_dot_cmd`` N m;
      ``singular``, ``fallback``, ``bound_active`` (N,) booleans; ``iterations`` (N,) ints (QP
      laws); ``step_status`` (N,) strings (``Step.status``).

    ``status`` is ``"success"`` (reached ``t_end``), ``"singular"`` (stopped at a state the law
    cannot leave: rates beyond ``max_rate`` or an exact law blocked by a singular Jacobian) or
    ``"failed"`` (the law or the controller raised, or the state became non-finite); ``message``
    says what and when, and ``error`` holds the exception, if any. Every stored value is finite.
    ``inertia`` is the body inertia (3, 3), kg m^2 (the hub's with the CMG inertias);
    ``body_momentum`` (N, 3) the total angular momentum in the body frame, N m s (``J_B omega + h``,
    or with the CMG inertias ``J_s(theta) omega + sum I_g theta_dot_i g_i + h``), None in a
    trajectory made without it; ``meta`` the run's settings.
    """

    t: FloatArray
    q: FloatArray
    q_ref: FloatArray
    error_angle: FloatArray
    omega: FloatArray
    torque_cmd: FloatArray
    torque: FloatArray
    theta: FloatArray
    theta_dot_cmd: FloatArray
    theta_dot: FloatArray
    theta_dot_null: FloatArray
    h: FloatArray
    hdot: FloatArray
    m: FloatArray
    k: FloatArray
    lam: FloatArray
    torque_error: FloatArray
    singular: NDArray[np.bool_]
    fallback: NDArray[np.bool_]
    bound_active: NDArray[np.bool_]
    iterations: NDArray[np.int64]
    step_status: NDArray[np.str_]
    inertia: FloatArray
    status: str = "success"
    message: str = ""
    law: str = ""
    controller: str = ""
    method: str = "rk4"
    error: BaseException | None = None
    wall_time: float = 0.0
    meta: dict[str, Any] = field(default_factory=dict)
    body_momentum: FloatArray | None = None

    @property
    def success(self) -> bool:
        """True when the run reached ``t_end``."""
        return self.status == "success"

    @property
    def error_angle_deg(self) -> FloatArray:
        """``error_angle`` in degrees, (N,)."""
        return np.degrees(self.error_angle)

    @property
    def omega_deg(self) -> FloatArray:
        """``omega`` in deg/s, (N, 3)."""
        return np.degrees(self.omega)

    def inertial_momentum(self) -> FloatArray:
        """Total angular momentum in the inertial frame, ``R(q) H``, N m s, (N, 3).

        ``H`` is :attr:`body_momentum` (gimbal and wheel momentum included with the CMG inertias),
        or ``J_B omega + h`` for a trajectory without it.
        """
        if self.body_momentum is not None:
            return rotate(self.q, self.body_momentum)
        return rotate(self.q, self.omega @ self.inertia + self.h)

    def momentum_residual(self) -> float:
        """The largest drift of the inertial momentum from its start, relative (dimensionless).

        ``max_t |H_I(t) - H_I(0)|`` over ``max(|H_I(0)|, max_t |h(t)|)`` (the array momentum sets the
        scale of a run that starts at rest); 0 for an empty scale. Zero to round-off without an
        external moment.
        """
        H = self.inertial_momentum()
        drift = float(np.max(np.linalg.norm(H - H[0], axis=1)))
        scale = max(float(np.linalg.norm(H[0])), float(np.max(np.linalg.norm(self.h, axis=1))))
        return drift / scale if scale > 0.0 else drift

    def kinetic_energy(self) -> FloatArray:
        """The body's rotational kinetic energy ``1/2 omega . J_B omega``, J, (N,)."""
        return 0.5 * np.einsum("ni,ij,nj->n", self.omega, self.inertia, self.omega)

    def columns(self) -> dict[str, NDArray[Any]]:
        """Flat columns (``q_0`` ... ``theta_dot_4`` ... ``h_z``) for tables and CSV."""
        cols: dict[str, NDArray[Any]] = {}
        for name in _ARRAYS:
            arr = np.asarray(getattr(self, name))
            if arr.ndim == 1:
                cols[name] = arr
                continue
            width = arr.shape[1]
            tags = "" if name.startswith("theta") else _SUFFIXES.get(width, "")
            for j in range(width):
                cols[f"{name}_{tags[j] if tags else j + 1}"] = arr[:, j]
        cols["step_status"] = self.step_status
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write one row per sample (a ``#`` line: law, status, message; then a header); returns the path."""
        comment = f"law={self.law} controller={self.controller} method={self.method} status={self.status} "
        return write_series_csv(path, comment + f"message={self.message}", self.columns())

    def to_npz(self, path: str | Path) -> Path:
        """Write every array, the inertia and the status to a compressed ``.npz``; returns the path."""
        names = (*_ARRAYS, "step_status", "inertia", "status", "message", "law", "controller", "method")
        data = {name: getattr(self, name) for name in names}
        if self.body_momentum is not None:
            data["body_momentum"] = self.body_momentum
        return write_npz(path, data)
