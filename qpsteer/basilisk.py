r"""qpsteer's steering laws inside Basilisk (AVSLab): a drop-in for ``vscmgVelocitySteering``.

Basilisk (``pip install bsk``; the ``basilisk`` extra) models a spacecraft with variable-speed CMGs
(``vscmgStateEffector``); its only CMG steering module, ``vscmgVelocitySteering``, is a gimbal-only
Moore-Penrose inverse. :class:`CMGSteering` is a Basilisk module that runs any qpsteer law instead.
``import qpsteer`` never imports Basilisk; ``import qpsteer.basilisk`` does, and without it raises
:class:`~qpsteer.errors.OptionalDependencyError` (an ImportError) naming the extra.

**Conventions** (one to one, held by tests to 1e-12): qpsteer's CMG i is Basilisk's VSCMG with

- ``ggHat_B = g_i`` (gimbal axis), ``gsHat0_B = r_i`` (spin axis at zero angle),
  ``gtHat0_B = g_i x r_i`` (the torque axis), ``gamma = theta_i``;
- ``IW1 * Omega = h0_i``: the wheel's spin momentum is the rotor momentum.

Basilisk's ``CmdTorqueBodyMsgPayload.torqueRequestBody`` is qpsteer's internal moment tau (the
moment the array puts on the body). qpsteer's loop asks the law for :math:`\dot h = -\tau - \omega
\times h`; Basilisk's chain cancels :math:`\omega \times h` nowhere. :class:`CMGSteering` makes the
choice visible: ``gyroscopic="cancel"`` (default, qpsteer's request) or ``"none"`` (Basilisk's).

**Not here yet** (issue 28 asks for them): ``run_problem`` with Basilisk as the truth model and
``qpsteer slew --engine basilisk``, ``lock``/``unlock`` of a gimbal during a run, the C++ module
around the generated C, the benchmark and the docs comparison against ``vscmgVelocitySteering``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from qpsteer import laws as _laws
from qpsteer._validate import FloatArray, as_vector, positive_number
from qpsteer.errors import OptionalDependencyError, ParameterError, QpsteerError, UnknownNameError
from qpsteer.model.array import CMGArray, check_array

try:
    from Basilisk.architecture import bskLogging, messaging, sysModel
except ImportError as _exc:  # pragma: no cover - the Basilisk environment has it, the main one not
    raise OptionalDependencyError(
        f'qpsteer.basilisk needs Basilisk: pip install "qpsteer[basilisk]" (Basilisk, about 75 MB) ({_exc})'
    ) from _exc

__all__ = ["GYROSCOPIC", "ON_ERROR", "CMGSteering", "array_from_vscmgs", "vscmg_configs"]

#: ``CMGSteering(gyroscopic=...)``: cancel omega x h in the request (qpsteer's loop) or not (Basilisk's).
GYROSCOPIC = ("cancel", "none")
#: ``CMGSteering(on_error=...)``: what a step does when the law raises.
ON_ERROR = ("hold", "zero", "raise")


def _vector(v: FloatArray) -> list[list[float]]:
    return [[float(x)] for x in v]


def vscmg_configs(
    array: CMGArray,
    theta0: Any = None,
    rotor_inertia: float = 0.02,
    gimbal_inertia: float = 0.0,
) -> list[Any]:
    """One ``VSCMGConfigMsgPayload`` per CMG of ``array`` (the conventions of the module docstring).

    Args:
        array: The CMG array (every gimbal; a ``with_locked`` array is described by its parent).
        theta0: Initial gimbal angles, rad, (n,) (the parent's n for a locked array); default zero.
        rotor_inertia: The wheel's spin inertia IW1, kg m^2, > 0: the wheel speed is ``h0 / IW1``
            (Basilisk cannot model a massless rotor: with a 1 ms step keep ``Omega dt`` to a few rad).
        gimbal_inertia: The gimbal frame's inertias IG1 = IG2 = IG3, kg m^2, >= 0.

    Raises:
        ParameterError, ShapeError: A bad inertia or ``theta0``.
    """
    whole = check_array(array)
    whole = whole.parent if whole.parent is not None else whole
    theta = np.zeros(whole.n) if theta0 is None else as_vector(theta0, whole.n, "theta0", " rad")
    iw1 = positive_number(rotor_inertia, "rotor_inertia", "kg m^2")
    ig = float(gimbal_inertia)
    if not np.isfinite(ig) or ig < 0.0:
        raise ParameterError(f"gimbal_inertia must be a finite number >= 0 kg m^2, got {gimbal_inertia!r}")
    torque = whole.torque_axes
    configs = []
    for i in range(whole.n):
        c = messaging.VSCMGConfigMsgPayload()
        c.ggHat_B = _vector(whole.gimbal_axes[i])
        c.gsHat0_B = _vector(whole.rotor_axes[i])
        c.gtHat0_B = _vector(torque[i])
        c.gamma = float(theta[i])
        c.IW1 = iw1
        c.IW2 = c.IW3 = 0.5 * iw1
        c.IG1 = c.IG2 = c.IG3 = ig
        c.Omega = float(whole.h0[i]) / iw1
        configs.append(c)
    return configs


def array_from_vscmgs(configs: Sequence[Any]) -> CMGArray:
    """The CMG array the VSCMG ``configs`` describe (gimbal and spin axes, ``h0 = IW1 * Omega``).

    Raises:
        ParameterError: A configuration whose axes are not unit and orthogonal (to 1e-9), or a
            wheel at rest.
    """
    g = np.array([np.ravel(c.ggHat_B) for c in configs], dtype=float)
    r = np.array([np.ravel(c.gsHat0_B) for c in configs], dtype=float)
    h0 = np.array([float(c.IW1) * float(c.Omega) for c in configs])
    if np.any(np.abs(np.linalg.norm(g, axis=1) - 1.0) > 1e-9) or np.any(np.abs(np.sum(g * r, axis=1)) > 1e-9):
        raise ParameterError("every VSCMG needs unit, orthogonal ggHat_B and gsHat0_B")
    if np.any(h0 <= 0.0):
        raise ParameterError(f"every VSCMG needs a spinning wheel (IW1 * Omega > 0), got {h0.tolist()}")
    return CMGArray(g, r, h0)


class CMGSteering(sysModel.SysModel):  # type: ignore[misc]
    """A Basilisk module that steers the VSCMG gimbals with a qpsteer law (for ``vscmgVelocitySteering``).

    Messages (Basilisk's names): ``vehControlInMsg`` (CmdTorqueBodyMsg: the internal moment wanted),
    ``attNavInMsg`` (NavAttMsg: the body rate, for ``gyroscopic="cancel"``), ``speedsInMsg``
    (VSCMGSpeedMsg: the gimbal angles) in; ``vscmgRefStatesOutMsg`` (VSCMGRefStatesMsg: the gimbal
    rate commands, rad/s; wheel accelerations zero) out. ``Reset`` resets the law; ``UpdateState``
    evaluates it once.

    Args:
        array: The CMG array; a ``with_locked`` array steers its free gimbals (the locked ones get 0).
        law: A qpsteer law or a registered name.
        rate_limit: Commands are clipped to it, rad/s (default 2), or None.
        gyroscopic: ``"cancel"`` (default) or ``"none"`` (:data:`GYROSCOPIC`).
        on_error: ``"hold"`` (default: the last command, and a warning logged), ``"zero"`` or
            ``"raise"`` (:data:`ON_ERROR`; an exception inside ``UpdateState`` aborts a Basilisk run
            with "SWIG director method error").

    Attributes:
        last_step: The law's last :class:`~qpsteer.laws.Step` (m, k, singular, fallback, torque
            error), or None.
        last_error: The last exception a step raised, or None.

    Raises:
        UnknownNameError: An unknown law, ``gyroscopic`` or ``on_error``.
        ParameterError: ``rate_limit`` not > 0.
    """

    def __init__(
        self,
        array: CMGArray,
        law: _laws.SteeringLaw | str,
        rate_limit: float | None = 2.0,
        gyroscopic: str = "cancel",
        on_error: str = "hold",
    ) -> None:
        if gyroscopic not in GYROSCOPIC:
            raise UnknownNameError(f"gyroscopic must be one of {', '.join(GYROSCOPIC)}, got {gyroscopic!r}")
        if on_error not in ON_ERROR:
            raise UnknownNameError(f"on_error must be one of {', '.join(ON_ERROR)}, got {on_error!r}")
        super().__init__()
        self.ModelTag = "qpsteerCMGSteering"
        self.array = check_array(array)
        self.law = _laws.get(law) if isinstance(law, str) else law
        self.rate_limit = None if rate_limit is None else positive_number(rate_limit, "rate_limit", "rad/s")
        self.gyroscopic, self.on_error = gyroscopic, on_error
        whole = self.array.parent if self.array.parent is not None else self.array
        self.n_total = whole.n
        self.free = list(self.array.free) if self.array.parent is not None else list(range(self.array.n))
        self.vehControlInMsg = messaging.CmdTorqueBodyMsgReader()
        self.attNavInMsg = messaging.NavAttMsgReader()
        self.speedsInMsg = messaging.VSCMGSpeedMsgReader()
        self.vscmgRefStatesOutMsg = messaging.VSCMGRefStatesMsg()
        self.last_step: _laws.Step | None = None
        self.last_error: BaseException | None = None
        self._command = np.zeros(self.n_total)
        if getattr(self, "bskLogger", None) is None:  # a Python module gets none of its own
            self.bskLogger = bskLogging.BSKLogger()

    def Reset(self, CurrentSimNanos: int) -> None:
        """Reset the law and the held command (Basilisk calls it at initialisation)."""
        self.law.reset()
        self._command = np.zeros(self.n_total)
        self.last_step, self.last_error = None, None

    def command(self, tau: FloatArray, omega: FloatArray, angles: FloatArray, t: float) -> FloatArray:
        """The gimbal-rate commands, rad/s, (n_total,).

        For the internal moment tau (N m), the body rate omega (rad/s) and the gimbal angles (rad,
        n_total) at time t (s).
        """
        theta = angles[self.free]
        h = self.array.momentum(theta)
        hdot = -tau - (np.cross(omega, h) if self.gyroscopic == "cancel" else 0.0)
        step = self.law.rates(self.array, theta, hdot, t)
        rates = step.theta_dot
        if self.rate_limit is not None:
            rates = np.clip(rates, -self.rate_limit, self.rate_limit)
        out = np.zeros(self.n_total)
        out[self.free] = rates
        self.last_step = step
        return out

    def UpdateState(self, CurrentSimNanos: int) -> None:
        """Read the messages, evaluate the law once, write the gimbal-rate commands."""
        tau = np.array(self.vehControlInMsg().torqueRequestBody, dtype=float)
        nav = self.attNavInMsg() if self.attNavInMsg.isLinked() else None
        omega = np.zeros(3) if nav is None else np.array(nav.omega_BN_B, dtype=float)
        angles = np.array(self.speedsInMsg().gimbalAngles, dtype=float)[: self.n_total]
        try:
            self._command = self.command(tau, omega, angles, CurrentSimNanos * 1e-9)
            self.last_error = None
        except (QpsteerError, ArithmeticError, np.linalg.LinAlgError) as exc:
            self.last_error = exc
            if self.on_error == "raise":
                raise
            # BSK_ERROR raises a BasiliskError, which would end the run: a warning
            self.bskLogger.bskLog(bskLogging.BSK_WARNING, f"qpsteer: {exc}")
            if self.on_error == "zero":
                self._command = np.zeros(self.n_total)
        payload = messaging.VSCMGRefStatesMsgPayload()
        rates = list(payload.gimbalRates)
        rates[: self.n_total] = self._command.tolist()
        payload.gimbalRates = rates
        self.vscmgRefStatesOutMsg.write(payload, CurrentSimNanos, self.moduleID)
