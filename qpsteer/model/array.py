r"""Geometry and kinematics of an array of single-gimbal control moment gyroscopes.

CMG ``i`` has a unit gimbal axis :math:`g_i`, a unit rotor direction :math:`r_i` at zero gimbal
angle (perpendicular to :math:`g_i`) and a rotor momentum :math:`h_{0,i}` (N m s). With the torque
direction :math:`t_i = g_i \times r_i`, its momentum at gimbal angle :math:`\theta_i` (rad) is

.. math:: h_i(\theta_i) = h_{0,i} (\cos\theta_i \, r_i + \sin\theta_i \, t_i),

the array momentum is :math:`h = f(\theta) = \sum_i h_i` (eq. (1) of Bedrossian et al.) and the
Jacobian :math:`J = \partial f / \partial \theta` has columns
:math:`h_{0,i} (-\sin\theta_i \, r_i + \cos\theta_i \, t_i)` (N m s / rad), eq. (2).

A failed (locked) gimbal is modelled by :meth:`CMGArray.with_locked`: a new array of the free
gimbals only, whose momentum carries the locked rotors' constant momentum :math:`h_L`,

.. math:: f_L(\theta_F) = \sum_{i \in F} h_i(\theta_i) + h_L, \qquad
    h_L = \sum_{j \in L} h_j(\bar\theta_j),

so :math:`f_L(\theta_F) = f(\theta)` with the locked angles :math:`\bar\theta_L` filled in, and
:math:`J_L = \partial f_L / \partial \theta_F` is J without the locked columns. Only
:meth:`CMGArray.momentum` (and :meth:`CMGArray.momentum_and_jacobian`) and
:meth:`CMGArray.envelope_radius` see :math:`h_L`: the Jacobian, :attr:`CMGArray.R`,
:attr:`CMGArray.T`, :attr:`CMGArray.float_rows`, :meth:`CMGArray.rotor_momenta` and
:meth:`CMGArray.state` (so every law and singularity measure) are those of the free gimbals.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from qpsteer._validate import FloatArray, as_vector, check_h0, real_array, real_number, unit_vector
from qpsteer.errors import GeometryError, InputTypeError, LockedGimbalError, NonFiniteError, ShapeError
from qpsteer.model.kinematics import ArrayState

__all__ = [
    "MAX_CMGS",
    "CMGArray",
    "check_array",
    "cmg_numbers",
    "describe_array",
    "failure_note",
    "locked_meta",
    "locked_note",
    "pyramid",
]

_AXIS_TOL = 1e-9
#: The most CMGs an array may have (flight arrays have 4 to 12; a law's n x n matrices and the atlas's
#: 2^n sign sets make far larger ones a memory error, not a study).
MAX_CMGS = 1000


class CMGArray:
    """An array of ``n`` single-gimbal CMGs.

    Args:
        gimbal_axes: Unit gimbal axes in the spacecraft frame, shape (n, 3).
        rotor_axes: Unit rotor directions at zero gimbal angle, shape (n, 3), each perpendicular to
            its gimbal axis.
        h0: Rotor angular momentum magnitude, N m s: a positive scalar or shape (n,), each in
            ``[H0_MIN, H0_MAX]`` = [1e-12, 1e12] N m s.
        label: What the array is, in words, for titles and summaries (``"54.73 deg pyramid"``; the
            builders set it; :func:`describe_array` adds the rotor momentum and any failure).

    Raises:
        InputTypeError: An argument holds strings, bools, complex numbers, dates or other objects.
        ShapeError: ``gimbal_axes`` or ``rotor_axes`` is not of shape (n, 3) with the same n >= 3
            (or is ragged), or ``h0`` is neither a scalar nor of shape (n,).
        NonFiniteError: Any value is NaN or infinite.
        GeometryError: An axis is not of unit length (within 1e-9), a rotor axis is not perpendicular
            to (or is parallel to) its gimbal axis, or ``h0 <= 0``.
        MagnitudeError: An ``h0`` outside ``[H0_MIN, H0_MAX]`` (beyond it ``m ~ h0^3`` and
            ``det(J J^T) ~ h0^6`` leave the float range).
    """

    def __init__(
        self, gimbal_axes: ArrayLike, rotor_axes: ArrayLike, h0: ArrayLike = 1.0, *, label: str = ""
    ) -> None:
        if not isinstance(label, str):
            raise InputTypeError(f"label must be a str, got {type(label).__name__}")
        #: What the array is, in words (``"6-CMG cone, skew 54.73 deg"``); "" if not named.
        self.label = label
        g = np.array(real_array(gimbal_axes, "gimbal_axes", "shape (n, 3)"))
        r = np.array(real_array(rotor_axes, "rotor_axes", "shape (n, 3)"))
        if g.ndim != 2 or g.shape[1] != 3 or not 3 <= g.shape[0] <= MAX_CMGS:
            raise ShapeError(f"gimbal_axes must have shape (n, 3) with 3 <= n <= {MAX_CMGS}, got {g.shape}")
        if r.shape != g.shape:
            raise ShapeError(f"rotor_axes must have shape {g.shape} like gimbal_axes, got {r.shape}")
        n = g.shape[0]
        h = np.array(real_array(h0, "h0", "a scalar or shape (n,) N m s"))
        if h.ndim == 0:
            h = np.full(n, float(h))
        if h.shape != (n,):
            raise ShapeError(f"h0 must be a scalar or have shape ({n},), got {h.shape}")
        for name, arr in (("gimbal_axes", g), ("rotor_axes", r), ("h0", h)):
            if not np.all(np.isfinite(arr)):
                raise NonFiniteError(f"{name} must be finite, got {arr.tolist()}")
        if np.any(h <= 0):
            raise GeometryError(f"h0 must be > 0 N m s for every CMG, got {h.tolist()}")
        check_h0(h)
        for name, arr in (("gimbal_axes", g), ("rotor_axes", r)):
            norms = np.linalg.norm(arr, axis=1)
            bad = np.flatnonzero(np.abs(norms - 1.0) > _AXIS_TOL)
            if bad.size:
                raise GeometryError(
                    f"{name}[{bad[0]}] must be a unit vector (|v| = 1 within {_AXIS_TOL}), "
                    f"got |v| = {norms[bad[0]]:.12g}"
                )
        dots = np.einsum("ij,ij->i", g, r)
        bad = np.flatnonzero(np.abs(dots) > _AXIS_TOL)
        if bad.size:
            raise GeometryError(
                f"rotor_axes[{bad[0]}] must be perpendicular to gimbal_axes[{bad[0]}] "
                f"(dot = 0 within {_AXIS_TOL}), got dot = {dots[bad[0]]:.12g}"
            )
        self._g = g
        self._r = r
        self._h0 = h
        t = np.cross(g, r)
        # Scaled columns (3, n): momentum = R cos(theta) + T sin(theta).
        self._R = np.ascontiguousarray((r * h[:, None]).T)
        self._T = np.ascontiguousarray((t * h[:, None]).T)
        for arr in (self._g, self._r, self._h0, self._R, self._T):
            arr.setflags(write=False)
        # Plain-float rows of R and T for the per-step kernels (numpy is slow on 3 x 4 arrays).
        self._float_rows = (tuple(self._R.tolist()), tuple(self._T.tolist()))
        self._h_ref = float(np.max(h))
        self.n = n
        # What with_locked records: the whole array, the locked gimbals (its numbering), their angles,
        # the free gimbals (its numbering) and the locked rotors' constant momentum, N m s.
        self._parent: CMGArray | None = None
        self._locked: tuple[int, ...] = ()
        self._locked_angles = _read_only(np.zeros(0))
        self._free: tuple[int, ...] = tuple(range(n))
        self._offset = _read_only(np.zeros(3))

    def state(self, theta: ArrayLike) -> ArrayState:
        """The kinematics at gimbal angles ``theta`` (rad, shape (n,)): J, J J^T, m, null vector, solves.

        Raises:
            ShapeError: ``theta`` is not of shape (n,).
            NonFiniteError: ``theta`` has NaN or inf.
        """
        return ArrayState(self, as_vector(theta, self.n, "theta", " rad"))

    @property
    def gimbal_axes(self) -> FloatArray:
        """Unit gimbal axes, shape (n, 3) (read-only)."""
        return self._g

    @property
    def rotor_axes(self) -> FloatArray:
        """Unit rotor directions at zero gimbal angle, shape (n, 3) (read-only)."""
        return self._r

    @property
    def torque_axes(self) -> FloatArray:
        """Unit output-torque directions at zero gimbal angle ``g_i x r_i``, shape (n, 3)."""
        return np.cross(self._g, self._r)

    @property
    def R(self) -> FloatArray:
        """Rotor momenta at zero gimbal angle as columns, ``h0_i r_i``, N m s, shape (3, n) (read-only)."""
        return self._R

    @property
    def T(self) -> FloatArray:
        """Torque axes scaled by the rotor momenta as columns, ``h0_i t_i``, N m s, shape (3, n)."""
        return self._T

    @property
    def float_rows(self) -> tuple[tuple[list[float], ...], tuple[list[float], ...]]:
        """The rows of :attr:`R` and :attr:`T` as plain floats, for the per-step kernels."""
        return self._float_rows

    @property
    def h_ref(self) -> float:
        """The largest rotor momentum, N m s: the scale of J (m scales as ``h_ref**3``)."""
        return self._h_ref

    @property
    def h0(self) -> FloatArray:
        """Rotor momentum magnitudes, N m s, shape (n,) (read-only)."""
        return self._h0

    @property
    def parent(self) -> CMGArray | None:
        """The whole array a :meth:`with_locked` array was made from (never itself locked), or None."""
        return self._parent

    @property
    def locked(self) -> tuple[int, ...]:
        """Indices of the locked gimbals in :attr:`parent`'s numbering (0-based, sorted); () if none."""
        return self._locked

    @property
    def locked_angles(self) -> FloatArray:
        """The locked gimbals' fixed angles, rad, in the order of :attr:`locked` (read-only)."""
        return self._locked_angles

    @property
    def free(self) -> tuple[int, ...]:
        """Indices of this array's gimbals in :attr:`parent`'s numbering (``range(n)`` when unlocked)."""
        return self._free

    @property
    def locked_momentum(self) -> FloatArray:
        """The locked rotors' constant momentum ``h_L``, N m s, shape (3,); zero when none is locked."""
        return self._offset

    def __repr__(self) -> str:
        if self._parent is None:
            return f"CMGArray(n={self.n}, h0={self._h0.tolist()})"
        return (
            f"CMGArray(n={self.n}, h0={self._h0.tolist()}, locked={list(self._locked)} "
            f"at {self._locked_angles.tolist()} rad of {self._parent.n})"
        )

    def with_locked(self, indices: Sequence[int], angles: ArrayLike) -> CMGArray:
        r"""A new array in which the gimbals ``indices`` are fixed at ``angles`` (failed gimbals).

        The new array has the free gimbals only (its ``n`` is their number, in their original
        order); a law steers them. Its :meth:`momentum` adds the locked rotors' constant momentum,
        :math:`f_L(\theta_F) = f(\theta)`, and its Jacobian is J without the locked columns. Locking
        a locked array again locks more gimbals of the same :attr:`parent` (``indices`` then number
        this array's free gimbals). Use :meth:`expand` to get the full angle vector back.

        Three free gimbals leave no redundancy (n = 3): the exact laws still steer, and a null-motion
        law that needs n = 4 raises its ``ParameterError``. Fewer than three cannot meet a 3D
        request at all and are refused.

        Args:
            indices: Gimbals to lock, 0-based indices of this array, distinct Python or numpy ints.
            angles: Their fixed angles, rad, one per index (shape (len(indices),)).

        Raises:
            LockedGimbalError: An index that is not an int (a bool, a float), out of ``[0, n)``,
                repeated, or fewer than 3 gimbals left free.
            ShapeError: ``angles`` has not one angle per index (InputTypeError, a ShapeError, if it
                is not real numbers).
            NonFiniteError: An angle is NaN or infinite.
        """
        idx = _lock_indices(indices, self.n)
        ang = as_vector(angles, len(idx), "angles", " rad")
        free_here = [i for i in range(self.n) if i not in idx]
        if len(free_here) < 3:
            raise LockedGimbalError(
                f"locking gimbals {list(idx)} of {self.n} leaves {len(free_here)} free: at least 3 free "
                "gimbals are needed to produce torque in three axes"
            )
        root = self if self._parent is None else self._parent
        locked = dict(zip(self._locked, self._locked_angles.tolist()))
        locked.update({self._free[i]: a for i, a in zip(idx, ang.tolist())})
        order = sorted(locked)
        free = [self._free[i] for i in free_here]
        out = CMGArray(root.gimbal_axes[free], root.rotor_axes[free], root.h0[free], label=root.label)
        if not order:
            return out
        theta_l = np.array([locked[j] for j in order])
        out._parent = root
        out._locked = tuple(order)
        out._locked_angles = _read_only(theta_l)
        out._free = tuple(free)
        out._offset = _read_only(root.R[:, order] @ np.cos(theta_l) + root.T[:, order] @ np.sin(theta_l))
        return out

    def expand(self, theta: ArrayLike) -> FloatArray:
        """The full angle vector of :attr:`parent` (rad): ``theta`` at the free gimbals, the locked angles.

        Args:
            theta: This array's gimbal angles, rad, shape (n,) or (N, n).

        Returns:
            Shape (parent.n,) or (N, parent.n); a copy of ``theta`` for an array with nothing locked.

        Raises:
            ShapeError: ``theta`` is not of shape (n,) or (N, n).
            NonFiniteError: ``theta`` has NaN or inf.
        """
        th = self._angles(theta)
        if self._parent is None:
            return np.array(th, dtype=float)
        full = np.empty((*th.shape[:-1], self._parent.n))
        full[..., list(self._free)] = th
        full[..., list(self._locked)] = self._locked_angles
        return full

    def _angles(self, theta: ArrayLike) -> FloatArray:
        th = real_array(theta, "theta", f"shape ({self.n},) or (N, {self.n}) rad")
        if th.ndim not in (1, 2) or th.shape[-1] != self.n:
            raise ShapeError(f"theta must have shape ({self.n},) or (N, {self.n}) in rad, got {th.shape}")
        if not np.isfinite(th).all():  # (a sum would overflow for finite angles near the float maximum)
            raise NonFiniteError("theta must be finite (no NaN or inf)")
        return th

    def momentum(self, theta: ArrayLike) -> FloatArray:
        """Total array momentum ``h = f(theta)``, N m s (with :attr:`locked_momentum` included).

        Args:
            theta: Gimbal angles, rad, shape (n,) or (N, n).

        Returns:
            Shape (3,), or (N, 3) for a batch.
        """
        th = self._angles(theta)
        return np.cos(th) @ self._R.T + np.sin(th) @ self._T.T + self._offset

    def jacobian(self, theta: ArrayLike) -> FloatArray:
        """Jacobian ``J = df/dtheta``, N m s / rad.

        Args:
            theta: Gimbal angles, rad, shape (n,) or (N, n).

        Returns:
            Shape (3, n), or (N, 3, n) for a batch.
        """
        th = self._angles(theta)
        c = np.cos(th)[..., None, :]
        s = np.sin(th)[..., None, :]
        return self._T * c - self._R * s

    def rotor_momenta(self, theta: ArrayLike) -> FloatArray:
        """Each free CMG's momentum ``h_i(theta_i)`` as a column, N m s: (3, n), or (N, 3, n) for a batch.

        This is also minus the derivative of J's column i with respect to ``theta_i``; the locked
        rotors (:attr:`locked_momentum`) are not among the columns.
        """
        th = self._angles(theta)
        return self._R * np.cos(th)[..., None, :] + self._T * np.sin(th)[..., None, :]

    def momentum_and_jacobian(self, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Both ``f(theta)`` (3,) and ``J(theta)`` (3, n) for one validated angle vector (hot path)."""
        c = np.cos(theta)
        s = np.sin(theta)
        return self._R @ c + self._T @ s + self._offset, self._T * c - self._R * s

    def envelope_radius(self, direction: ArrayLike) -> float:
        """Largest momentum component ``max d . h`` reachable along a unit ``direction`` d, N m s.

        Each CMG contributes at most the length of its rotor circle's projection on the direction,
        ``h0_i * |d - (d . g_i) g_i|``; the sum is the momentum envelope along ``direction``
        (``2 + 2 cos(beta)`` along X for the unit pyramid). A locked array adds ``d . h_L``
        (:attr:`locked_momentum`): its reachable set is the free gimbals' shifted by ``h_L``. Only
        the direction counts: it is normalised by its largest component first, so
        ``[1e300, 1e300, 0]`` is the XY diagonal.

        Raises:
            InputTypeError: ``direction`` is not real numbers.
            ShapeError: ``direction`` is not a finite non-zero vector of shape (3,).
        """
        d = real_array(direction, "direction", "shape (3,)")
        if d.shape != (3,) or not np.all(np.isfinite(d)) or not np.any(d):
            raise ShapeError(f"direction must be a finite non-zero vector of shape (3,), got {d!r}")
        d = unit_vector(d)[0]
        perp = d[None, :] - (self._g @ d)[:, None] * self._g
        return float(np.sum(self._h0 * np.linalg.norm(perp, axis=1)) + d @ self._offset)


def _read_only(arr: FloatArray) -> FloatArray:
    arr.setflags(write=False)
    return arr


def _lock_indices(indices: object, n: int) -> tuple[int, ...]:
    """``indices`` as distinct ints in ``[0, n)``, in the order given, or :class:`LockedGimbalError`."""
    if isinstance(indices, (str, bytes)) or not isinstance(indices, Iterable):
        raise LockedGimbalError(f"indices must be a sequence of gimbal indices in [0, {n}), got {indices!r}")
    out: list[int] = []
    for x in indices:
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Integral):
            raise LockedGimbalError(f"indices must be integer gimbal indices in [0, {n}), got {x!r}")
        i = int(x)
        if not 0 <= i < n:
            raise LockedGimbalError(f"gimbal index {i} is outside [0, {n})")
        if i in out:
            raise LockedGimbalError(f"gimbal index {i} is given twice in {list(indices)}")
        out.append(i)
    return tuple(out)


def check_array(array: object, name: str = "array") -> CMGArray:
    """Return ``array`` or raise :class:`~qpsteer.errors.InputTypeError` if it is not a :class:`CMGArray`."""
    if not isinstance(array, CMGArray):
        raise InputTypeError(
            f"{name} must be a CMGArray (e.g. qpsteer.pyramid()), got {type(array).__name__}"
        )
    return array


def pyramid(beta_deg: float = 54.73, h0: float = 1.0) -> CMGArray:
    """The standard four-CMG pyramid of Bedrossian et al., Fig. 1.

    Gimbal axes ``g1 = (sb, 0, cb)``, ``g2 = (0, sb, cb)``, ``g3 = (-sb, 0, cb)``,
    ``g4 = (0, -sb, cb)`` with ``sb = sin(beta)``, ``cb = cos(beta)``; rotor directions at zero
    gimbal angle ``+y, -x, -y, +x``, so that ``h1 = h0 (-cb sin t1, cos t1, sb sin t1)`` and the
    momentum at zero gimbal angles is zero.

    Args:
        beta_deg: Skew angle of the pyramid faces, degrees, in (0, 90): a Python or numpy real number.
        h0: Rotor momentum of each CMG, N m s, in ``[H0_MIN, H0_MAX]`` = [1e-12, 1e12].

    Raises:
        GeometryError: ``beta_deg`` is not a real number in (0, 90) (a bool or a string included),
            or ``h0`` is not a real number > 0.
        MagnitudeError: ``h0`` is outside ``[H0_MIN, H0_MAX]``.
    """
    beta = real_number(beta_deg, "beta_deg", GeometryError, "deg")
    if not 0 < beta < 90:
        raise GeometryError(f"beta_deg must be a finite angle in (0, 90) degrees, got {beta_deg!r}")
    h = real_number(h0, "h0", GeometryError, " N m s")
    b = math.radians(beta)
    sb, cb = math.sin(b), math.cos(b)
    gimbal = [(sb, 0.0, cb), (0.0, sb, cb), (-sb, 0.0, cb), (0.0, -sb, cb)]
    rotor = [(0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (1.0, 0.0, 0.0)]
    return CMGArray(gimbal, rotor, h, label=f"{beta:g} deg pyramid")


def locked_meta(array: CMGArray) -> dict[str, Any]:
    """``Trajectory.meta`` entries of an array with failed gimbals (:meth:`CMGArray.with_locked`).

    ``locked`` (0-based indices in the whole array), ``locked_angles`` (rad) and ``free`` (the
    whole array's indices of the trajectory's gimbal columns); nothing for an ordinary array.
    """
    if not array.locked:
        return {}
    return {
        "locked": list(array.locked),
        "locked_angles": [float(a) for a in array.locked_angles],
        "free": list(array.free),
    }


def locked_note(meta: dict[str, Any]) -> str:
    """``"CMG 4 locked at 0.3 rad"`` (1-based CMG numbers, as in the figures), or "" without locks."""
    locked = meta.get("locked") or []
    if not locked:
        return ""
    parts = [f"CMG {i + 1} locked at {a:.3g} rad" for i, a in zip(locked, meta.get("locked_angles", []))]
    free = ", ".join(str(i + 1) for i in meta.get("free", []))
    return f"{'; '.join(parts)} (failed); steering CMGs {free}"


def cmg_numbers(meta: dict[str, Any], n: int) -> list[int]:
    """The physical CMG numbers (1-based) of a run's n gimbal columns (``meta["free"]`` + 1 when failed)."""
    free = meta.get("free") or []
    return [int(i) + 1 for i in free] if len(free) == n else list(range(1, n + 1))


def describe_array(array: CMGArray) -> str:
    """The array in words: its label (or its size), the rotor momentum and the CMGs that steer.

    ``"6-CMG cone, skew 54.73 deg, h0 = 10 N m s"``; a failed array names the whole array (its
    :func:`failure_note` says which CMG failed).
    """
    whole = array.parent or array
    text = whole.label or f"{whole.n}-CMG array"
    h0 = whole.h0
    unit = f"{float(h0[0]):g} N m s" if np.all(h0 == h0[0]) else f"{np.round(h0, 6).tolist()} N m s"
    return f"{text}, h0 = {unit}"


def failure_note(array: CMGArray) -> str:
    """The failed gimbals in words (``"CMG 6 locked at 0 rad (failed); steering CMGs 1, 2, 3, 4, 5"``)."""
    return locked_note(locked_meta(array))
