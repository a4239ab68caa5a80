r"""A rate- and acceleration-limited rest-to-rest eigenaxis slew (Wie), tracked with the quaternion PD.

The reference rotates about one fixed axis :math:`\hat e` (body frame at the start, which is also
the axis in every reference frame along the way) by the angle :math:`\phi(t)`, a
bang-coast-bang profile: constant acceleration a up to the rate limit w, a coast at w, a
deceleration at -a to rest at the final angle :math:`\phi_f` (a triangle, peak rate
:math:`\sqrt{a \phi_f}`, when :math:`\phi_f < w^2/a`). Wie, Space Vehicle Dynamics and Control
(2nd ed., 2008), poses rest-to-rest slews of this kind; the reference is

.. math:: q_{ref}(t) = q_{start} \otimes (\cos\tfrac{\phi}{2}, \hat e \sin\tfrac{\phi}{2}),\quad
          \omega_{ref} = \hat e\,\dot\phi,\quad \dot\omega_{ref} = \hat e\,\ddot\phi ,

tracked with the PD of :class:`~qpsteer.attitude.controllers.QuaternionPD` (the same forms).
With ``feedforward=True`` the moment adds :math:`J_B\,C(q_e)^T\dot\omega_{ref} + \omega \times
J_B \omega`, what a rigid body needs to follow the reference exactly (the internal moment
already contains the array's gyroscopic term, see :mod:`qpsteer.attitude.spacecraft`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_vector, float_list, positive_number, real_number, unit_vector
from qpsteer.attitude.controllers import Controller, gain_columns, pd_form, pd_gain, pd_moment
from qpsteer.attitude.quaternion import (
    IDENTITY,
    as_quaternion,
    axis_angle_list,
    error_list,
    multiply_list,
    rotate_list,
)
from qpsteer.attitude.spacecraft import Spacecraft, cross, cross_list
from qpsteer.errors import NonFiniteError, ParameterError

__all__ = ["EigenaxisSlew"]


class EigenaxisSlew(Controller):
    """Rest-to-rest slew by ``angle`` about ``axis`` within a rate and an acceleration limit.

    Args:
        axis: Slew axis (3,), body frame at the start; normalised. A negative ``angle`` turns the
            other way about it.
        angle: Slew angle, rad.
        rate_limit: Peak body rate of the reference, rad/s, > 0.
        accel_limit: Peak angular acceleration of the reference, rad/s^2, > 0.
        kp: The tracking PD's attitude gain, as in :class:`~qpsteer.attitude.controllers.QuaternionPD`
            (Valk's 7 1/s^2 by default).
        kv: Its rate gain (Valk's 3 1/s by default).
        form: ``"inertia"``, ``"mrp"`` or ``"wie"``, as in QuaternionPD.
        q_start: Attitude at the start (4,), scalar first, body to inertial (default: identity).
        t_start: When the slew begins, s (>= 0); the reference holds ``q_start`` until then.
        feedforward: Add the reference's acceleration and the rigid body's gyroscopic moment.

    Raises:
        ParameterError: A limit is not > 0, ``t_start`` < 0, or a gain is invalid.
        ShapeError, NonFiniteError, InputTypeError: ``axis`` or ``q_start`` is malformed or zero.
    """

    def __init__(
        self,
        axis: Any,
        angle: float,
        rate_limit: float,
        accel_limit: float,
        kp: Any = 7.0,
        kv: Any = 3.0,
        q_start: Any = IDENTITY,
        t_start: float = 0.0,
        feedforward: bool = False,
        form: str = "inertia",
    ) -> None:
        phi = real_number(angle, "angle", unit="rad")
        e, norm = unit_vector(as_vector(axis, 3, "axis"))
        if norm == 0.0:
            raise NonFiniteError(f"axis must be a nonzero vector, got {e.tolist()}")
        self.axis = -e if phi < 0.0 else e
        self.angle = abs(phi)
        self.rate_limit = positive_number(rate_limit, "rate_limit", "rad/s")
        self.accel_limit = positive_number(accel_limit, "accel_limit", "rad/s^2")
        self.kp = pd_gain(kp, "kp")
        self.kv = pd_gain(kv, "kv")
        self.form = pd_form(form)
        self.q_start = as_quaternion(q_start, "q_start")
        self.t_start = real_number(t_start, "t_start", unit="s")
        if self.t_start < 0.0:
            raise ParameterError(f"t_start must be >= 0 s, got {self.t_start!r}")
        if not isinstance(feedforward, (bool, np.bool_)):
            raise ParameterError(f"feedforward must be True or False, got {feedforward!r}")
        self.feedforward = bool(feedforward)
        a, w = self.accel_limit, self.rate_limit
        if self.angle < w * w / a:
            self._t_accel = math.sqrt(self.angle / a)
            self._t_coast = 0.0
        else:
            self._t_accel = w / a
            self._t_coast = (self.angle - w * w / a) / w
        self._peak = a * self._t_accel
        self._axis_norm = math.sqrt(float(self.axis @ self.axis))  # from_axis_angle's, computed once
        self._last: tuple[float, list[float]] | None = None  # (t, q_ref): torque and reference share it

    @property
    def duration(self) -> float:
        """The profile's length, s: two ramps and the coast."""
        return 2.0 * self._t_accel + self._t_coast

    @property
    def peak_rate(self) -> float:
        """The reference's peak rate, rad/s (the rate limit, or less for a short slew)."""
        return self._peak

    def profile(self, t: float) -> tuple[float, float, float]:
        """The reference angle (rad), rate (rad/s) and acceleration (rad/s^2) at time ``t`` (s)."""
        a, ta, tc = self.accel_limit, self._t_accel, self._t_coast
        s = t - self.t_start
        total = 2.0 * ta + tc
        if s <= 0.0:
            return 0.0, 0.0, 0.0
        if s < ta:
            return 0.5 * a * s * s, a * s, a
        if s < ta + tc:
            return 0.5 * a * ta * ta + self._peak * (s - ta), self._peak, 0.0
        if s < total:
            r = total - s
            return self.angle - 0.5 * a * r * r, a * r, -a
        return self.angle, 0.0, 0.0

    def reference(self, t: float) -> FloatArray:
        """``q_ref(t) = q_start (x) (cos(phi/2), axis sin(phi/2))`` (4,)."""
        return np.array(self._reference(t, self.profile(t)[0]))

    def _reference(self, t: float, phi: float) -> list[float]:
        """:meth:`reference` at ``t`` (angle ``phi``) as a list, the last one kept.

        The loop asks at one instant for the torque, then for the reference: one computation.
        """
        last = self._last  # one tuple: read and written whole
        if last is not None and last[0] == t:
            return last[1]
        turn = axis_angle_list(self.axis.tolist(), self._axis_norm, phi)
        q_ref = multiply_list(self.q_start.tolist(), turn)
        self._last = (t, q_ref)
        return q_ref

    def reset(self) -> None:
        """Forget the kept reference."""
        self._last = None

    def torque(
        self, t: float, q: FloatArray, omega: FloatArray, h: FloatArray, spacecraft: Spacecraft
    ) -> FloatArray:
        """The PD on the errors against the reference, plus the feed-forward when asked, N m (3,)."""
        phi, rate, accel = self.profile(t)
        axis = self.axis.tolist()
        tau = _slew_moment(
            self.kp.tolist(), self.kv.tolist(), self.form, self.feedforward, float_list(q), float_list(omega),
            self._reference(t, phi), [a * rate for a in axis], [a * accel for a in axis],
            spacecraft.inertia.tolist(),
        )  # fmt: skip
        return np.array(tau)

    @classmethod
    def torques(
        cls,
        controllers: Sequence[Controller],
        t: float,
        q: FloatArray,
        omega: FloatArray,
        h: FloatArray,
        spacecraft: Spacecraft,
    ) -> FloatArray:
        """:meth:`Controller.torques` on columns, for slews of one form and feed-forward setting.

        The profiles and references per slew (floats), then one PD over the N rows: each row is the
        slew's :meth:`torque`, bit for bit (numpy's elementwise operations are IEEE's, as Python's).
        """
        slews = [c for c in controllers if type(c) is EigenaxisSlew]
        if len(slews) < len(controllers) or len({(c.form, c.feedforward) for c in slews}) > 1:
            return super().torques(controllers, t, q, omega, h, spacecraft)
        refs, rates, accels = [], [], []
        for c in slews:
            phi, rate, accel = c.profile(t)
            refs.append(c._reference(t, phi))
            rates.append(rate)
            accels.append(accel)
        axes = np.array([c.axis for c in slews])
        kp, kv = gain_columns([c.kp for c in slews]), gain_columns([c.kv for c in slews])
        omega_ref = (axes * np.array(rates)[:, None]).T
        alpha_ref = (axes * np.array(accels)[:, None]).T
        tau = _slew_moment(
            kp, kv, slews[0].form, slews[0].feedforward, q.T, omega.T, np.array(refs).T, omega_ref, alpha_ref,
            spacecraft.inertia.tolist(),
        )  # fmt: skip
        return np.stack(tau, axis=1)

    def hdot_preview(self, t: float, spacecraft: Spacecraft) -> FloatArray:
        """The profile's request at ``t``: ``-J_B alpha_ref + omega_ref x J_B omega_ref``, N m (3,).

        The reference's moment (``J_B alpha_ref``, body along the eigenaxis) and, for a slew from zero
        total momentum, the array's ``h = -J_B omega_ref`` turned with the body (``-omega x h``).
        """
        _, rate, accel = self.profile(t)
        J = spacecraft.inertia
        w = self.axis * rate
        return -(J @ (self.axis * accel)) + cross(w, J @ w)

    def params(self) -> dict[str, Any]:
        """The parameters, for reprs and trajectory metadata."""
        return {
            "axis": self.axis.tolist(), "angle": self.angle, "rate_limit": self.rate_limit,
            "accel_limit": self.accel_limit, "kp": self.kp.tolist(), "kv": self.kv.tolist(),
            "q_start": self.q_start.tolist(), "t_start": self.t_start, "feedforward": self.feedforward,
            "form": self.form,
        }  # fmt: skip


def _slew_moment(
    kp: Any,
    kv: Any,
    form: str,
    feedforward: bool,
    q: Any,
    omega: Any,
    q_ref: Any,
    omega_ref: Any,
    alpha_ref: Any,
    inertia: list[list[float]],
) -> list[Any]:
    """The slew's moment on floats or columns (:func:`~qpsteer.attitude.controllers.pd_moment`'s forms).

    The PD, plus with ``feedforward`` ``J_B C(q_e)^T alpha_ref + omega x J_B omega``.
    """
    tau = pd_moment(kp, kv, form, q, omega, q_ref, omega_ref, inertia)
    if not feedforward:
        return tau
    e0, e1, e2, e3 = error_list(q, q_ref)
    alpha = rotate_list((e0, -e1, -e2, -e3), alpha_ref)
    w1, w2, w3 = omega
    jw = [r[0] * w1 + r[1] * w2 + r[2] * w3 for r in inertia]
    gyro = cross_list(omega, jw)
    return [
        u + (r[0] * alpha[0] + r[1] * alpha[1] + r[2] * alpha[2]) + g for u, r, g in zip(tau, inertia, gyro)
    ]
