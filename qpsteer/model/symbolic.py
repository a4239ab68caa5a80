r"""The array kinematics as CasADi functions, generated from a :class:`~qpsteer.CMGArray`'s geometry.

One definition: the momentum :math:`f(\theta) = \sum_i h_{0,i}(\cos\theta_i\, r_i + \sin\theta_i\, t_i)`
is written once, symbolically, from the array's own columns ``array.R`` and ``array.T`` (the
matrices :class:`~qpsteer.model.kinematics.ArrayState` uses), and the tests hold the two to round-off;
everything else is derived from it by CasADi's automatic differentiation:

- ``jacobian``: :math:`J = \partial f / \partial \theta`, (3, n);
- ``m2``: :math:`m^2 = \det(J J^T)` (for n = 4 the Binet-Cauchy sum of squared 3 x 3 minors, which
  is never negative);
- ``null``: the cofactor null vector of eq. (5), :math:`C_i = (-1)^{i+1} \det J_i` (n = 4 only);
- ``c``: the extended-Jacobian constraint of eq. (7) in its smooth form
  :math:`c(\theta) = \nabla(m^2) \cdot n = 2 m\, (\nabla m \cdot n)`, with the same zero set as
  :math:`\nabla m \cdot n` wherever :math:`m > 0`; and ``Dc`` = :math:`\partial c / \partial \theta`.

The functions are built once per geometry and cached (:func:`kinematics`), so a steering law that
calls them every step never rebuilds a symbolic graph. Importing this module imports CasADi; the
laws that need it import it on first use.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.errors import ParameterError
from qpsteer.model.array import CMGArray

__all__ = ["SymbolicKinematics", "geometry_key", "kinematics", "momentum_expr"]


def momentum_expr(array: CMGArray, theta: Any) -> Any:
    """Symbolic array momentum ``f(theta)`` (3 x 1) for a CasADi column ``theta`` (n x 1).

    This is the only place the CMG momentum model is written for CasADi; it uses the array's own
    axes and rotor momenta, so any :class:`~qpsteer.CMGArray` (not only the pyramid) is supported.
    """
    R = ca.DM(array.R)  # (3, n): the same columns the numpy kinematics use
    T = ca.DM(array.T)
    # Locked rotors (CMGArray.with_locked) add their constant momentum; zero for other arrays.
    h_locked = ca.DM(np.asarray(array.locked_momentum).reshape(3, 1))
    return ca.mtimes(R, ca.cos(theta)) + ca.mtimes(T, ca.sin(theta)) + h_locked


@dataclass(frozen=True)
class SymbolicKinematics:
    """CasADi functions of the gimbal angles for one array (build with :func:`kinematics`).

    Attributes:
        n: Number of CMGs.
        momentum: ``theta (n) -> h (3)``, N m s.
        jacobian: ``theta (n) -> J (3, n)``, N m s / rad.
        m2: ``theta (n) -> det(J J^T)`` (the squared singularity measure).
        grad_m2: ``theta (n) -> d(m^2)/dtheta (n)``.
        null: ``theta (n) -> cofactor null vector (n)``; None unless n = 4.
        c: ``theta (n) -> grad(m^2) . n`` (the eq. (7) constraint); None unless n = 4.
        extended: ``theta (n) -> (J, Dc, c, m2)``: everything one extended-Jacobian step needs, in
            one call; None unless n = 4.
    """

    n: int
    momentum: ca.Function
    jacobian: ca.Function
    m2: ca.Function
    grad_m2: ca.Function
    null: ca.Function | None
    c: ca.Function | None
    extended: ca.Function | None

    def momentum_np(self, theta: FloatArray) -> FloatArray:
        """``momentum`` evaluated numerically, shape (3,)."""
        return np.asarray(self.momentum(theta)).reshape(3)

    def jacobian_np(self, theta: FloatArray) -> FloatArray:
        """``jacobian`` evaluated numerically, shape (3, n)."""
        return np.asarray(self.jacobian(theta)).reshape(3, self.n)

    def m_np(self, theta: FloatArray) -> float:
        """The singularity measure ``m = sqrt(det(J J^T))``."""
        return float(np.sqrt(max(float(self.m2(theta)), 0.0)))

    def null_np(self, theta: FloatArray) -> FloatArray:
        """The cofactor null vector, shape (n,) (n = 4 only)."""
        if self.null is None:
            raise ParameterError(f"the cofactor null vector needs n = 4 CMGs, the array has {self.n}")
        return np.asarray(self.null(theta)).reshape(self.n)

    def c_np(self, theta: FloatArray) -> float:
        """The eq. (7) constraint ``grad(m^2) . n`` (n = 4 only)."""
        if self.c is None:
            raise ParameterError(f"the eq. (7) constraint needs n = 4 CMGs, the array has {self.n}")
        return float(self.c(theta))


def geometry_key(array: CMGArray) -> tuple[int, bytes]:
    """A hashable key of the array's geometry (equal axes, h0 and locked momentum share it)."""
    parts = (array.gimbal_axes, array.rotor_axes, array.h0, array.locked_momentum)
    return array.n, b"".join(np.ascontiguousarray(a, dtype=float).tobytes() for a in parts)


_CACHE: dict[tuple[int, bytes], SymbolicKinematics] = {}


def kinematics(array: CMGArray) -> SymbolicKinematics:
    """The CasADi kinematics of ``array``, built on first use and cached by geometry.

    Args:
        array: The CMG array; two arrays with identical axes and rotor momenta share one entry.
    """
    key = geometry_key(array)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    n = array.n
    th = ca.SX.sym("theta", n)
    h = momentum_expr(array, th)
    J = ca.jacobian(h, th)
    null_f = c_f = ext_f = None
    if n == 4:
        cof = ca.vertcat(*[(-1.0) ** i * ca.det(J[:, [j for j in range(4) if j != i]]) for i in range(4)])
        m2 = ca.sumsqr(cof)
        grad = ca.gradient(m2, th)
        c = ca.dot(grad, cof)
        Dc = ca.jacobian(c, th)
        null_f = ca.Function("null_vector", [th], [cof], ["theta"], ["n"])
        c_f = ca.Function("c", [th], [c], ["theta"], ["c"])
        ext_f = ca.Function("extended", [th], [J, Dc, c, m2], ["theta"], ["J", "Dc", "c", "m2"])
    else:
        m2 = ca.det(ca.mtimes(J, J.T))
        grad = ca.gradient(m2, th)
    kin = SymbolicKinematics(
        n=n,
        momentum=ca.Function("momentum", [th], [h], ["theta"], ["h"]),
        jacobian=ca.Function("jacobian", [th], [J], ["theta"], ["J"]),
        m2=ca.Function("m2", [th], [m2], ["theta"], ["m2"]),
        grad_m2=ca.Function("grad_m2", [th], [grad], ["theta"], ["grad_m2"]),
        null=null_f,
        c=c_f,
        extended=ext_f,
    )
    _CACHE[key] = kin
    return kin
