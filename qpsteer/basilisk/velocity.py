"""Basilisk's own ``vscmgVelocitySteering`` with :class:`~qpsteer.basilisk.CMGSteering`'s Python face.

What :func:`~qpsteer.basilisk.run_problem` flies for ``law="vscmgVelocitySteering"``: the
comparison of qpsteer's laws with the steering Basilisk ships, in the same loop. The module is
configured gimbal-only (wheel weight ``W0_s = 0``, gimbal weight ``W_g = 1``, ``mu = 0``), as a
single-gimbal CMG array is steered; at rest it is qpsteer's ``mp`` of ``-torqueRequestBody``
(tested to 1e-12). It has no rate limit of its own: ``rate_limit`` (the servo's) clips, as
qpsteer's chain does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpsteer import laws as _laws
from qpsteer.attitude.spacecraft import CMGInertia
from qpsteer.basilisk.config import MAX_VSCMG, array_config_message
from qpsteer.errors import ParameterError
from qpsteer.laws.protocol import Step
from qpsteer.model.array import CMGArray, check_array
from qpsteer.model.singularity import singularity_measure

from Basilisk.architecture import messaging  # isort: skip
from Basilisk.fswAlgorithms import vscmgVelocitySteering  # isort: skip

__all__ = ["VELOCITY_STEERING", "VelocitySteering"]

#: The name ``run_problem`` and ``qpsteer slew --engine basilisk --law`` take for Basilisk's module.
VELOCITY_STEERING = "vscmgVelocitySteering"


class VelocitySteering:
    """Basilisk's ``vscmgVelocitySteering`` stepped by hand: ``command(tau, omega, angles, t)``.

    Args:
        array: The CMG array (no locked gimbals: Basilisk's module steers them all).
        inertia: The VSCMGs' inertias (its configuration message, :func:`array_config_message`).
        theta0: The initial gimbal angles, rad.
        rate_limit: Commands are clipped to it, rad/s, or None.

    Raises:
        ParameterError: An array with locked gimbals.
    """

    gyroscopic = "none"  # Basilisk's chain: omega x h is nowhere in its request

    def __init__(self, array: CMGArray, inertia: CMGInertia, theta0: Any, rate_limit: float | None) -> None:
        array = check_array(array)
        if array.parent is not None:
            raise ParameterError(
                f"{VELOCITY_STEERING} steers every gimbal: it takes no array with locked ones"
            )
        self.whole = self.steered = array
        self.n_total = array.n
        self.free = list(range(array.n))
        self.rate_limit = rate_limit
        self.law = _laws.get("mp")  # what it is at rest: the exact-law rule of a blocked step
        self.last_step: Step | None = None
        module = vscmgVelocitySteering.VscmgVelocitySteering()
        module.ModelTag = VELOCITY_STEERING
        module.setW0_s([0.0] * array.n)
        module.setW_g([1.0] * array.n)
        module.setMu(0.0)
        self._torque, self._nav = messaging.CmdTorqueBodyMsg(), messaging.NavAttMsg()
        self._speeds, self._guide = messaging.VSCMGSpeedMsg(), messaging.AttGuidMsg()
        self._params = messaging.VSCMGArrayConfigMsg().write(array_config_message(array, theta0, inertia))
        self._guide.write(messaging.AttGuidMsgPayload())
        module.vscmgParamsInMsg.subscribeTo(self._params)
        module.vehControlInMsg.subscribeTo(self._torque)
        module.attNavInMsg.subscribeTo(self._nav)
        module.attGuideInMsg.subscribeTo(self._guide)
        module.speedsInMsg.subscribeTo(self._speeds)
        module.SelfInit()  # a C++ module stepped by hand crashes without it
        module.Reset(0)
        self.module = module
        self._pad = [0.0] * (MAX_VSCMG - array.n)
        self._speeds0 = list(self._params.read().Omega0List)  # read once, not every step

    def command(self, tau: Any, omega: Any, angles: Any, t: float, speeds: Any = None) -> list[float]:
        """Basilisk's gimbal-rate commands, rad/s, clipped to ``rate_limit``; sets :attr:`last_step`.

        ``speeds``: the wheel speeds, rad/s (default: ``h0 / IW1`` of the configuration message).
        """
        n = self.n_total
        nanos = round(t * 1e9)
        torque = messaging.CmdTorqueBodyMsgPayload()
        torque.torqueRequestBody = [float(x) for x in tau[:3]]
        self._torque.write(torque, nanos)
        nav = messaging.NavAttMsgPayload()
        nav.omega_BN_B = [float(x) for x in omega[:3]]
        self._nav.write(nav, nanos)
        state = messaging.VSCMGSpeedMsgPayload()
        state.gimbalAngles = [float(x) for x in angles[:n]] + self._pad
        if speeds is not None:
            state.wheelSpeeds = [float(x) for x in speeds[:n]] + self._pad
        else:
            state.wheelSpeeds = self._speeds0
        self._speeds.write(state, nanos)
        self.module.UpdateState(nanos)
        rates = np.array(self.module.vscmgRefStatesOutMsg.read().gimbalRates[:n], dtype=float)
        theta = np.array([float(x) for x in angles[:n]])
        J = self.whole.jacobian(theta)
        hdot = -np.array(torque.torqueRequestBody)
        m = float(singularity_measure(J))
        self.last_step = Step(
            theta_dot=rates, particular=rates, null=np.zeros(n), m=m, k=0.0, torque_error=hdot - J @ rates,
            singular=m <= 1e-12 * float(self.whole.h_ref) ** 3, status="basilisk",
        )  # fmt: skip
        limit = self.rate_limit
        return [float(np.clip(r, -limit, limit)) if limit is not None else float(r) for r in rates]
