r"""The steering-law protocol, the per-step result :class:`Step`, and the shared kernels.

A steering law maps the gimbal angles :math:`\theta` (rad, shape (n,)) and the torque request
:math:`\dot h` (N m = N m s / s, shape (3,)) to gimbal rates :math:`\dot\theta` (rad/s, shape (n,)):

.. math:: \dot\theta = \dot\theta_P + \dot\theta_N, \qquad J \dot\theta_N = 0 .

Per-step work for n = 4 is a few dozen flops, so the kernels below use plain Python floats:
numpy's per-call overhead (about 1 us) would dominate a 3 x 4 problem.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector
from qpsteer.array import CMGArray
from qpsteer.errors import ParameterError

__all__ = ["Geometry", "NullMotion", "SteeringLaw", "Step", "sr_gain"]

#: Singular values below ``SINGULAR_RCOND * sigma_max`` count as zero: the Jacobian is singular.
SINGULAR_RCOND = 1e-12
#: Below this m the pseudoinverse is computed from the SVD of J rather than from J J^T.
PINV_SVD_SWITCH = 1e-3


@dataclass(frozen=True)
class Step:
    """One evaluation of a steering law.

    Attributes:
        theta_dot: Commanded gimbal rates, rad/s, shape (n,); always finite.
        particular: Torque-producing part (pseudoinverse or SR inverse of the request), rad/s, (n,).
        null: Null-motion part (``J null = 0``), rad/s, shape (n,).
        m: Singularity measure ``sqrt(det(J J^T))`` at this state.
        k: SR weighting factor used (0 for the pseudoinverse).
        torque_error: ``hdot - J theta_dot``, N m, shape (3,).
        singular: The Jacobian is singular to working precision (smallest singular value below
            ``1e-12`` of the largest); an exact law then returns the truncated-SVD least-squares
            rates and cannot meet the request.
        lam: Null-motion gain lambda used (0 without null motion).
        fallback: The law could not use its primary method and fell back (QP laws).
        status: ``"closed-form"`` for the closed-form laws; the solver's status for QP laws.
        iterations: Solver iterations (0 for closed-form laws).
        solve_time: Solver wall time, s (0 for closed-form laws).
        bound_active: A rate bound is active at the solution (QP laws).
    """

    theta_dot: FloatArray
    particular: FloatArray
    null: FloatArray
    m: float
    k: float
    torque_error: FloatArray
    singular: bool = False
    lam: float = 0.0
    fallback: bool = False
    status: str = "closed-form"
    iterations: int = 0
    solve_time: float = 0.0
    bound_active: bool = False
    extras: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def _fast(cls, **values: Any) -> Step:
        """Build a Step without the frozen dataclass' per-field ``__setattr__`` (hot path)."""
        d = dict(_STEP_DEFAULTS)
        d["extras"] = {}
        d.update(values)
        obj = object.__new__(cls)
        object.__setattr__(obj, "__dict__", d)
        return obj


_STEP_DEFAULTS: dict[str, Any] = {
    "singular": False,
    "lam": 0.0,
    "fallback": False,
    "status": "closed-form",
    "iterations": 0,
    "solve_time": 0.0,
    "bound_active": False,
}


def sr_gain(m: float, k0: float = 0.1, k_max: float = 0.2, m_cr: float = 1.0) -> float:
    """The paper's SR weighting schedule: 0 above ``m_cr``, else ``min(k0 / m, k_max)``."""
    if m > m_cr:
        return 0.0
    if m <= 0.0 or k0 >= k_max * m:
        return k_max
    return k0 / m


