r"""Attitude controllers: the internal moment the array is asked to put on the body.

Every controller has ``torque(t, q, omega, h, spacecraft) -> (3,)``: the internal moment
:math:`\tau` (N m, body frame; :mod:`qpsteer.attitude.spacecraft`) wanted at time t (s) for the
attitude q (4,), scalar first, body to inertial; the body rate omega (rad/s, (3,)); and the array
momentum h (N m s, body frame, (3,)). ``reference(t)`` gives the reference attitude (4,) used for
the attitude error, or None when the controller has none (then the error is measured from the
initial attitude). ``reset()`` forgets any state; :func:`~qpsteer.attitude.simulate_attitude`
calls it before a run.

- :class:`QuaternionPD`: a quaternion-feedback PD to a fixed attitude.
- :class:`MomentReference`: a prescribed internal moment, no feedback.
- :class:`~qpsteer.attitude.eigenaxis.EigenaxisSlew`: a rest-to-rest eigenaxis slew tracked with the PD.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_vector, real_array, real_number
from qpsteer.attitude.quaternion import IDENTITY, as_quaternion, conjugate, error, rotate
from qpsteer.attitude.spacecraft import Spacecraft
from qpsteer.errors import NonFiniteError, ParameterError, ShapeError, UnknownNameError

__all__ = ["Controller", "MomentReference", "QuaternionPD", "pd_form", "pd_gain", "pd_torque"]

#: The two PD forms: ``"valk"`` scales by the inertia, ``"wie"`` does not.
FORMS = ("valk", "wie")


class Controller(ABC):
    """The controller protocol (module docstring); subclasses implement :meth:`torque`."""

    @abstractmethod
    def torque(
        self, t: float, q: FloatArray, omega: FloatArray, h: FloatArray, spacecraft: Spacecraft
    ) -> FloatArray:
        """The internal moment wanted on the body, N m, body frame, (3,)."""

    def reference(self, t: float) -> FloatArray | None:
        """The reference attitude (4,), scalar first, reference frame to inertial; or None."""
        return None

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless controllers need nothing
        """Forget any state carried between steps (none here)."""

    def params(self) -> dict[str, Any]:
        """The parameters, for reprs and trajectory metadata."""
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"


def pd_gain(value: Any, name: str) -> FloatArray:
    """A gain as a (3, 3) matrix: a number > 0 (times I) or a (3, 3) positive-definite matrix."""
    if isinstance(value, (list, tuple, np.ndarray)) and np.ndim(value) > 0:
        g = real_array(value, name, "a number or shape (3, 3)")
        if g.shape != (3, 3):
            raise ShapeError(f"{name} must be a number or a (3, 3) matrix, got shape {g.shape}")
        if not np.all(np.isfinite(g)):
            raise NonFiniteError(f"{name} must be finite")
        if np.linalg.eigvalsh(0.5 * (g + g.T))[0] <= 0.0:
            raise ParameterError(f"{name} must be positive definite, got {g.tolist()}")
        return g
    v = real_number(value, name)
    if v <= 0.0:
        raise ParameterError(f"{name} must be > 0, got {v!r}")
    return v * np.eye(3)


def pd_form(form: Any) -> str:
    """``form`` if it is one of :data:`FORMS`, else an UnknownNameError listing them."""
    if form not in FORMS:
        raise UnknownNameError(f"form must be one of {', '.join(map(repr, FORMS))}, got {form!r}")
    return str(form)


def pd_torque(
    kp: FloatArray,
    kv: FloatArray,
    form: str,
    q: FloatArray,
    omega: FloatArray,
    q_ref: FloatArray,
    omega_ref: FloatArray,
    inertia: FloatArray,
) -> FloatArray:
    """The PD law's moment (N m, (3,)) for the errors of ``(q, omega)`` against ``(q_ref, omega_ref)``.

    ``q_e = q_ref* (x) q`` with ``q_e[0] >= 0``; ``omega_e = omega - C(q_e)^T omega_ref`` (the
    reference rate, given in the reference frame, in body components). ``form="valk"``:
    ``-J_B (kp q_e_vec + kv omega_e)``; ``form="wie"``: ``-kp q_e_vec - kv omega_e``.
    """
    qe = error(q, q_ref)
    omega_e = omega - rotate(conjugate(qe), omega_ref)
    u = -(kp @ qe[1:] + kv @ omega_e)
    return inertia @ u if form == "valk" else u


class QuaternionPD(Controller):
    r"""Quaternion-feedback PD to a fixed attitude ``q_ref`` (rest: ``omega_ref = 0``).

    ``form="valk"`` (default) is the law of Valk, Berry and Vallery (J. Guid. Control Dyn. 41(5),
    2018, Sec. VI): :math:`\tau = -J_B (k_p q_{e,vec} + k_v \omega_e)`, with :math:`k_p` in 1/s^2
    and :math:`k_v` in 1/s (their Table 2: 7 and 3). ``form="wie"`` is Wie's quaternion feedback
    (Space Vehicle Dynamics and Control, 2nd ed., 2008): :math:`\tau = -K q_{e,vec} -
    C\omega_e`, K in N m, C in N m s. No gyroscopic term is compensated.

    Linearised about the reference (small rotation vector :math:`\phi` of the body relative to it,
    :math:`q_{e,vec} \approx \phi/2`, :math:`\omega_e \approx \dot\phi`), the Valk form gives
    :math:`\ddot\phi + k_v\dot\phi + \tfrac{k_p}{2}\phi = 0` on every axis: natural frequency
    :math:`\omega_n = \sqrt{k_p/2}` (1.87 rad/s for kp = 7) and damping ratio
    :math:`\zeta = k_v / (2\omega_n)` (0.80 for kv = 3).

    Args:
        kp: Attitude gain, > 0: a number or a (3, 3) positive-definite matrix (1/s^2 for "valk",
            N m for "wie").
        kv: Rate gain, > 0, same shapes (1/s for "valk", N m s for "wie").
        q_ref: Reference attitude (4,), scalar first, reference frame to inertial; renormalised.
        form: ``"valk"`` or ``"wie"``.

    Raises:
        ParameterError: A gain is not > 0 or not positive definite.
        ShapeError, NonFiniteError, InputTypeError: ``q_ref`` or a gain matrix is malformed.
        UnknownNameError: ``form`` is not one of the two.
    """

    def __init__(self, kp: Any = 7.0, kv: Any = 3.0, q_ref: Any = IDENTITY, form: str = "valk") -> None:
        self.kp = pd_gain(kp, "kp")
        self.kv = pd_gain(kv, "kv")
        self.q_ref = as_quaternion(q_ref, "q_ref")
        self.form = pd_form(form)

    def torque(
        self, t: float, q: FloatArray, omega: FloatArray, h: FloatArray, spacecraft: Spacecraft
    ) -> FloatArray:
        """``-J_B (kp q_e_vec + kv omega)`` ("valk") or ``-kp q_e_vec - kv omega`` ("wie"), N m (3,)."""
        return pd_torque(self.kp, self.kv, self.form, q, omega, self.q_ref, np.zeros(3), spacecraft.inertia)

    def reference(self, t: float) -> FloatArray:
        """The fixed reference attitude ``q_ref`` (4,)."""
        return self.q_ref

    def params(self) -> dict[str, Any]:
        """The parameters, for reprs and trajectory metadata."""
        return {
            "kp": self.kp.tolist(),
            "kv": self.kv.tolist(),
            "q_ref": self.q_ref.tolist(),
            "form": self.form,
        }


class MomentReference(Controller):
    """A prescribed internal moment, no feedback (Valk et al. 2018, Figs. 4-6).

    The moment is the internal moment on the body, ``tau = -hdot - omega x h``: a constant
    ``moment`` of -10 X N m asks the array for ``hdot = +10 X - omega x h``, so its momentum grows
    along +X (10 N m s per second when the body does not rotate).

    Args:
        moment: The internal moment, N m, body frame, (3,), constant.
        t_end: The moment is ``moment`` for ``t < t_end`` (s) and zero after; None (default): always.

    Raises:
        ShapeError, NonFiniteError, InputTypeError: ``moment`` is not a finite real (3,) vector.
        ParameterError: ``t_end`` is not a finite number >= 0.
    """

    def __init__(self, moment: Any, t_end: float | None = None) -> None:
        self.moment = as_vector(moment, 3, "moment", " N m")
        self.t_end = None if t_end is None else real_number(t_end, "t_end", unit="s")
        if self.t_end is not None and self.t_end < 0.0:
            raise ParameterError(f"t_end must be >= 0 s, got {self.t_end!r}")

    def torque(
        self, t: float, q: FloatArray, omega: FloatArray, h: FloatArray, spacecraft: Spacecraft
    ) -> FloatArray:
        """``moment`` before ``t_end``, zero after, N m (3,)."""
        if self.t_end is not None and t >= self.t_end:
            return np.zeros(3)
        return self.moment.copy()

    def params(self) -> dict[str, Any]:
        """The parameters, for reprs and trajectory metadata."""
        return {"moment": self.moment.tolist(), "t_end": self.t_end}
