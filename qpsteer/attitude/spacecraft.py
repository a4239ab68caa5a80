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

Assumptions: the gimbal and rotor inertias are neglected in :math:`J_B` (it is constant, whatever
the gimbal angles) and so are the gimbal-axis reaction torques; every rotor spins at a constant
speed, so each CMG's momentum has the constant magnitude ``h0`` of the array; the centre of mass
does not move.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, real_array
from qpsteer.attitude.quaternion import rotate
from qpsteer.errors import NonFiniteError, ParameterError, ShapeError
from qpsteer.model.array import CMGArray, check_array

__all__ = ["Spacecraft", "cross"]


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a x b`` for two (3,) vectors (cheaper than ``np.cross`` on one pair)."""
    a1, a2, a3 = a
    b1, b2, b3 = b
    return np.array([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1])


class Spacecraft:
    """A rigid body with inertia ``J_B`` carrying the CMG ``array`` (the equations in the module docstring).

    Args:
        inertia: Body inertia ``J_B`` about the centre of mass, body frame, kg m^2: a (3, 3)
            symmetric positive-definite matrix, or (3,) principal moments (a diagonal matrix).
        array: The CMG array; its gimbal and rotor axes are in the body frame.

    Raises:
        InputTypeError: ``inertia`` is not real numbers, or ``array`` is not a CMGArray.
        ShapeError: ``inertia`` is not (3, 3) or (3,).
        NonFiniteError: ``inertia`` has NaN or inf.
        ParameterError: ``inertia`` is not symmetric (to 1e-9 relative) or not positive definite.
    """

    def __init__(self, inertia: Any, array: CMGArray) -> None:
        J = real_array(inertia, "inertia", "shape (3, 3) or (3,) kg m^2")
        if J.shape == (3,):
            J = np.diag(J)
        if J.shape != (3, 3):
            raise ShapeError(f"inertia must have shape (3, 3) or (3,) in kg m^2, got shape {J.shape}")
        if not np.all(np.isfinite(J)):
            raise NonFiniteError("inertia must be finite (no NaN or inf)")
        scale = float(np.max(np.abs(J)))
        if scale == 0.0 or float(np.max(np.abs(J - J.T))) > 1e-9 * scale:
            raise ParameterError(f"inertia must be a symmetric (3, 3) matrix in kg m^2, got {J.tolist()}")
        J = 0.5 * (J + J.T)
        eig = np.linalg.eigvalsh(J)
        if eig[0] <= 1e-12 * scale:
            raise ParameterError(
                f"inertia must be positive definite; its eigenvalues are {eig.tolist()} kg m^2"
            )
        self._inertia = J
        self._inverse = np.linalg.inv(J)
        self._inertia.setflags(write=False)
        self._inverse.setflags(write=False)
        self.array = check_array(array)

    @property
    def inertia(self) -> FloatArray:
        """``J_B``, kg m^2, (3, 3), read-only."""
        return self._inertia

    @property
    def inertia_inverse(self) -> FloatArray:
        """``J_B^-1``, 1/(kg m^2), (3, 3), read-only."""
        return self._inverse

    def __repr__(self) -> str:
        return f"Spacecraft(inertia={self._inertia.tolist()}, array={self.array!r})"

    def request(self, torque: FloatArray, omega: FloatArray, h: FloatArray) -> FloatArray:
        """The momentum rate the steering law must produce, ``hdot = -torque - omega x h``, N m (3,).

        Args:
            torque: The internal moment wanted on the body, N m, (3,).
            omega: Body rate, rad/s, (3,).
            h: Array momentum, body frame, N m s, (3,).
        """
        return -torque - cross(omega, h)

    def internal_moment(self, omega: FloatArray, h: FloatArray, hdot: FloatArray) -> FloatArray:
        """The internal moment the array puts on the body, ``-hdot - omega x h``, N m (3,)."""
        return -hdot - cross(omega, h)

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

    def body_momentum(self, omega: FloatArray, theta: FloatArray) -> FloatArray:
        """``H = J_B omega + h(theta)`` in the body frame, N m s: (3,), or (N, 3) for rows of omega, theta."""
        return np.asarray(omega) @ self._inertia + self.array.momentum(theta)

    def inertial_momentum(self, q: FloatArray, omega: FloatArray, theta: FloatArray) -> FloatArray:
        """``R(q) (J_B omega + h(theta))``, the total angular momentum in the inertial frame, N m s.

        Args:
            q: Attitude, scalar first, body to inertial: (4,) or (N, 4).
            omega: Body rate, rad/s: (3,) or (N, 3).
            theta: Gimbal angles, rad: (n,) or (N, n).
        """
        return rotate(q, self.body_momentum(omega, theta))

    def kinetic_energy(self, omega: FloatArray) -> FloatArray | float:
        """The body's rotational kinetic energy ``1/2 omega . J_B omega``, J: a float, or (N,) for (N, 3)."""
        w = np.asarray(omega, dtype=float)
        energy = 0.5 * np.einsum("...i,ij,...j->...", w, self._inertia, w)
        return float(energy) if np.ndim(energy) == 0 else energy