class Geometry:
    """Per-step quantities of the array at ``theta``, as plain floats.

    Attributes:
        rows: The three rows of J, each a list of n floats.
        A: ``J J^T`` as nested tuples (3 x 3, symmetric).
        m: ``sqrt(det(J J^T))``.
        scale3: ``max(h0)**3``, the scale of m.
        cofactor: For n = 4 the cofactor null vector (list of 4 floats), else None.
    """

    __slots__ = ("A", "cofactor", "m", "n", "rows", "scale3", "theta")

    def __init__(self, array: CMGArray, theta: FloatArray) -> None:
        n = array.n
        th = theta.tolist()
        R0, R1, R2 = array._Rrows
        T0, T1, T2 = array._Trows
        if n == 4:
            t0, t1, t2, t3 = th
            c0, c1, c2, c3 = math.cos(t0), math.cos(t1), math.cos(t2), math.cos(t3)
            s0, s1, s2, s3 = math.sin(t0), math.sin(t1), math.sin(t2), math.sin(t3)
            r0 = [
                T0[0] * c0 - R0[0] * s0,
                T0[1] * c1 - R0[1] * s1,
                T0[2] * c2 - R0[2] * s2,
                T0[3] * c3 - R0[3] * s3,
            ]
            r1 = [
                T1[0] * c0 - R1[0] * s0,
                T1[1] * c1 - R1[1] * s1,
                T1[2] * c2 - R1[2] * s2,
                T1[3] * c3 - R1[3] * s3,
            ]
            r2 = [
                T2[0] * c0 - R2[0] * s0,
                T2[1] * c1 - R2[1] * s1,
                T2[2] * c2 - R2[2] * s2,
                T2[3] * c3 - R2[3] * s3,
            ]
        else:
            c = list(map(math.cos, th))
            s = list(map(math.sin, th))
            r0 = [tt * cc - rr * ss for tt, rr, cc, ss in zip(T0, R0, c, s)]
            r1 = [tt * cc - rr * ss for tt, rr, cc, ss in zip(T1, R1, c, s)]
            r2 = [tt * cc - rr * ss for tt, rr, cc, ss in zip(T2, R2, c, s)]
        self.rows = (r0, r1, r2)
        self.theta = theta
        self.n = n
        #: The cube of the largest rotor momentum: the scale of m (N^3 m^3 s^3).
        self.scale3 = array._h0_max3
        if n == 4:
            a0, a1, a2, a3 = r0
            b0, b1, b2, b3 = r1
            c0, c1, c2, c3 = r2
            a01 = a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3
            a02 = a0 * c0 + a1 * c1 + a2 * c2 + a3 * c3
            a12 = b0 * c0 + b1 * c1 + b2 * c2 + b3 * c3
            self.A = (
                (a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3, a01, a02),
                (a01, b0 * b0 + b1 * b1 + b2 * b2 + b3 * b3, a12),
                (a02, a12, c0 * c0 + c1 * c1 + c2 * c2 + c3 * c3),
            )
            p01 = b0 * c1 - b1 * c0
            p02 = b0 * c2 - b2 * c0
            p03 = b0 * c3 - b3 * c0
            p12 = b1 * c2 - b2 * c1
            p13 = b1 * c3 - b3 * c1
            p23 = b2 * c3 - b3 * c2
            k0 = a1 * p23 - a2 * p13 + a3 * p12
            k1 = a2 * p03 - a0 * p23 - a3 * p02
            k2 = a0 * p13 - a1 * p03 + a3 * p01
            k3 = a1 * p02 - a0 * p12 - a2 * p01
            self.cofactor: list[float] | None = [k0, k1, k2, k3]
            # Binet-Cauchy: det(J J^T) = sum of squared 3 x 3 minors, never negative.
            self.m = math.sqrt(k0 * k0 + k1 * k1 + k2 * k2 + k3 * k3)
        else:
            a01, a02, a12 = _dot(r0, r1), _dot(r0, r2), _dot(r1, r2)
            self.A = (
                (_dot(r0, r0), a01, a02),
                (a01, _dot(r1, r1), a12),
                (a02, a12, _dot(r2, r2)),
            )
            self.cofactor = None
            self.m = math.sqrt(max(_det3(self.A, 0.0), 0.0))

    def jacobian(self) -> FloatArray:
        """J as a numpy array, shape (3, n)."""
        return np.array(self.rows)

    def apply(self, x: list[float]) -> list[float]:
        """``J x`` for a list of n floats."""
        return [_dot(r, x) for r in self.rows]

    def apply_transpose(self, y: list[float]) -> list[float]:
        """``J^T y`` for a list of 3 floats."""
        r0, r1, r2 = self.rows
        y0, y1, y2 = y
        return [a * y0 + b * y1 + c * y2 for a, b, c in zip(r0, r1, r2)]

    def solve_damped(self, b: list[float], k: float) -> list[float] | None:
        """``J^T (J J^T + k I)^{-1} b`` by Cramer's rule on the 3 x 3 system.

        Returns None when the system is too ill-conditioned for it (k = 0 and m below
        ``PINV_SVD_SWITCH``); the caller then uses :func:`pinv_svd`.
        """
        if k == 0.0 and self.m < PINV_SVD_SWITCH:
            return None
        (a00, a01, a02), (_, a11, a12), (_, _, a22) = self.A
        a00 += k
        a11 += k
        a22 += k
        c00 = a11 * a22 - a12 * a12
        c01 = a02 * a12 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        c11 = a00 * a22 - a02 * a02
        c12 = a01 * a02 - a00 * a12
        c22 = a00 * a11 - a01 * a01
        det = a00 * c00 + a01 * c01 + a02 * c02
        b0, b1, b2 = b
        inv = 1.0 / det
        y = [
            (c00 * b0 + c01 * b1 + c02 * b2) * inv,
            (c01 * b0 + c11 * b1 + c12 * b2) * inv,
            (c02 * b0 + c12 * b1 + c22 * b2) * inv,
        ]
        return self.apply_transpose(y)

    def pinv_svd(self, b: list[float]) -> tuple[list[float], bool]:
        """Minimum-norm least-squares ``J^+ b`` from the SVD, truncated at ``SINGULAR_RCOND``.

        Returns the rates and whether J is singular to working precision.
        """
        u, sv, vt = np.linalg.svd(self.jacobian(), full_matrices=False)
        cutoff = SINGULAR_RCOND * sv[0]
        keep = sv > cutoff
        coeff = np.where(keep, (u.T @ np.asarray(b)) / np.where(keep, sv, 1.0), 0.0)
        return (vt.T @ coeff).tolist(), not bool(keep.all())


