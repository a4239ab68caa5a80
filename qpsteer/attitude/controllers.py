r"""Attitude controllers: the internal moment the array is asked to put on the body.

Every controller has ``torque(t, q, omega, h, spacecraft) -> (3,)``: the internal moment
:math:`\tau` (N m, body frame; :mod:`qpsteer.attitude.spacecraft`) wanted at time t (s) for the
attitude q (4,), scalar first, body to inertial; the body rate omega (rad/s, (3,)); and the array
momentum h (N m s, body frame, (3,)). ``reference(t)`` gives the reference attitude (4,) used for
the attitude error, or None when the controller has none (then the error is measured from the
initial attitude). ``reset()`` forgets any state; :func:`~qpsteer.attitude.simulate_attitude`
calls it before a run.

- :class:`QuaternionPD`: a PD to a fixed attitude, in three forms (:data:`FORMS`): Valk et al.'s on
  modified Rodrigues parameters (``"mrp"``), the same gains on the quaternion's vector part
  (``"inertia"``) and Wie's quaternion feedback (``"wie"``).
- :class:`MomentReference`: a prescribed internal moment, no feedback.
- :class:`~qpsteer.attitude.eigenaxis.EigenaxisSlew`: a rest-to-rest eigenaxis slew tracked with the PD.
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_vector, float_list, real_array, real_number
from qpsteer.attitude.quaternion import IDENTITY, as_quaternion, error_list, rotate_list
from qpsteer.attitude.spacecraft import Spacecraft
from qpsteer.errors import NonFiniteError, ParameterError, ShapeError, UnknownNameError

__all__ = [
    "Controller", "MomentReference", "QuaternionPD", "gain_columns", "pd_form", "pd_gain", "pd_moment",
    "pd_torque",
]  # fmt: skip

#: The PD forms: ``"inertia"`` (the gains times J_B on the quaternion error), ``"mrp"`` (Valk et
#: al.'s: times J_B on the MRP error), ``"wie"`` (Wie's: N m gains on the quaternion error).
FORMS = ("inertia", "mrp", "wie")

#: Old form names: ``"valk"`` was the ``"inertia"`` form (it is not Valk's law, which is ``"mrp"``).
_RENAMED = {"valk": "inertia"}


class Controller(ABC):
    """The controller protocol (module docstring); subclasses implement :meth:`torque`."""

    @abstractmethod
    def torque(
        self, t: float, q: FloatArray, omega: FloatArray, h: FloatArray, spacecraft: Spacecraft
    ) -> FloatArray:
        """The internal moment wanted on the body, N m, body frame, (3,)."""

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
        """The moments of many controllers of this class at one instant, N m, (N, 3).

        Row i is ``controllers[i].torque(t, q[i], omega[i], h[i], spacecraft)`` (q (N, 4), omega
        and h (N, 3)), to the bit. This default calls each; a class with a vectorised form overrides
        it (:func:`~qpsteer.attitude.simulate_attitude_batch` calls it once per control instant).
        """
        return np.array(
            [as_vector(c.torque(t, q[i], omega[i], h[i], spacecraft), 3, "controller torque", " N m")
             for i, c in enumerate(controllers)]
        ).reshape(len(controllers), 3)  # fmt: skip

    def reference(self, t: float) -> FloatArray | None:
        """The reference attitude (4,), scalar first, reference frame to inertial; or None."""
        return None

    def hdot_preview(self, t: float, spacecraft: Spacecraft) -> FloatArray | None:
        """The momentum rate this controller will ask the array for at time ``t`` (s), N m (3,), or None.

        What a planning law (``qp-mpc``) previews in the loop: the reference's part, without the
        feedback and the gyroscopic term the controller cannot know ahead. None: no preview (the
        law holds the present request).
        """
        return None

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless controllers need nothing
        """Forget any state carried between steps (none here)."""

    def params(self) -> dict[str, Any]:
        """The parameters, for reprs and trajectory metadata."""
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"


def gain_columns(gains: Sequence[FloatArray]) -> FloatArray:
    """N (3, 3) matrices as (3, 3, N): element (i, j) of each as one column (pd_moment's rows of columns)."""
    return np.moveaxis(np.array(gains), 0, -1)


def pd_gain(value: Any, name: str) -> FloatArray:
    """A gain as a (3, 3) matrix: a number > 0 (times I) or a (3, 3) positive-definite matrix."""
    # (np.ndim of a ragged list raises numpy's ValueError: real_array names it a ShapeError)
    if isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim > 0):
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
    """``form`` if it is one of :data:`FORMS`, else an UnknownNameError listing them.

    ``"valk"``, the old name of ``"inertia"``, is accepted with a DeprecationWarning.
    """
    if isinstance(form, str) and form in _RENAMED:
        new = _RENAMED[form]
        warnings.warn(
            f"PD form {form!r} is now called {new!r} (Valk et al.'s own law, on MRPs, is form 'mrp')",
            DeprecationWarning,
            stacklevel=3,
        )
        return new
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
    reference rate, given in the reference frame, in body components). ``form="inertia"``:
    ``-J_B (kp q_e_vec + kv omega_e)``; ``form="mrp"``: ``-J_B (kp sigma_e + kv omega_e)`` with the
    error MRP ``sigma_e = q_e_vec / (1 + q_e0)`` (``q_e0 >= 0``: the shadow set, ``|sigma_e| <= 1``);
    ``form="wie"``: ``-kp q_e_vec - kv omega_e``.

    Scalar arithmetic on floats (one state per control step): :func:`pd_moment` on the arrays' lists.
    """
    return np.array(
        pd_moment(
            float_list(kp), float_list(kv), form, float_list(q), float_list(omega), float_list(q_ref),
            float_list(omega_ref), float_list(inertia),
        )
    )  # fmt: skip


def pd_moment(
    kp: Any,
    kv: Any,
    form: str,
    q: Any,
    omega: Any,
    q_ref: Any,
    omega_ref: Any,
    inertia: Any,
) -> list[Any]:
    """:func:`pd_torque` on lists of floats (3 x 3 gains and inertia as rows): the moment as a list.

    The operations of :func:`~qpsteer.attitude.quaternion.error` and
    :func:`~qpsteer.attitude.quaternion.rotate`, in their order; the matrix products row by row.
    Every float may be a column of N rows instead (the gains (3, 3, N), the vectors (size, N)):
    N moments' columns, each row the floats' bits (:meth:`Controller.torques`).
    """
    e0, e1, e2, e3 = error_list(q, q_ref)
    w1, w2, w3 = omega
    r1, r2, r3 = rotate_list((e0, -e1, -e2, -e3), omega_ref)
    o1, o2, o3 = w1 - r1, w2 - r2, w3 - r3
    if form == "mrp":
        d = 1.0 + e0
        e1, e2, e3 = e1 / d, e2 / d, e3 / d
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = kp
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = kv
    u1 = -((a00 * e1 + a01 * e2 + a02 * e3) + (b00 * o1 + b01 * o2 + b02 * o3))
    u2 = -((a10 * e1 + a11 * e2 + a12 * e3) + (b10 * o1 + b11 * o2 + b12 * o3))
    u3 = -((a20 * e1 + a21 * e2 + a22 * e3) + (b20 * o1 + b21 * o2 + b22 * o3))
    if form == "wie":
        return [u1, u2, u3]
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = inertia
    return [
        j00 * u1 + j01 * u2 + j02 * u3,
        j10 * u1 + j11 * u2 + j12 * u3,
        j20 * u1 + j21 * u2 + j22 * u3,
    ]


class QuaternionPD(Controller):
    r"""A PD to a fixed attitude ``q_ref`` (rest: ``omega_ref = 0``), in one of three forms.

    With the error rotation :math:`q_e = q_{ref}^* \otimes q` (:math:`q_{e,0} \ge 0`), its MRP
    :math:`\sigma_e = q_{e,vec}/(1 + q_{e,0})` and the rate error :math:`\omega_e`:

    - ``form="mrp"``: Valk, Berry and Vallery's moment generator (J. Guid. Control Dyn. 41(5), 2018,
      eq. 64; their code's ``get_Mref_maneuver.m``): :math:`	au = -J_B (k_p \sigma_e + k_v \omega_e)`,
      kp in 1/s^2, kv in 1/s (their 7 and 3). Their code subtracts MRPs (``sigma - sigma_target``),
      which is :math:`\sigma_e` for a target at the identity (their Figs. 6 and 7) and to first order
      otherwise; here the error is composed exactly.
    - ``form="inertia"`` (default; called ``"valk"`` before, which it is not): the same gains on the
      quaternion's vector part, :math:`	au = -J_B (k_p q_{e,vec} + k_v \omega_e)`.
    - ``form="wie"``: Wie's quaternion feedback (Space Vehicle Dynamics and Control, 2nd ed., 2008):
      :math:`	au = -K q_{e,vec} - C\omega_e`, K in N m, C in N m s.

    No gyroscopic term is compensated. Linearised about the reference (a small rotation vector
    :math:`\phi`: :math:`\sigma_e pprox \phi/4`, :math:`q_{e,vec} pprox \phi/2`,
    :math:`\omega_e pprox \dot\phi`), each axis obeys :math:`\ddot\phi + 2\zeta\omega_n\dot\phi +
    \omega_n^2\phi = 0` with

    - ``"mrp"``: :math:`\omega_n = \sqrt{k_p/4}`, :math:`\zeta = k_v/(2\omega_n)`: 1.32 rad/s and
      1.13 for kp = 7, kv = 3 (overdamped: no overshoot);
    - ``"inertia"``: :math:`\omega_n = \sqrt{k_p/2}`, :math:`\zeta = k_v/(2\omega_n)`: 1.87 rad/s
      and 0.80 (twice the stiffness of ``"mrp"``);
    - ``"wie"``: :math:`\omega_n = \sqrt{K/(2 J)}`, :math:`\zeta = C/(2 J \omega_n)` on an axis of
      inertia J (:meth:`natural_frequency`, :meth:`damping_ratio`).

    Args:
        kp: Attitude gain, > 0: a number or a (3, 3) positive-definite matrix (1/s^2 for "mrp" and
            "inertia", N m for "wie").
        kv: Rate gain, > 0, same shapes (1/s, or N m s for "wie").
        q_ref: Reference attitude (4,), scalar first, reference frame to inertial; renormalised.
        form: ``"mrp"``, ``"inertia"`` or ``"wie"`` (:data:`FORMS`).
        max_moment: None (default), or the largest moment, N m, > 0: a larger one is scaled down to
            it, direction kept (Valk et al.'s ``tauref_max`` = 10 N m).
        bias: A constant internal moment added (N m, (3,)), before ``max_moment``: Valk et al.'s
            disturbance rejection adds the known disturbance (their Fig. 7: ``-M_ext``).

    Raises:
        ParameterError: A gain is not > 0 or not positive definite; ``max_moment`` not > 0.
        ShapeError, NonFiniteError, InputTypeError: ``q_ref``, ``bias`` or a gain matrix is malformed.
        UnknownNameError: ``form`` is not one of :data:`FORMS`.
    """

    def __init__(
        self,
        kp: Any = 7.0,
        kv: Any = 3.0,
        q_ref: Any = IDENTITY,
        form: str = "inertia",
        max_moment: float | None = None,
        bias: Any = None,
    ) -> None:
        self.kp = pd_gain(kp, "kp")
        self.kv = pd_gain(kv, "kv")
        self.q_ref = as_quaternion(q_ref, "q_ref")
        self.form = pd_form(form)
        self.max_moment = None if max_moment is None else real_number(max_moment, "max_moment", unit="N m")
        if self.max_moment is not None and not self.max_moment > 0.0:
            raise ParameterError(f"max_moment must be > 0 N m (or None), got {self.max_moment!r}")
        self.bias = None if bias is None else as_vector(bias, 3, "bias", " N m")

    def torque(
        self, t: float, q: FloatArray, omega: FloatArray, h: FloatArray, spacecraft: Spacecraft
    ) -> FloatArray:
        """The form's moment (class docstring) plus ``bias``, scaled to ``max_moment``, N m (3,)."""
        tau = np.array(
            pd_moment(
                self.kp.tolist(), self.kv.tolist(), self.form, float_list(q), float_list(omega),
                self.q_ref.tolist(), [0.0, 0.0, 0.0], spacecraft.inertia.tolist(),
            )
        )  # fmt: skip
        return self._finish(tau)

    def _finish(self, tau: FloatArray) -> FloatArray:
        """``tau`` plus the bias, scaled to ``max_moment``."""
        if self.bias is not None:
            tau = tau + self.bias
        if self.max_moment is not None:
            size = float(np.linalg.norm(tau))
            if size > self.max_moment:
                tau = tau * (self.max_moment / size)
        return tau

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
        """:meth:`Controller.torques`, the PDs of one form evaluated on columns (bias and limit per row)."""
        pds = [c for c in controllers if type(c) is QuaternionPD]
        if len(pds) < len(controllers) or len({c.form for c in pds}) > 1:
            return super().torques(controllers, t, q, omega, h, spacecraft)
        kp, kv = gain_columns([c.kp for c in pds]), gain_columns([c.kv for c in pds])
        tau = np.stack(
            pd_moment(
                kp, kv, pds[0].form, q.T, omega.T, np.array([c.q_ref for c in pds]).T, [0.0, 0.0, 0.0],
                spacecraft.inertia.tolist(),
            ),
            axis=1,
        )  # fmt: skip
        if any(c.bias is not None or c.max_moment is not None for c in pds):
            return np.array([c._finish(row) for c, row in zip(pds, tau, strict=True)])
        return tau

    def natural_frequency(self, inertia: Any = None) -> FloatArray:
        """The linearised natural frequency per body axis, rad/s, (3,) (class docstring).

        ``inertia`` (kg m^2, (3,) or (3, 3); its diagonal is used) is needed for ``"wie"`` only.
        Diagonal gains are read on the diagonal.
        """
        kp = np.diag(self.kp)
        if self.form == "wie":
            if inertia is None:
                raise ParameterError("the 'wie' form's natural frequency needs the inertia (kg m^2)")
            J = np.asarray(inertia, dtype=float)
            return np.sqrt(kp / (2.0 * (np.diag(J) if J.ndim == 2 else J)))
        return np.sqrt(kp / (4.0 if self.form == "mrp" else 2.0))

    def damping_ratio(self, inertia: Any = None) -> FloatArray:
        """The linearised damping ratio per body axis, (3,) (class docstring)."""
        wn = self.natural_frequency(inertia)
        kv = np.diag(self.kv)
        if self.form == "wie":
            J = np.asarray(inertia, dtype=float)
            return kv / (2.0 * (np.diag(J) if J.ndim == 2 else J) * wn)
        return kv / (2.0 * wn)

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
            "max_moment": self.max_moment,
            "bias": None if self.bias is None else self.bias.tolist(),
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

    def hdot_preview(self, t: float, spacecraft: Spacecraft) -> FloatArray:
        """``-moment`` before ``t_end``, zero after (the request without ``omega x h``), N m (3,)."""
        return -self.torque(t, np.zeros(4), np.zeros(3), np.zeros(3), spacecraft)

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
