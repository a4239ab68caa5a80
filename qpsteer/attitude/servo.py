r"""Gimbal servos: how the actual gimbal rates follow the steering law's commands.

A servo is sampled with the controller: at each control step it receives the commanded rates
:math:`\dot\theta_{cmd}` (rad/s, shape (n,)) and holds them until the next step (zero-order hold).

- :class:`GimbalServo`: a first-order speed loop, the actual rates :math:`\dot\theta` being states
  of the plant:

  .. math:: \ddot\theta = \mathrm{sat}_a\big(\omega_s (\mathrm{sat}_r(\dot\theta_{cmd}) - \dot\theta)\big),

  with the bandwidth :math:`\omega_s` (1/s; Valk et al. 2018, Table 2: 40 1/s), the command clipped
  to the rate limit r (rad/s) and the acceleration clipped to a (rad/s^2) when given. The rates
  approach the clipped command, so they never leave [-r, r] once inside.
- :class:`ComputedTorqueServo`: the same acceleration, exactly, whatever the spacecraft model:
  with the gimbal and wheel inertias (``Spacecraft(cmg_inertia=...)``) its motor torque cancels
  every reaction on the gimbal (Valk et al.'s servo, their ``get_u.m``).
- :class:`IdealServo`: the rates equal the (optionally clipped) command from the step on.

Without the inertias :class:`GimbalServo` and :class:`ComputedTorqueServo` are the same model.
With them, :class:`GimbalServo` is a speed loop whose motor torque is :math:`I_g` times the
acceleration above, and the gimbal's reaction torques (:mod:`qpsteer.attitude.spacecraft`) make its
actual acceleration differ from it. An ideal servo cannot drive a gimbal with inertia.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, float_list, real_number
from qpsteer.errors import ParameterError
from qpsteer.qp.limits import DEFAULT_RATE_LIMIT

__all__ = ["ComputedTorqueServo", "GimbalServo", "IdealServo", "Servo"]


def _limit(value: Any, name: str, unit: str) -> float | None:
    if value is None:
        return None
    v = real_number(value, name, unit=unit)
    if v <= 0.0:
        raise ParameterError(f"{name} must be > 0 {unit} (or None for no limit), got {v!r}")
    return v


class Servo:
    """The common part of the servos: the rate limit applied to the command."""

    #: True when the rates jump to the command (no servo dynamics).
    ideal: bool = True
    #: True when, with gimbal inertia, the servo sets the motor torque, not the acceleration.
    torque_loop: bool = False

    def __init__(self, rate_limit: float | None = None) -> None:
        self.rate_limit = _limit(rate_limit, "rate_limit", "rad/s")

    def saturate(self, command: FloatArray) -> FloatArray:
        """The command clipped to ``[-rate_limit, rate_limit]``, rad/s, (n,) or (N, n); no limit: a copy."""
        if self.rate_limit is None:
            return np.array(command, dtype=float)
        high = self.rate_limit
        low = -high
        if np.ndim(command) == 2:  # rows of commands (simulate_attitude_batch)
            return np.clip(command, low, high)
        return np.array([min(max(v, low), high) for v in float_list(command)])  # np.clip's values, NaN kept

    def acceleration(self, command: list[float], theta_dot: list[float]) -> list[float]:
        """Gimbal accelerations (rad/s^2, n floats) for the held, clipped ``command`` and rates ``theta_dot``.

        Plain Python floats (the plant's right-hand side works in floats: numpy costs more than the
        arithmetic on n = 4 values).
        """
        return [0.0] * len(theta_dot)

    def params(self) -> dict[str, Any]:
        """The parameters, for reprs and trajectory metadata."""
        return {"rate_limit": self.rate_limit}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"


class IdealServo(Servo):
    """Rates equal to the commands, clipped at ``rate_limit`` (rad/s) when one is given.

    Args:
        rate_limit: Gimbal rate limit, rad/s, > 0, or None (the default: no limit).

    Raises:
        ParameterError: ``rate_limit`` is not a finite number > 0 (or None).
    """

    ideal = True


class GimbalServo(Servo):
    """A first-order gimbal speed loop with rate and acceleration limits (module docstring).

    Args:
        bandwidth: Speed-loop gain, 1/s (time constant ``1 / bandwidth``), > 0.
        rate_limit: Gimbal rate limit, rad/s, > 0, or None for none. The command is clipped to it.
        accel_limit: Gimbal acceleration limit, rad/s^2, > 0, or None (the default) for none.

    Raises:
        ParameterError: A parameter is not a finite number > 0 (or None where allowed).
    """

    ideal = False
    torque_loop = True

    def __init__(
        self,
        bandwidth: float = 40.0,
        rate_limit: float | None = DEFAULT_RATE_LIMIT,
        accel_limit: float | None = None,
    ):
        super().__init__(rate_limit)
        bw = _limit(bandwidth, "bandwidth", "1/s")
        if bw is None:
            raise ParameterError("bandwidth must be a finite number > 0 (1/s), got None")
        self.bandwidth = bw
        self.accel_limit = _limit(accel_limit, "accel_limit", "rad/s^2")

    def acceleration(self, command: list[float], theta_dot: list[float]) -> list[float]:
        """``sat_a(bandwidth (command - theta_dot))``, rad/s^2 (n floats); ``command`` already clipped."""
        bw = self.bandwidth
        accel = [bw * (u - w) for u, w in zip(command, theta_dot)]
        a = self.accel_limit
        if a is not None:
            accel = [a if v > a else -a if v < -a else v for v in accel]
        return accel

    def params(self) -> dict[str, Any]:
        """The parameters, for reprs and trajectory metadata."""
        return {"bandwidth": self.bandwidth, "rate_limit": self.rate_limit, "accel_limit": self.accel_limit}


class ComputedTorqueServo(GimbalServo):
    """A computed-torque gimbal servo: the acceleration ``sat_a(bandwidth (command - rate))``, exactly.

    Its motor cancels every reaction torque (Valk, Berry and Vallery 2018, ``get_u.m``).

    Without the CMG inertias it is :class:`GimbalServo`. Args and Raises as for :class:`GimbalServo`.
    """

    torque_loop = False