def _dot(a: list[float], b: list[float]) -> float:
    return sum([x * y for x, y in zip(a, b)])


def _det3(A: tuple[tuple[float, ...], ...], k: float) -> float:
    """Determinant of the symmetric ``A + k I``."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A
    a00 += k
    a11 += k
    a22 += k
    return a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)


class NullMotion(ABC):
    """A null-motion term added to a law's torque-producing rates (``J null = 0``)."""

    @abstractmethod
    def compute(self, geometry: Geometry) -> tuple[list[float], float]:
        """Null rates (n floats, rad/s) and the gain used, for the state in ``geometry``."""

    def params(self) -> dict[str, Any]:
        """The parameters, for summaries and reprs."""
        return {}


class SteeringLaw(ABC):
    """The protocol every steering law follows: ``law.rates(array, theta, hdot) -> Step``.

    Subclasses set ``name`` (the registry name) and implement :meth:`_step`; input checking is done
    here once. Stateful laws (QP laws with an acceleration limit or a warm-started workspace)
    override :meth:`reset`, which :func:`qpsteer.simulate` calls before a run.
    """

    #: The registry name (``"sr+null"``); set per instance by the laws and by :func:`qpsteer.laws.get`.
    name: str = "law"
    #: True when the law solves ``J theta_dot = hdot`` exactly and so cannot leave a singular
    #: state that blocks the requested torque (the simulator then ends the run).
    exact: ClassVar[bool] = False

    def rates(self, array: CMGArray, theta: ArrayLike, hdot: ArrayLike) -> Step:
        """Gimbal rates for torque request ``hdot`` at gimbal angles ``theta``.

        Args:
            array: The CMG array.
            theta: Gimbal angles, rad, shape (n,).
            hdot: Requested momentum rate (torque on the array), N m, shape (3,).

        Raises:
            ShapeError: ``theta`` is not (n,) or ``hdot`` is not (3,).
            NonFiniteError: ``theta`` or ``hdot`` has NaN or inf.
        """
        th = as_vector(theta, array.n, "theta", " rad")
        hd = as_vector(hdot, 3, "hdot", " N m")
        return self._step(array, th, hd)

    @abstractmethod
    def _step(self, array: CMGArray, theta: FloatArray, hdot: FloatArray) -> Step:
        """Compute one step from validated inputs."""

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless laws need nothing
        """Forget any state carried between steps (no-op for stateless laws)."""

    def params(self) -> dict[str, Any]:
        """The law's parameters, for summaries and reprs."""
        return {}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.params().items())
        return f"{type(self).__name__}({args})"


