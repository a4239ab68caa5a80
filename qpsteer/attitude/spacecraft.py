r"""A rigid spacecraft carrying a CMG array: :class:`Spacecraft` and its equations of motion.

In the body frame B, with the body rate :math:`\omega` (rad/s), the body inertia :math:`J_B`
(kg m^2) and the array momentum :math:`h(\theta)` (N m s, body frame), the total angular momentum
about the centre of mass is :math:`H = J_B \omega + h(\theta)` and, with the external moment
:math:`M_{ext}` (N m, body frame),

.. math::

    \dot H + \omega \times H = M_{ext}
    \;\Longrightarrow\;
    J_B \dot\omega = -\omega \times (J_B \omega + h) - J(\theta)\,\dot\theta + M_{ext},

with :math:`\dot h = J(\theta)\dot\theta` the rate of the array momentum in the body frame. The
internal moment the array puts on the body is :math:`\tau = -\dot h - \omega \times h`, so that the
body obeys Euler's equations with it: :math:`J_B \dot\omega + \omega \times J_B \omega = \tau +
M_{ext}`. A controller asks for :math:`\tau`; the steering law is asked for
:math:`\dot h = -\tau - \omega \times h` (:meth:`Spacecraft.request`).

Assumptions (the default model, ``cmg_inertia=None``): the gimbal and rotor inertias are neglected
in :math:`J_B` (it is constant, whatever the gimbal angles) and so are the gimbal-axis reaction
torques; every rotor spins at a constant speed, so each CMG's momentum has the constant magnitude
``h0`` of the array; the centre of mass does not move.

**Gimbal and wheel inertia** (``cmg_inertia=CMGInertia(...)``, the multibody model of Valk, Berry
and Vallery 2018 and of Basilisk's VSCMG state effector; Schaub and Junkins, *Analytical Mechanics
of Space Systems*, the VSCMG equations). Each CMG is a gimbal frame and a wheel that turn together
about the gimbal axis :math:`g_i`; the wheel also spins about :math:`r_i(\theta_i)` at a speed held
by its motor (the rotor momentum :math:`h_{0,i}` relative to the gimbal frame is constant). With
the assembly's principal inertias :math:`I_s, I_t, I_g` (kg m^2) about :math:`r_i, t_i, g_i`
(:class:`CMGInertia`: gimbal frame plus wheel), :math:`J_B` is the hub alone and

.. math::

    J_s(\theta) = J_B + \sum_i \left(I_s r_i r_i^T + I_t t_i t_i^T + I_g g_i g_i^T\right), \qquad
    H = J_s(\theta)\,\omega + \sum_i I_g \dot\theta_i g_i + h(\theta)

is the total angular momentum (body frame). With :math:`\omega_{r,i} = r_i\cdot\omega`,
:math:`\omega_{t,i} = t_i\cdot\omega`, the assembly's momentum
:math:`h_{A,i} = I_s\omega_r r_i + I_t \omega_t t_i + I_g(g_i\cdot\omega + \dot\theta_i) g_i +
h_{0,i} r_i` and :math:`\dot H + \omega\times H = M_{ext}` give the body's equation

.. math::

    J_s \dot\omega = M_{ext} - \omega\times J_B\omega - \sum_i \Big[\dot\theta_i\big((I_s - I_t)
    (\omega_r t_i + \omega_t r_i) + h_{0,i} t_i\big) + \omega\times h_{A,i} + I_g\ddot\theta_i g_i\Big],

and each gimbal's (the motor torque :math:`u_i` about :math:`g_i`)
:math:`I_g (g_i\cdot\dot\omega + \ddot\theta_i) + g_i\cdot(\omega\times h_{A,i}) = u_i`. A
computed-torque servo chooses :math:`u_i` so that :math:`\ddot\theta_i` is what it commands; a
speed loop with a motor torque proportional to the rate error (:class:`~qpsteer.attitude.GimbalServo`)
lets the reaction terms disturb it. All inertias zero is the default model. A locked (failed) CMG's
assembly is fixed to the hub: count its inertia in :math:`J_B`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, float_list, real_array
from qpsteer.attitude.quaternion import rotate
from qpsteer.errors import InputTypeError, NonFiniteError, ParameterError, ShapeError
from qpsteer.model.array import CMGArray, check_array

__all__ = ["INERTIA_RANGE", "CMGInertia", "Spacecraft", "cross", "cross_list"]


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a x b`` for two (3,) vectors (cheaper than ``np.cross`` on one pair; the same bits)."""
    return np.array(cross_list(float_list(a), float_list(b)))


def cross_list(a: Sequence[Any], b: Sequence[Any]) -> list[Any]:
    """:func:`cross` on two sequences of three floats, as a list (or of three columns of N rows)."""
    a1, a2, a3 = a
    b1, b2, b3 = b
    return [a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1]


