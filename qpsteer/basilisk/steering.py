"""``CMGSteering``: a Basilisk module that steers the VSCMG gimbals with a qpsteer law.

A drop-in for Basilisk's ``vscmgVelocitySteering``: the same messages in and out. Each
``UpdateState`` reads each message once, forms the request in scalar code (3-vectors), evaluates the
law once, clips to the rate limit and writes the gimbal-rate commands.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from qpsteer import laws as _laws
from qpsteer._validate import FloatArray, positive_number, real_number
from qpsteer.basilisk.config import MAX_VSCMG, whole_array
from qpsteer.errors import LockedGimbalError, QpsteerError, UnknownNameError
from qpsteer.model.array import CMGArray, check_array

from Basilisk.architecture import bskLogging, messaging, sysModel  # isort: skip

__all__ = ["GYROSCOPIC", "HISTORY", "ON_ERROR", "CMGSteering", "history_arrays"]

#: ``CMGSteering(gyroscopic=...)``: cancel omega x h in the request (qpsteer's loop) or not (Basilisk's).
GYROSCOPIC = ("cancel", "none")
#: ``CMGSteering(on_error=...)``: what a step does when the law raises.
ON_ERROR = ("hold", "zero", "raise")
#: The per-step diagnostics ``CMGSteering(record=True)`` keeps (:meth:`CMGSteering.history`).
HISTORY = ("t", "m", "k", "singular", "fallback", "torque_error", "failed", "locked")
_FAILURES = (QpsteerError, ArithmeticError, np.linalg.LinAlgError)


class CMGSteering(sysModel.SysModel):  # type: ignore[misc]
    """A Basilisk module that steers the VSCMG gimbals with a qpsteer law (for ``vscmgVelocitySteering``).

    Messages (Basilisk's names): ``vehControlInMsg`` (CmdTorqueBodyMsg: the internal moment wanted),
    ``attNavInMsg`` (NavAttMsg: the body rate, for ``gyroscopic="cancel"``; optional), ``speedsInMsg``
    (VSCMGSpeedMsg: the gimbal angles) in; ``vscmgRefStatesOutMsg`` (VSCMGRefStatesMsg: the gimbal
    rate commands, rad/s; wheel accelerations zero) out. ``Reset`` resets the law; ``UpdateState``
    evaluates it once.

    Args:
        array: The CMG array in Basilisk's order (:func:`~qpsteer.basilisk.vscmg_configs`); a
            ``with_locked`` array steers its free gimbals, and its locked ones are held at their angles.
        law: A qpsteer law or a registered name.
        rate_limit: Commands are clipped to it, rad/s (default 2), or None.
        gyroscopic: ``"cancel"`` (default) or ``"none"`` (:data:`GYROSCOPIC`).
        on_error: ``"hold"`` (default: the last command, and a warning logged), ``"zero"`` or
            ``"raise"`` (:data:`ON_ERROR`; an exception inside ``UpdateState`` aborts a Basilisk run
            with "SWIG director method error").
        hold_gain: The position loop that holds a locked gimbal at its angle, 1/s: its rate command
            is ``-hold_gain (angle - held)`` (clipped). 0 commands 0 rad/s (the gimbal then drifts).
        record: Keep every step's diagnostics (:meth:`history`).

    Attributes:
        last_step: The law's last :class:`~qpsteer.laws.Step` (m, k, singular, fallback, torque
            error), or None.
        last_error: The last exception a step raised, or None.
        steered: The array the law steers now (the free gimbals, after :meth:`lock`).

    Raises:
        UnknownNameError: An unknown law, ``gyroscopic`` or ``on_error``.
        ParameterError: ``rate_limit`` not > 0, ``hold_gain`` not >= 0.
    """

    def __init__(
        self,
        array: CMGArray,
        law: _laws.SteeringLaw | str,
        rate_limit: float | None = 2.0,
        gyroscopic: str = "cancel",
        on_error: str = "hold",
        hold_gain: float = 10.0,
        record: bool = False,
    ) -> None:
        if gyroscopic not in GYROSCOPIC:
            raise UnknownNameError(f"gyroscopic must be one of {', '.join(GYROSCOPIC)}, got {gyroscopic!r}")
        if on_error not in ON_ERROR:
            raise UnknownNameError(f"on_error must be one of {', '.join(ON_ERROR)}, got {on_error!r}")
        array = check_array(array)
        law = _laws.get(law) if isinstance(law, str) else law
        limit = None if rate_limit is None else positive_number(rate_limit, "rate_limit", "rad/s")
        gain = positive_number(hold_gain, "hold_gain", "1/s", allow_zero=True)
        super().__init__()
        self.ModelTag = "qpsteerCMGSteering"
        self.law = law
        self.rate_limit = limit
        self.gyroscopic, self.on_error = gyroscopic, on_error
        self.hold_gain = gain
        self.whole = whole_array(array)
        self.n_total = self.whole.n
        self._rotor = [tuple(v) for v in self.whole.R.T.tolist()]  # h0_i r_i
        self._torque = [tuple(v) for v in self.whole.T.T.tolist()]  # h0_i t_i
        self._held: dict[int, float | None] = dict(zip(array.locked, array.locked_angles.tolist()))
        self._initial_held = dict(self._held)
        self._set_steered()
        self.vehControlInMsg = messaging.CmdTorqueBodyMsgReader()
        self.attNavInMsg = messaging.NavAttMsgReader()
        self.speedsInMsg = messaging.VSCMGSpeedMsgReader()
        self.vscmgRefStatesOutMsg = messaging.VSCMGRefStatesMsg()
        self.last_step: _laws.Step | None = None
        self.last_error: BaseException | None = None
        self.record = bool(record)
        self._history: dict[str, list[Any]] = {name: [] for name in HISTORY}
        self._command = [0.0] * self.n_total
        self._payload = messaging.VSCMGRefStatesMsgPayload()
        self._pad = [0.0] * (MAX_VSCMG - self.n_total)
        if getattr(self, "bskLogger", None) is None:  # a Python module gets none of its own
            self.bskLogger = bskLogging.BSKLogger()

    # -- the gimbals the law steers ---------------------------------------------------------------
    def _set_steered(self) -> None:
        """Rebuild the steered array from the held gimbals (angles known), and its scalar constants."""
        known = {j: a for j, a in self._held.items() if a is not None}
        if known:
            indices = sorted(known)
            self.steered = self.whole.with_locked(indices, [known[j] for j in indices])
        else:
            self.steered = self.whole
        self.free = list(self.steered.free)

    @property
    def locked(self) -> dict[int, float | None]:
        """The held gimbals: index (Basilisk's numbering) -> held angle, rad (None: at the next step)."""
        return dict(self._held)

    def lock(self, j: int, angle: float | None = None) -> None:
        """Gimbal ``j`` failed: hold it at ``angle`` (rad; None: where it is at the next step).

        The law steers the other gimbals from the next step on (it is reset: its warm starts are
        for the old set); the held gimbal's command is the position loop's (``hold_gain``).

        Raises:
            LockedGimbalError: ``j`` not an index of the array, or fewer than 3 gimbals left free.
            ParameterError: ``angle`` not a finite number.
        """
        j = self._index(j)
        held = None if angle is None else real_number(angle, "angle", unit="rad")
        if len(self._held) + (j not in self._held) > self.n_total - 3:
            raise LockedGimbalError(
                f"locking gimbal {j} leaves {self.n_total - len(self._held) - 1} free: at least 3 are needed"
            )
        self._held[j] = held
        if held is not None:
            self._set_steered()
        self.law.reset()

    def unlock(self, j: int) -> None:
        """Return gimbal ``j`` to the law (it is reset, as by :meth:`lock`).

        Raises:
            LockedGimbalError: ``j`` is not held.
        """
        j = self._index(j)
        if j not in self._held:
            raise LockedGimbalError(f"gimbal {j} is not locked (locked: {sorted(self._held)})")
        del self._held[j]
        self._set_steered()
        self.law.reset()

    def _index(self, j: Any) -> int:
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 0 <= int(j) < self.n_total:
            raise LockedGimbalError(f"gimbal index must be an int in [0, {self.n_total}), got {j!r}")
        return int(j)

    # -- the step ---------------------------------------------------------------------------------
    def Reset(self, CurrentSimNanos: int) -> None:
        """Reset the law, the held command, the history and the locks to the array's (Basilisk calls it)."""
        self._held = dict(self._initial_held)
        self._set_steered()
        self.law.reset()
        self._command = [0.0] * self.n_total
        self.last_step, self.last_error = None, None
        self._history = {name: [] for name in HISTORY}

    def momentum(self, angles: list[float]) -> tuple[float, float, float]:
        """The whole array's momentum at its ``angles`` (rad; a held gimbal's where it is), N m s.

        Scalar code on 3-vectors, (3,) floats: ``sum h0_i (r_i cos + t_i sin)``, the sum in the
        order of ``qpsteer.model.symbolic.momentum_expr`` (the native module's, to rounding).
        """
        h1 = h2 = h3 = 0.0
        for (r1, r2, r3), (p1, p2, p3), th in zip(self._rotor, self._torque, angles):
            c, s = math.cos(th), math.sin(th)
            h1 += r1 * c + p1 * s
            h2 += r2 * c + p2 * s
            h3 += r3 * c + p3 * s
        return h1, h2, h3

    def command(self, tau: Any, omega: Any, angles: Any, t: float) -> list[float]:
        """The gimbal-rate commands, rad/s, ``n_total`` floats (Basilisk's numbering).

        For the internal moment tau (N m, 3), the body rate omega (rad/s, 3) and the gimbal angles
        (rad, at least ``n_total``) at time t (s): the law's rates for ``hdot = -tau - omega x h``
        (``gyroscopic="cancel"``; ``-tau`` with ``"none"``), clipped to ``rate_limit``, and the held
        gimbals' position loop. Sets :attr:`last_step`; the law's exceptions pass through.
        """
        a = [float(x) for x in angles[: self.n_total]]
        for j, held in self._held.items():
            if held is None:  # lock(j) without an angle: where it is now
                self._held[j] = a[j]
                self._set_steered()
        t1, t2, t3 = (float(x) for x in tau[:3])
        if self.gyroscopic == "cancel":
            w1, w2, w3 = (float(x) for x in omega[:3])
            h1, h2, h3 = self.momentum(a)
            hdot = [-t1 - (w2 * h3 - w3 * h2), -t2 - (w3 * h1 - w1 * h3), -t3 - (w1 * h2 - w2 * h1)]
        else:
            hdot = [-t1, -t2, -t3]
        theta = np.array([a[i] for i in self.free])
        step = self.law.rates(self.steered, theta, np.array(hdot), t)
        self.last_step = step
        limit = self.rate_limit
        out = [0.0] * self.n_total
        for i, rate in zip(self.free, step.theta_dot.tolist()):
            out[i] = rate if limit is None else (limit if rate > limit else -limit if rate < -limit else rate)
        gain = self.hold_gain
        for j, held in self._held.items():
            rate = -gain * (a[j] - held)  # type: ignore[operator]
            out[j] = rate if limit is None else (limit if rate > limit else -limit if rate < -limit else rate)
        return out

    def UpdateState(self, CurrentSimNanos: int) -> None:
        """Read the messages, evaluate the law once, write the gimbal-rate commands."""
        t = CurrentSimNanos * 1e-9
        tau = self.vehControlInMsg().torqueRequestBody
        omega = self.attNavInMsg().omega_BN_B if self.attNavInMsg.isLinked() else (0.0, 0.0, 0.0)
        angles = self.speedsInMsg().gimbalAngles
        failed = False
        try:
            self._command = self.command(tau, omega, angles, t)
            self.last_error = None
        except _FAILURES as exc:
            failed = True
            self.last_error = exc
            if self.on_error == "raise":
                raise
            # BSK_ERROR raises a BasiliskError, which would end the run: a warning
            self.bskLogger.bskLog(bskLogging.BSK_WARNING, f"qpsteer: t = {t:.4f} s: {exc}")
            if self.on_error == "zero":
                self._command = [0.0] * self.n_total
        if self.record:
            self._remember(t, failed)
        payload = self._payload  # one payload, reused: write() copies it
        payload.gimbalRates = self._command + self._pad
        self.vscmgRefStatesOutMsg.write(payload, CurrentSimNanos, self.moduleID)

    def _remember(self, t: float, failed: bool) -> None:
        step = self.last_step
        rows = self._history
        rows["t"].append(t)
        rows["failed"].append(failed)
        rows["locked"].append(len(self._held))
        if step is None or failed:  # 0, not NaN: ``failed`` says why
            for name in ("m", "k", "torque_error"):
                rows[name].append(0.0)
            rows["singular"].append(False)
            rows["fallback"].append(False)
            return
        rows["m"].append(step.m)
        rows["k"].append(step.k)
        rows["singular"].append(step.singular)
        rows["fallback"].append(step.fallback)
        rows["torque_error"].append(float(np.linalg.norm(step.torque_error)))

    def history(self) -> dict[str, FloatArray]:
        """The recorded steps (``record=True``) as arrays, one entry per ``UpdateState``.

        ``t`` s; ``m``, ``k``; ``singular``, ``fallback``, ``failed`` (the law raised: m, k and
        torque_error are 0 there, the command held or zeroed) booleans; ``torque_error`` the
        norm of ``hdot - J theta_dot``, N m; ``locked`` the number of held gimbals.
        """
        return history_arrays(self._history)


def history_arrays(columns: dict[str, Any]) -> dict[str, FloatArray]:
    """The :data:`HISTORY` columns as arrays: floats, booleans for the flags, ints for ``locked``."""
    out: dict[str, Any] = {name: np.array(columns[name], dtype=float) for name in HISTORY}
    for name in ("singular", "fallback", "failed"):
        out[name] = out[name].astype(bool)
    out["locked"] = out["locked"].astype(np.int64)
    return out