def check_positive(value: float, name: str, allow_zero: bool = False) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` if it is not finite and positive."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{name} must be finite and {bound}, got {value!r}")
    return v


def check_null(null: NullMotion | None) -> NullMotion | None:
    """Return ``null`` or raise :class:`ParameterError` if it is neither a NullMotion nor None."""
    if null is not None and not isinstance(null, NullMotion):
        raise ParameterError(f"null must be a NullMotion (e.g. NondirectionalNull()) or None, got {null!r}")
    return null


def damped_step(
    array: CMGArray,
    theta: FloatArray,
    hdot: FloatArray,
    null: NullMotion | None,
    gain: Callable[[float], float] | None = None,
) -> Step:
    r"""One closed-form step :math:`J^T (J J^T + k I)^{-1} \dot h` plus null motion.

    ``gain`` maps m to k (the SR schedule); None means k = 0, the pseudoinverse, which switches to
    the truncated SVD of J near singular states (``Step.singular`` at an exact one).
    """
    geo = Geometry(array, theta)
    k = 0.0 if gain is None else gain(geo.m)
    b = hdot.tolist()
    particular = geo.solve_damped(b, k)
    singular = False
    if particular is None:
        particular, singular = geo.pinv_svd(b)
    if null is None:
        null_rates, lam = [0.0] * array.n, 0.0
    else:
        null_rates, lam = null.compute(geo)
    return finish_step(geo, hdot, particular, null_rates, k, lam, singular)


def finish_step(
    geometry: Geometry,
    hdot: FloatArray,
    particular: list[float],
    null: list[float],
    k: float,
    lam: float,
    singular: bool,
    total: list[float] | None = None,
    **fields: Any,
) -> Step:
    """Assemble a :class:`Step`: the rates, the torque error ``hdot - J theta_dot``, the diagnostics.

    ``total`` is ``particular + null`` unless given (a QP law passes its solution, exactly as
    clipped onto the box); ``fields`` are further :class:`Step` fields (``status``, ``fallback``, ...).
    """
    n = geometry.n
    if total is None:
        total = [p + q for p, q in zip(particular, null)]
    r0, r1, r2 = geometry.rows
    h0, h1, h2 = hdot.tolist()
    if n == 4:
        x0, x1, x2, x3 = total
        error = [
            h0 - (r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * x3),
            h1 - (r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * x3),
            h2 - (r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * x3),
        ]
    else:
        error = [h0 - _dot(r0, total), h1 - _dot(r1, total), h2 - _dot(r2, total)]
    # One allocation for all four vectors; each field is its own non-overlapping slice.
    flat = np.array(total + particular + null + error)
    return Step._fast(
        theta_dot=flat[:n],
        particular=flat[n : 2 * n],
        null=flat[2 * n : 3 * n],
        m=geometry.m,
        k=k,
        torque_error=flat[3 * n :],
        singular=singular,
        lam=lam,
        **fields,
    )