def _components(v: Any) -> Any:
    """The three components of a (3,) vector as floats, or of rows (N, 3) as three columns."""
    return v.T if isinstance(v, np.ndarray) and v.ndim == 2 else float_list(v)


#: The principal moments a body's inertia may have, kg m^2 (:class:`Spacecraft`; the upper bound
#: also caps each :class:`CMGInertia` value): outside it the equations of motion overflow or lose
#: every digit (1e308 overflowed in numpy; 1e-320 had an infinite inverse).
INERTIA_RANGE = (1e-9, 1e12)


def _out_of_range(moments: list[float]) -> str:
    low, high = INERTIA_RANGE
    return f"inertia's principal moments must lie in [{low:g}, {high:g}] kg m^2, got {moments}"


_INERTIA_FIELDS = ("gimbal_spin", "gimbal_transverse", "gimbal_axis", "wheel_spin", "wheel_transverse")


@dataclass(frozen=True)
class CMGInertia:
    """The inertias of each CMG's gimbal frame and wheel, kg m^2 (the multibody model, module docstring).

    Each value is a number (every CMG alike) or a sequence with one number per CMG of the array it
    is used with. Basilisk's VSCMG names them ``IG1, IG2, IG3`` (gimbal frame about spin, transverse
    and gimbal axes) and ``IW1, IW2 = IW3`` (wheel about its spin axis and a transverse axis).

    Attributes:
        gimbal_spin: The gimbal frame about the spin axis r_i, kg m^2, >= 0.
        gimbal_transverse: The gimbal frame about the transverse axis t_i = g_i x r_i, >= 0.
        gimbal_axis: The gimbal frame about the gimbal axis g_i, >= 0.
        wheel_spin: The wheel about its spin axis, kg m^2, > 0 (its speed is ``h0 / wheel_spin``).
        wheel_transverse: The wheel about a transverse axis (t_i or g_i; the wheel is symmetric), >= 0.

    Raises:
        ParameterError: A value is negative, not finite or above 1e12 kg m^2 (:data:`INERTIA_RANGE`),
            or ``wheel_spin`` is not > 0.
        InputTypeError: A value is not a real number or a sequence of them.
    """

    gimbal_spin: Any = 0.0
    gimbal_transverse: Any = 0.0
    gimbal_axis: Any = 0.0
    wheel_spin: Any = 0.02
    wheel_transverse: Any = 0.01

    def __post_init__(self) -> None:
        for name in _INERTIA_FIELDS:
            value = real_array(getattr(self, name), name, "a number or one per CMG, kg m^2")
            if value.ndim > 1 or not np.all(np.isfinite(value)) or np.any(value < 0.0):
                raise ParameterError(
                    f"{name} must be a finite number >= 0 kg m^2 or one per CMG, got {getattr(self, name)!r}"
                )
            if np.any(value > INERTIA_RANGE[1]):
                raise ParameterError(
                    f"{name} must be at most {INERTIA_RANGE[1]:g} kg m^2, got {getattr(self, name)!r}"
                )
            if name == "wheel_spin" and np.any(value <= 0.0):
                raise ParameterError(
                    f"wheel_spin must be > 0 kg m^2 (its speed is h0 / wheel_spin), got {value!r}"
                )
            object.__setattr__(self, name, float(value) if value.ndim == 0 else tuple(value.tolist()))

    @classmethod
    def valk(cls) -> CMGInertia:
        """Valk, Berry and Vallery's CMGs (their code's ``configuration_smallsat.m``).

        A massless gimbal frame and a wheel of 0.02 kg m^2 about its spin axis and 0.01 about a
        transverse axis (500 rad/s for h0 = 10 N m s).
        """
        return cls(0.0, 0.0, 0.0, 0.02, 0.01)

    def per_cmg(self, n: int) -> dict[str, FloatArray]:
        """The assemblies' inertias per CMG, each an (n,) array, kg m^2.

        ``spin``, ``transverse``, ``gimbal``: the gimbal frame plus the wheel about r_i, t_i, g_i;
        ``wheel``: the wheel's spin inertia.

        Raises:
            ShapeError: A per-CMG sequence does not have n entries.
        """
        values = {}
        for name in _INERTIA_FIELDS:
            v = np.asarray(getattr(self, name), dtype=float)
            if v.ndim == 1 and v.size != n:
                raise ShapeError(f"cmg_inertia.{name} has {v.size} entries, the array has {n} CMGs")
            values[name] = np.broadcast_to(v, (n,)).astype(float)
        return {
            "spin": values["gimbal_spin"] + values["wheel_spin"],
            "transverse": values["gimbal_transverse"] + values["wheel_transverse"],
            "gimbal": values["gimbal_axis"] + values["wheel_transverse"],
            "wheel": values["wheel_spin"],
        }

    def params(self) -> dict[str, Any]:
        """The five values, for reprs and metadata."""
        return {name: getattr(self, name) for name in _INERTIA_FIELDS}


