r"""The plant between two control samples: body, attitude, gimbals and servo, and its integrators.

The state is ``x = (q (4), omega (3), theta (n), theta_dot (n))``: the attitude (scalar first, body
to inertial), the body rate (rad/s), the gimbal angles (rad) and the actual gimbal rates (rad/s).
Over one control interval the servo's clipped command :math:`u` (rad/s, (n,)) is held and

.. math::

    \dot q = \tfrac12 q \otimes (0, \omega), \quad
    J_B \dot\omega = -\omega \times (J_B\omega + h(\theta)) - J(\theta)\dot\theta + M_{ext}(t), \quad
    \dot\theta = \theta_{dot}, \quad \ddot\theta = \text{servo}(u, \dot\theta),

(:mod:`qpsteer.attitude.spacecraft`, :mod:`qpsteer.attitude.servo`). With the gimbal and wheel
inertias (``Spacecraft(..., cmg_inertia=...)``) the body's equation is the multibody one of
:mod:`qpsteer.attitude.spacecraft`: a computed-torque servo makes :math:`\ddot\theta` its command,
a speed loop (:class:`~qpsteer.attitude.GimbalServo`) applies the motor torque
:math:`I_g\,\text{servo}(u, \dot\theta)` and the gimbal's equation gives :math:`\ddot\theta`.
:meth:`Plant.rk4` integrates it with the classical fourth-order Runge-Kutta method at a fixed
step and renormalises q after every step; :meth:`Plant.adaptive` uses
:func:`scipy.integrate.solve_ivp` over the interval and renormalises q at its end.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from qpsteer._validate import FloatArray
from qpsteer.attitude.quaternion import normalize
from qpsteer.attitude.servo import Servo
from qpsteer.attitude.spacecraft import Spacecraft, cross
from qpsteer.errors import NonFiniteError, ParameterError, SolverError
from qpsteer.model.kinematics import cramer3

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
        inertia = spacecraft.per_cmg_inertia
        self.multibody = inertia is not None
        if inertia is not None:
            self._setup_multibody(spacecraft, servo, inertia)
            self.rhs = self._rhs_multibody  # type: ignore[method-assign]
        #: Whether :meth:`rk4` runs the compiled kernel (``qpsteer/native/plant.c``: the rigid plant with
        #: an ideal or first-order servo and no external moment; the same bits as the Python code).
        self.native = False
        if inertia is None and external is None:
            self._setup_native(array, servo)

    def _setup_native(self, array: object, servo: Servo) -> None:
        """Use the compiled RK4 when the kernel is available and covers this servo."""
        from qpsteer.attitude.servo import GimbalServo
        from qpsteer.native import plant_kernel

        kind = type(servo).acceleration
        if kind is Servo.acceleration:
            first_order, bandwidth, limit = 0, 0.0, None
        elif kind is GimbalServo.acceleration:
            first_order, bandwidth, limit = 1, float(servo.bandwidth), servo.accel_limit  # type: ignore[attr-defined]
        else:
            return  # a servo of the caller's: its Python acceleration
        kernel = plant_kernel()
        if kernel is None or self.n > kernel.maxn:
            return
        self._kernel = kernel
        self._arrays = tuple(
            np.ascontiguousarray(a, dtype=float)
            for a in (self._rotor, self._torque, self._offset, self._J, self._Jinv)
        )
        # The kernel's state and command buffers, and every pointer, taken once: ``ndarray.ctypes``
        # costs about 1 us per access, more than the rest of a call's Python (one plant, one run).
        self._y = np.zeros(7 + 2 * self.n)
        self._u = np.zeros(self.n)
        self._native_args = (
            self.n, *(a.ctypes.data for a in self._arrays), first_order, bandwidth, int(limit is not None),
            0.0 if limit is None else float(limit), self._u.ctypes.data,
        )  # fmt: skip
        self._y_pointer = self._y.ctypes.data
        self.native = True
        self.rk4 = self._rk4_native  # type: ignore[method-assign]

    def _setup_multibody(self, spacecraft: Spacecraft, servo: Servo, inertia: dict[str, FloatArray]) -> None:
        """The per-CMG constants of the multibody right-hand side (floats)."""
        if servo.ideal:
            raise ParameterError(
                "an ideal servo (rates that jump) would need an infinite gimbal torque on a gimbal with "
                "inertia: use ComputedTorqueServo or GimbalServo with cmg_inertia"
            )
        self._torque_loop = bool(getattr(servo, "torque_loop", False))
        if self._torque_loop and float(np.min(inertia["gimbal"])) <= 0.0:
            raise ParameterError(
                "GimbalServo with cmg_inertia drives each gimbal with a motor torque I_g servo(u, rate): "
                "every CMG needs an inertia > 0 about its gimbal axis (or use ComputedTorqueServo)"
            )
        array = spacecraft.array
        g = array.gimbal_axes
        self._cmgs = tuple(
            zip(
                array.rotor_axes.tolist(), array.torque_axes.tolist(), g.tolist(), array.h0.tolist(),
                inertia["spin"].tolist(), inertia["transverse"].tolist(), inertia["gimbal"].tolist(),
            )
        )  # fmt: skip
        # The constant part of the inertia matrix: J_B + sum I_g g g^T (the torque loop's Schur
        # complement leaves the gimbal terms out).
        base = spacecraft.inertia if self._torque_loop else spacecraft.inertia + (g.T * inertia["gimbal"]) @ g
        self._base = (base[0, 0], base[0, 1], base[0, 2], base[1, 1], base[1, 2], base[2, 2])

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

    def _rhs_multibody(self, t: float, x: list[float], command: list[float]) -> list[float]:
        """``dx/dt`` with the gimbal and wheel inertias (the multibody body equation; floats)."""
        n = self.n
        q0, q1, q2, q3, w1, w2, w3 = x[:7]
        theta_dot = x[7 + n :]
        accel = self._servo.acceleration(command, theta_dot)
        torque_loop = self._torque_loop
        j00, j01, j02, j11, j12, j22 = self._base
        H1, H2, H3 = self._offset  # the array momentum, then the total momentum H
        (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = self._J
        H1 += a11 * w1 + a12 * w2 + a13 * w3
        H2 += a21 * w1 + a22 * w2 + a23 * w3
        H3 += a31 * w1 + a32 * w2 + a33 * w3
        f1 = f2 = f3 = 0.0  # the gimbal-rate terms and the gimbals' reactions
        assemblies = []
        for ((r01, r02, r03), (t01, t02, t03), (g1, g2, g3), h0, js, jt, jg), th, td, a in zip(
            self._cmgs, x[7 : 7 + n], theta_dot, accel
        ):
            c = math.cos(th)
            s = math.sin(th)
            r1, r2, r3 = r01 * c + t01 * s, r02 * c + t02 * s, r03 * c + t03 * s
            p1, p2, p3 = t01 * c - r01 * s, t02 * c - r02 * s, t03 * c - r03 * s
            wr = r1 * w1 + r2 * w2 + r3 * w3
            wt = p1 * w1 + p2 * w2 + p3 * w3
            wg = g1 * w1 + g2 * w2 + g3 * w3
            # the assembly's momentum h_A = I_s w_r r + I_t w_t t + I_g (w_g + theta_dot) g + h0 r
            cr = js * wr + h0
            ct = jt * wt
            cg = jg * (wg + td)
            e1 = cr * r1 + ct * p1 + cg * g1
            e2 = cr * r2 + ct * p2 + cg * g2
            e3 = cr * r3 + ct * p3 + cg * g3
            H1 += e1
            H2 += e2
            H3 += e3
            d = (js - jt) * td
            cr = d * wt
            ct = d * wr + h0 * td
            f1 += cr * r1 + ct * p1
            f2 += cr * r2 + ct * p2
            f3 += cr * r3 + ct * p3
            if torque_loop:
                # I_g (g . omega_dot + theta_ddot) = I_g a - g . (omega x h_A): the gimbal's reaction
                react = g1 * (w2 * e3 - w3 * e2) + g2 * (w3 * e1 - w1 * e3) + g3 * (w1 * e2 - w2 * e1)
                k = jg * a - react
                assemblies.append((g1, g2, g3, jg, a, react))
            else:
                k = jg * a
            f1 += k * g1
            f2 += k * g2
            f3 += k * g3
            # J_s += I_s r r^T + I_t t t^T (I_g g g^T is in the base)
            j00 += js * r1 * r1 + jt * p1 * p1
            j01 += js * r1 * r2 + jt * p1 * p2
            j02 += js * r1 * r3 + jt * p1 * p3
            j11 += js * r2 * r2 + jt * p2 * p2
            j12 += js * r2 * r3 + jt * p2 * p3
            j22 += js * r3 * r3 + jt * p3 * p3
        m1, m2, m3 = (0.0, 0.0, 0.0) if self._external is None else self._external(t).tolist()
        b1 = m1 - f1 - (w2 * H3 - w3 * H2)
        b2 = m2 - f2 - (w3 * H1 - w1 * H3)
        b3 = m3 - f3 - (w1 * H2 - w2 * H1)
        o1, o2, o3 = cramer3((j00, j01, j02, j11, j12, j22), (b1, b2, b3))
        if torque_loop:
            accel = [
                u - (g1 * o1 + g2 * o2 + g3 * o3) - react / jg for g1, g2, g3, jg, u, react in assemblies
            ]
        return [
            0.5 * (-q1 * w1 - q2 * w2 - q3 * w3),
            0.5 * (q0 * w1 + q2 * w3 - q3 * w2),
            0.5 * (q0 * w2 - q1 * w3 + q3 * w1),
            0.5 * (q0 * w3 + q1 * w2 - q2 * w1),
            o1,
            o2,
            o3,
            *theta_dot,
            *accel,
        ]

    def hub_moment(self, t: float, x: FloatArray, command: FloatArray) -> FloatArray:
        """The moment the CMG assemblies put on the hub at ``(t, x)`` under ``command``, N m (3,).

        ``J_B omega_dot + omega x J_B omega - M_ext`` (Euler's equation of the hub alone): the internal
        moment the array delivers, with every inertial reaction in it.
        """
        y = x.tolist()
        d = self.rhs(t, y, command.tolist())
        J = np.array(self._J)
        w = np.array(y[4:7])
        external = np.zeros(3) if self._external is None else np.asarray(self._external(t), dtype=float)
        return J @ np.array(d[4:7]) + cross(w, J @ w) - external

    def rk4(self, t: float, x: FloatArray, command: FloatArray, dt: float, steps: int) -> FloatArray:
        """``steps`` RK4 steps of ``dt`` (s) from ``(t, x)``; q renormalised after each step."""
        f = self.rhs
        u = command.tolist()
        y = x.tolist()
        half = 0.5 * dt
        sixth = dt / 6.0
        z, ti = y, t  # the stage's state and time (for the message of a stage that overflowed)
        try:
            for i in range(steps):
                ti = t + i * dt
                z = y
                k1 = f(ti, z, u)
                z = [a + half * b for a, b in zip(y, k1)]
                k2 = f(ti + half, z, u)
                z = [a + half * b for a, b in zip(y, k2)]
                k3 = f(ti + half, z, u)
                z = [a + dt * b for a, b in zip(y, k3)]
                k4 = f(ti + dt, z, u)
                y = [a + sixth * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
                norm = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2] + y[3] * y[3])
                if not (math.isfinite(norm) and norm > 1e-12):
                    raise NonFiniteError(f"the attitude quaternion has norm {norm!r} at t = {ti + dt:.6g} s")
                y[:4] = [v / norm for v in y[:4]]
        except ValueError as exc:  # math.cos of an infinite gimbal angle: "math domain error"
            raise _overflowed(z, ti, exc) from exc
        return np.array(y)

    def _rk4_native(self, t: float, x: FloatArray, command: FloatArray, dt: float, steps: int) -> FloatArray:
        """:meth:`rk4` in C (``qpsteer/native/plant.c``): the same steps, the same bits."""
        y = self._y
        y[:] = x
        self._u[:] = command
        failed = self._kernel.rk4(*self._native_args, float(dt), int(steps), self._y_pointer)
        if failed:
            raise self._quaternion_failure(y, t, failed, dt)
        return y.copy()

    def rk4_rows(
        self, t: float, x: FloatArray, command: FloatArray, dt: float, steps: int
    ) -> tuple[FloatArray, list[NonFiniteError | None]]:
        """:meth:`rk4` on each row of ``x`` (N, 7 + 2n) under its row of ``command`` (N, n).

        Returns the new states (N, 7 + 2n; a failed row holds where its quaternion failed) and, per
        row, None or the NonFiniteError :meth:`rk4` raises on that row. The compiled kernel steps
        every row in one call (``qpsteer_plant_rk4_rows``); otherwise, row by row in Python.
        """
        y = np.array(x, dtype=float, order="C")
        errors: list[NonFiniteError | None] = [None] * len(y)
        if not self.native:
            for r in range(len(y)):
                try:
                    y[r] = self.rk4(t, y[r], command[r], dt, steps)
                except NonFiniteError as exc:
                    errors[r] = exc
            return y, errors
        u = np.ascontiguousarray(command, dtype=float)
        failed = np.zeros(len(y), dtype=np.intc)
        count, first = len(y), self._native_args[:-1]  # rk4's arguments without its u buffer
        self._kernel.rk4_rows(
            count, *first, u.ctypes.data, float(dt), int(steps), y.ctypes.data, failed.ctypes.data
        )
        for r in np.flatnonzero(failed).tolist():
            errors[r] = self._quaternion_failure(y[r], t, int(failed[r]), dt)
        return y, errors

    @staticmethod
    def _quaternion_failure(y: FloatArray, t: float, failed: int, dt: float) -> NonFiniteError:
        norm = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2] + y[3] * y[3])
        ti = t + (failed - 1) * dt
        return NonFiniteError(f"the attitude quaternion has norm {norm!r} at t = {ti + dt:.6g} s")

    def adaptive(
        self, t0: float, t1: float, x: FloatArray, command: FloatArray, method: str, rtol: float, atol: float
    ) -> FloatArray:
        """``solve_ivp`` from ``(t0, x)`` to ``t1`` (s) with ``method``; q renormalised at the end.

        Raises:
            SolverError: The integrator did not reach ``t1`` (``status`` = its message).
        """
        u = command.tolist()

        def fun(t: float, y: FloatArray) -> FloatArray:
            z = y.tolist()
            try:
                return np.array(self.rhs(t, z, u))
            except ValueError as exc:  # math.cos of an infinite gimbal angle
                raise _overflowed(z, t, exc) from exc

        from scipy.integrate import solve_ivp  # on first use (scipy.integrate is slow to import)

        sol = solve_ivp(fun, (t0, t1), x, method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise SolverError(
                f"{method} failed between t = {t0:.6g} and {t1:.6g} s: {sol.message}", sol.message
            )
        out = np.array(sol.y[:, -1])
        out[:4] = normalize(out[:4])
        return out


def _overflowed(z: list[float], t: float, exc: ValueError) -> Exception:
    """The error of a plant evaluation that raised ``exc`` at the state ``z``, time ``t`` (s).

    A :class:`~qpsteer.errors.NonFiniteError` (the run ends ``"failed"``) when ``z`` holds an
    infinity (a gimbal angle or rate that overflowed within a step: a step too long for the servo
    and the inertias); else ``exc`` itself (an external moment's own error, say).
    """
    if math.isfinite(sum(z)):
        return exc
    return NonFiniteError(
        f"the plant's state became non-finite within the step at t = {t:.6g} s (a gimbal angle or rate "
        "overflowed: a shorter dt, or check the inertias and the servo)"
    )
