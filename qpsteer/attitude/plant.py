r"""The plant between two control samples: body, attitude, gimbals and servo, and its integrators.

The state is ``x = (q (4), omega (3), theta (n), theta_dot (n))``: the attitude (scalar first, body
to inertial), the body rate (rad/s), the gimbal angles (rad) and the actual gimbal rates (rad/s).
Over one control interval the servo's clipped command :math:`u` (rad/s, (n,)) is held and

.. math::

    \dot q = \tfrac12 q \otimes (0, \omega), \quad
    J_B \dot\omega = -\omega \times (J_B\omega + h(\theta)) - J(\theta)\dot\theta + M_{ext}(t), \quad
    \dot\theta = \theta_{dot}, \quad \ddot\theta = \text{servo}(u, \dot\theta),

(:mod:`qpsteer.attitude.spacecraft`, :mod:`qpsteer.attitude.servo`). :meth:`Plant.rk4` integrates
it with the classical fourth-order Runge-Kutta method at a fixed step and renormalises q after every
step; :meth:`Plant.adaptive` uses :func:`scipy.integrate.solve_ivp` over the interval and
renormalises q at its end.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.attitude.quaternion import normalize
from qpsteer.attitude.servo import Servo
from qpsteer.attitude.spacecraft import Spacecraft
from qpsteer.errors import NonFiniteError, SolverError

__all__ = ["ADAPTIVE_METHODS", "ExternalMoment", "Plant"]

#: The scipy integrators :func:`~qpsteer.attitude.simulate_attitude` accepts besides ``"rk4"``.
ADAPTIVE_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")

#: The external moment as a function of time: ``t (s) -> (3,)`` N m, body frame.
ExternalMoment = Callable[[float], FloatArray]


class Plant:
    """The right-hand side of the plant and its integration over one control interval.

    The right-hand side works in plain Python floats: on 15 state values numpy's per-call overhead
    costs several times the arithmetic.

    Args:
        spacecraft: The body and its array.
        servo: The gimbal servo.
        external: The external moment ``t -> (3,)`` N m (body frame), or None for none.
    """

    def __init__(self, spacecraft: Spacecraft, servo: Servo, external: ExternalMoment | None) -> None:
        array = spacecraft.array
        self.n = array.n
        self._rotor = tuple(array.R.T.tolist())  # h0_i r_i per CMG, N m s
        self._torque = tuple(array.T.T.tolist())  # h0_i t_i per CMG, N m s
        self._offset = array.locked_momentum.tolist()
        self._J = spacecraft.inertia.tolist()
        self._Jinv = spacecraft.inertia_inverse.tolist()
        self._servo = servo
        self._external = external

    def split(self, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(q (4,), omega (3,), theta (n,), theta_dot (n,))`` views of the state ``x``."""
        n = self.n
        return x[:4], x[4:7], x[7 : 7 + n], x[7 + n :]

    def rhs(self, t: float, x: list[float], command: list[float]) -> list[float]:
        """``dx/dt`` (floats) at time ``t`` (s) for the held, clipped gimbal-rate ``command`` (rad/s)."""
        n = self.n
        q0, q1, q2, q3, w1, w2, w3 = x[:7]
        theta_dot = x[7 + n :]
        h1, h2, h3 = self._offset
        d1 = d2 = d3 = 0.0
        for (r1, r2, r3), (p1, p2, p3), th, td in zip(self._rotor, self._torque, x[7 : 7 + n], theta_dot):
            c = math.cos(th)
            s = math.sin(th)
            h1 += r1 * c + p1 * s
            h2 += r2 * c + p2 * s
            h3 += r3 * c + p3 * s
            a = c * td
            b = s * td
            d1 += p1 * a - r1 * b
            d2 += p2 * a - r2 * b
            d3 += p3 * a - r3 * b
        (j11, j12, j13), (j21, j22, j23), (j31, j32, j33) = self._J
        H1 = j11 * w1 + j12 * w2 + j13 * w3 + h1
        H2 = j21 * w1 + j22 * w2 + j23 * w3 + h2
        H3 = j31 * w1 + j32 * w2 + j33 * w3 + h3
        m1, m2, m3 = (0.0, 0.0, 0.0) if self._external is None else self._external(t).tolist()
        e1 = m1 - d1 - (w2 * H3 - w3 * H2)
        e2 = m2 - d2 - (w3 * H1 - w1 * H3)
        e3 = m3 - d3 - (w1 * H2 - w2 * H1)
        (i11, i12, i13), (i21, i22, i23), (i31, i32, i33) = self._Jinv
        return [
            0.5 * (-q1 * w1 - q2 * w2 - q3 * w3),
            0.5 * (q0 * w1 + q2 * w3 - q3 * w2),
            0.5 * (q0 * w2 - q1 * w3 + q3 * w1),
            0.5 * (q0 * w3 + q1 * w2 - q2 * w1),
            i11 * e1 + i12 * e2 + i13 * e3,
            i21 * e1 + i22 * e2 + i23 * e3,
            i31 * e1 + i32 * e2 + i33 * e3,
            *theta_dot,
            *self._servo.acceleration(command, theta_dot),
        ]

    def rk4(self, t: float, x: FloatArray, command: FloatArray, dt: float, steps: int) -> FloatArray:
        """``steps`` RK4 steps of ``dt`` (s) from ``(t, x)``; q renormalised after each step."""
        f = self.rhs
        u = command.tolist()
        y = x.tolist()
        half = 0.5 * dt
        sixth = dt / 6.0
        for i in range(steps):
            ti = t + i * dt
            k1 = f(ti, y, u)
            k2 = f(ti + half, [a + half * b for a, b in zip(y, k1)], u)
            k3 = f(ti + half, [a + half * b for a, b in zip(y, k2)], u)
            k4 = f(ti + dt, [a + dt * b for a, b in zip(y, k3)], u)
            y = [a + sixth * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
            norm = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2] + y[3] * y[3])
            if not (math.isfinite(norm) and norm > 1e-12):
                raise NonFiniteError(f"the attitude quaternion has norm {norm!r} at t = {ti + dt:.6g} s")
            y[:4] = [v / norm for v in y[:4]]
        return np.array(y)

    def adaptive(
        self, t0: float, t1: float, x: FloatArray, command: FloatArray, method: str, rtol: float, atol: float
    ) -> FloatArray:
        """``solve_ivp`` from ``(t0, x)`` to ``t1`` (s) with ``method``; q renormalised at the end.

        Raises:
            SolverError: The integrator did not reach ``t1`` (``status`` = its message).
        """
        u = command.tolist()

        def fun(t: float, y: FloatArray) -> FloatArray:
            return np.array(self.rhs(t, y.tolist(), u))

        from scipy.integrate import solve_ivp  # on first use (scipy.integrate is slow to import)

        sol = solve_ivp(fun, (t0, t1), x, method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise SolverError(
                f"{method} failed between t = {t0:.6g} and {t1:.6g} s: {sol.message}", sol.message
            )
        out = np.array(sol.y[:, -1])
        out[:4] = normalize(out[:4])
        return out