class Spacecraft:
    """A rigid body with inertia ``J_B`` carrying the CMG ``array`` (the equations in the module docstring).

    Args:
        inertia: Body inertia ``J_B`` about the centre of mass, body frame, kg m^2: a (3, 3)
            symmetric positive-definite matrix, or (3,) principal moments (a diagonal matrix).
        array: The CMG array; its gimbal and rotor axes are in the body frame.
        cmg_inertia: The gimbals' and wheels' inertias (:class:`CMGInertia`), or None (the
            default): neglected. With them ``inertia`` is the hub's alone.

    Raises:
        InputTypeError: ``inertia`` is not real numbers, or ``array`` is not a CMGArray.
        ShapeError: ``inertia`` is not (3, 3) or (3,).
        NonFiniteError: ``inertia`` has NaN or inf.
        ParameterError: ``inertia`` is not symmetric (to 1e-9 relative) or not positive definite, or
            a principal moment lies outside :data:`INERTIA_RANGE` (1e-9 to 1e12 kg m^2).
        ShapeError: A per-CMG ``cmg_inertia`` value does not have one entry per CMG.
    """

    def __init__(self, inertia: Any, array: CMGArray, cmg_inertia: CMGInertia | None = None) -> None:
        J = real_array(inertia, "inertia", "shape (3, 3) or (3,) kg m^2")
        if J.shape == (3,):
            J = np.diag(J)
        if J.shape != (3, 3):
            raise ShapeError(f"inertia must have shape (3, 3) or (3,) in kg m^2, got shape {J.shape}")
        if not np.all(np.isfinite(J)):
            raise NonFiniteError("inertia must be finite (no NaN or inf)")
        scale = float(np.max(np.abs(J)))
        if scale > INERTIA_RANGE[1]:  # before J + J^T, which would overflow
            raise ParameterError(_out_of_range(np.abs(J).max(axis=1).tolist()))
        if scale == 0.0 or float(np.max(np.abs(J - J.T))) > 1e-9 * scale:
            raise ParameterError(f"inertia must be a symmetric (3, 3) matrix in kg m^2, got {J.tolist()}")
        J = 0.5 * (J + J.T)
        eig = np.linalg.eigvalsh(J)
        if eig[0] <= 1e-12 * scale:
            raise ParameterError(
                f"inertia must be positive definite; its eigenvalues are {eig.tolist()} kg m^2"
            )
        if eig[0] < INERTIA_RANGE[0] or eig[-1] > INERTIA_RANGE[1]:
            raise ParameterError(_out_of_range(eig.tolist()))
        self._inertia = J
        self._inverse = np.linalg.inv(J)
        self._inertia.setflags(write=False)
        self._inverse.setflags(write=False)
        self.array = check_array(array)
        if cmg_inertia is not None and not isinstance(cmg_inertia, CMGInertia):
            raise InputTypeError(
                f"cmg_inertia must be a CMGInertia or None, got {type(cmg_inertia).__name__}"
            )
        self.cmg_inertia = cmg_inertia
        self._per_cmg = None if cmg_inertia is None else cmg_inertia.per_cmg(self.array.n)

    @property
    def per_cmg_inertia(self) -> dict[str, FloatArray] | None:
        """The assemblies' inertias (:meth:`CMGInertia.per_cmg`), or None without the inertia model."""
        return self._per_cmg

    def with_array(self, array: CMGArray) -> Spacecraft:
        """The same body (and CMG inertias) carrying another array."""
        return Spacecraft(self._inertia, array, self.cmg_inertia)

    @property
    def inertia(self) -> FloatArray:
        """``J_B``, kg m^2, (3, 3), read-only."""
        return self._inertia

    @property
    def inertia_inverse(self) -> FloatArray:
        """``J_B^-1``, 1/(kg m^2), (3, 3), read-only."""
        return self._inverse

    def __repr__(self) -> str:
        extra = "" if self.cmg_inertia is None else f", cmg_inertia={self.cmg_inertia!r}"
        return f"Spacecraft(inertia={self._inertia.tolist()}, array={self.array!r}{extra})"

    def request(self, torque: FloatArray, omega: FloatArray, h: FloatArray) -> FloatArray:
        """The momentum rate the steering law must produce, ``hdot = -torque - omega x h``, N m (3,).

        Args:
            torque: The internal moment wanted on the body, N m, (3,).
            omega: Body rate, rad/s, (3,).
            h: Array momentum, body frame, N m s, (3,).

        Rows of each ((N, 3), :func:`~qpsteer.attitude.batch.simulate_attitude_batch`) give rows: the
        same operations on columns, the same bits per row.
        """
        t1, t2, t3 = _components(torque)
        c1, c2, c3 = cross_list(_components(omega), _components(h))
        out = [-t1 - c1, -t2 - c2, -t3 - c3]
        return np.stack(out, axis=-1) if np.ndim(torque) == 2 else np.array(out)

    def internal_moment(self, omega: FloatArray, h: FloatArray, hdot: FloatArray) -> FloatArray:
        """The internal moment the array puts on the body, ``-hdot - omega x h``, N m (3,)."""
        return self.request(hdot, omega, h)  # the same formula with hdot for the torque

    def angular_acceleration(
        self, omega: FloatArray, h: FloatArray, hdot: FloatArray, external: FloatArray
    ) -> FloatArray:
        """``omega_dot = J_B^-1 (-omega x (J_B omega + h) - hdot + M_ext)``, rad/s^2 (3,).

        Args:
            omega: Body rate, rad/s, (3,).
            h: Array momentum, body frame, N m s, (3,).
            hdot: ``J(theta) theta_dot``, the array momentum's rate in the body frame, N m, (3,).
            external: External moment, body frame, N m, (3,).
        """
        return self._inverse @ (external - hdot - cross(omega, self._inertia @ omega + h))

    def total_inertia(self, theta: FloatArray) -> FloatArray:
        """``J_s(theta)``: the hub's inertia plus the CMG assemblies', kg m^2.

        (3, 3), or (N, 3, 3) for rows of theta; ``J_B`` without the inertia model.
        """
        theta = np.asarray(theta, dtype=float)
        if self._per_cmg is None:
            return np.broadcast_to(self._inertia, (*theta.shape[:-1], 3, 3)).copy()
        r, t, g = self._axes(theta)
        c = self._per_cmg
        outer = (
            np.einsum("i,...ia,...ib->...ab", c["spin"], r, r)
            + np.einsum("i,...ia,...ib->...ab", c["transverse"], t, t)
            + np.einsum("i,ia,ib->ab", c["gimbal"], g, g)
        )
        return self._inertia + outer

    def _axes(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Unit spin r_i(theta), transverse t_i(theta) ((..., n, 3)) and gimbal g_i ((n, 3)) axes."""
        arr = self.array
        c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
        r0, t0 = arr.rotor_axes, arr.torque_axes
        return r0 * c + t0 * s, t0 * c - r0 * s, arr.gimbal_axes

    def body_momentum(
        self, omega: FloatArray, theta: FloatArray, theta_dot: FloatArray | None = None
    ) -> FloatArray:
        """The total angular momentum in the body frame, N m s: (3,), or (N, 3) for rows.

        ``J_B omega + h(theta)``; with the inertia model ``J_s(theta) omega + sum I_g theta_dot_i g_i
        + h(theta)`` (module docstring), which needs ``theta_dot`` (rad/s).

        Raises:
            ParameterError: The inertia model is on and ``theta_dot`` is None.
        """
        omega = np.asarray(omega, dtype=float)
        if self._per_cmg is None:
            return omega @ self._inertia + self.array.momentum(theta)
        if theta_dot is None:
            raise ParameterError("with the CMG inertias the body momentum needs theta_dot (rad/s)")
        Js = self.total_inertia(theta)
        gimbal = (np.asarray(theta_dot, dtype=float) * self._per_cmg["gimbal"]) @ self.array.gimbal_axes
        return np.einsum("...ab,...b->...a", Js, omega) + gimbal + self.array.momentum(theta)

    def inertial_momentum(
        self, q: FloatArray, omega: FloatArray, theta: FloatArray, theta_dot: FloatArray | None = None
    ) -> FloatArray:
        """``R(q) H``: the total angular momentum (:meth:`body_momentum`) in the inertial frame, N m s.

        Args:
            q: Attitude, scalar first, body to inertial: (4,) or (N, 4).
            omega: Body rate, rad/s: (3,) or (N, 3).
            theta: Gimbal angles, rad: (n,) or (N, n).
            theta_dot: Gimbal rates, rad/s, (n,) or (N, n): needed with the inertia model.
        """
        return rotate(q, self.body_momentum(omega, theta, theta_dot))

    def kinetic_energy(self, omega: FloatArray) -> FloatArray | float:
        """The body's rotational kinetic energy ``1/2 omega . J_B omega``, J: a float, or (N,) for (N, 3)."""
        w = np.asarray(omega, dtype=float)
        energy = 0.5 * np.einsum("...i,ij,...j->...", w, self._inertia, w)
        return float(energy) if np.ndim(energy) == 0 else energy
