r"""Builders for the SGCMG arrays people fly: pyramids and cones, roof (multiple-type) and box arrays.

Every builder returns a :class:`~qpsteer.CMGArray`; the gimbal axis leans :math:`\beta` (the skew
angle) from +Z, as in the pyramid of Bedrossian et al., Fig. 1. With the azimuth :math:`\phi` of a
gimbal axis,

.. math:: g = (\sin\beta \cos\phi, \ \sin\beta \sin\phi, \ \cos\beta), \qquad
    r = (-\sin\phi, \ \cos\phi, \ 0), \qquad
    t = g \times r = (-\cos\beta \cos\phi, \ -\cos\beta \sin\phi, \ \sin\beta),

so the rotor at zero gimbal angle is horizontal and the torque axis :math:`t` leans :math:`\beta`
from the horizontal.

- :func:`cone`: n gimbal axes equally spaced in azimuth, :math:`\phi_i = 2\pi i / n`
  (i = 0 .. n-1). n = 4 is :func:`~qpsteer.pyramid` exactly; n = 6 the six-CMG pyramid. At zero
  gimbal angles :math:`J J^T = \mathrm{diag}(n c^2/2, \ n c^2/2, \ n s^2)` for n >= 3, so
  :math:`m = (n \cos^2\beta / 2) \sqrt{n} \sin\beta`.
- :func:`roof`: the roof (multiple-type) array (Kurokawa, "Survey of Theory and Steering Laws of
  Single-Gimbal Control Moment Gyros", J. Guid. Control Dyn. 30(5), 2007, and his report "A
  Geometric Study of Single Gimbal Control Moment Gyros", Mech. Eng. Lab. Report 175, 1998: arrays
  whose gimbal axes fall in a few groups of parallel axes): ``pairs`` groups of two CMGs with
  the same gimbal axis, the two rotors opposite at zero angle (a scissored pair, zero momentum).
  Group k has azimuth :math:`\phi_k = -\pi/2 + 2\pi k / p`: for two pairs the gimbal axes are
  :math:`(0, \mp\sin\beta, \cos\beta)`, each pair's momentum lies in a roof face through the ridge
  axis X. For two pairs J has rank 2 at zero angles (every torque axis is :math:`\pm t_0` or
  :math:`\pm t_1`); for three pairs rank 3.
- :func:`box`: the four-CMG pyramid with skew 90 deg: gimbal axes :math:`\pm X, \pm Y`, two pairs of
  parallel gimbal axes in orthogonal directions; every torque axis at zero angles is +Z (rank 1).
- :func:`custom`: any array from its axes (:class:`~qpsteer.CMGArray` itself).

Azimuths on the quarter turns (0, 90, 180, 270 deg) use exact cosines and sines, so no 6e-17
residue enters an axis that should be zero.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable

from numpy.typing import ArrayLike

from qpsteer._validate import real_number
from qpsteer.errors import GeometryError
from qpsteer.model.array import MAX_CMGS, CMGArray, pyramid

__all__ = ["box", "cone", "custom", "pyramid", "roof"]

#: The roof skew angle (deg) that makes the gimbal directions mutually orthogonal, by number of pairs.
ORTHOGONAL_ROOF_DEG = {2: 45.0, 3: math.degrees(math.acos(1.0 / math.sqrt(3.0)))}


def _cos_sin(turns: float) -> tuple[float, float]:
    """``(cos, sin)`` of ``2 pi turns``, exact on the quarter turns."""
    quarters = 4.0 * turns
    if quarters == round(quarters):
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[round(quarters) % 4]
    a = 2.0 * math.pi * turns
    return math.cos(a), math.sin(a)


def _skew(beta_deg: object, upper_inclusive: bool) -> tuple[float, float]:
    beta = real_number(beta_deg, "beta_deg", GeometryError, "deg")
    upper = "90]" if upper_inclusive else "90)"
    if not (0 < beta < 90 or (upper_inclusive and beta == 90)):
        raise GeometryError(f"beta_deg must be a finite angle in (0, {upper} degrees, got {beta_deg!r}")
    if beta == 90:
        return 1.0, 0.0
    b = math.radians(beta)
    return math.sin(b), math.cos(b)


def _axes(sb: float, cb: float, turns: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    c, s = _cos_sin(turns)
    return (sb * c, sb * s, cb), (-s, c, 0.0)


def _count(value: object, name: str, allowed: str, ok: Callable[[int], bool]) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not ok(int(value)):
        raise GeometryError(f"{name} must be an int {allowed}, got {value!r}")
    return int(value)


def cone(n: int, beta_deg: float = 54.73, h0: ArrayLike = 1.0) -> CMGArray:
    r"""The n-CMG cone: gimbal axes equally spaced in azimuth, each ``beta_deg`` from +Z.

    CMG i (0-based) has azimuth :math:`\phi_i = 2\pi i / n`,
    :math:`g_i = (\sin\beta\cos\phi_i, \sin\beta\sin\phi_i, \cos\beta)` and rotor
    :math:`r_i = (-\sin\phi_i, \cos\phi_i, 0)` at zero angle, so the momentum at zero angles is zero.
    ``cone(4, beta, h0)`` equals :func:`~qpsteer.pyramid` ``(beta, h0)``; ``cone(6)`` is the six-CMG
    pyramid. At zero angles :math:`m = (n\cos^2\beta/2)\sqrt{n}\sin\beta` (N^3 m^3 s^3 for unit h0).

    Args:
        n: Number of CMGs, an int in 3..1000.
        beta_deg: Skew angle, degrees, in (0, 90] (at 90 the gimbal axes are horizontal).
        h0: Rotor momentum, N m s: a scalar or one per CMG, shape (n,).

    Raises:
        GeometryError: ``n`` is not an int in 3..:data:`~qpsteer.model.array.MAX_CMGS` (1000), or
            ``beta_deg`` is not a real number in (0, 90].
        ShapeError, MagnitudeError: ``h0`` as for :class:`~qpsteer.CMGArray`.
    """
    count = _count(n, "n", f"in 3..{MAX_CMGS}", lambda k: 3 <= k <= MAX_CMGS)
    sb, cb = _skew(beta_deg, upper_inclusive=True)
    gimbal, rotor = zip(*(_axes(sb, cb, i / count) for i in range(count)))
    beta = math.degrees(math.atan2(sb, cb))
    label = "box array" if count == 4 and sb == 1.0 else f"{count}-CMG cone, skew {round(beta, 4):g} deg"
    return CMGArray(gimbal, rotor, h0, label=label)


def roof(pairs: int = 2, beta_deg: float | None = None, h0: ArrayLike = 1.0) -> CMGArray:
    r"""The roof (multiple-type) array: ``pairs`` scissored pairs, each pair on one gimbal axis.

    Pair k (k = 0 .. pairs-1) is CMGs 2k and 2k + 1, with the gimbal axis at azimuth
    :math:`\phi_k = -\pi/2 + 2\pi k / p` and skew :math:`\beta`,
    :math:`g_k = (\sin\beta\cos\phi_k, \sin\beta\sin\phi_k, \cos\beta)`; the rotors at zero angle are
    :math:`+r_k` and :math:`-r_k`, :math:`r_k = (-\sin\phi_k, \cos\phi_k, 0)`. Two pairs: gimbal axes
    :math:`(0, \mp\sin\beta, \cos\beta)`, rotors :math:`\pm X` (the ridge); the envelope is
    ``4 h0`` along X, ``4 h0 cos(beta)`` along Y and ``4 h0 sin(beta)`` along Z. Kurokawa
    (J. Guid. Control Dyn. 30(5), 2007) calls arrays of groups of parallel gimbal axes
    "multiple-type", the two-group one "roof type".

    Zero gimbal angles are a zero-momentum state; with two pairs it is singular (rank J = 2): start
    from ``theta = (pi/4, 3 pi/4) per pair`` (each pair's momentum ``+-sqrt(2) h0`` along its rotor,
    the two pairs cancelling), where ``m = sqrt(2) sin(2 beta) h0^3``.

    Args:
        pairs: Number of pairs, 2 or 3.
        beta_deg: Skew of each gimbal axis from +Z, degrees, in (0, 90); default
            :data:`ORTHOGONAL_ROOF_DEG` (45 for two pairs, 54.7356 for three): orthogonal gimbal axes.
        h0: Rotor momentum, N m s: a scalar or one per CMG, shape (2 pairs,).

    Raises:
        GeometryError: ``pairs`` is not 2 or 3, or ``beta_deg`` is not a real number in (0, 90).
        ShapeError, MagnitudeError: ``h0`` as for :class:`~qpsteer.CMGArray`.
    """
    p = _count(pairs, "pairs", "2 or 3", lambda k: k in (2, 3))
    sb, cb = _skew(ORTHOGONAL_ROOF_DEG[p] if beta_deg is None else beta_deg, upper_inclusive=False)
    gimbal: list[tuple[float, ...]] = []
    rotor: list[tuple[float, ...]] = []
    for k in range(p):
        g, r = _axes(sb, cb, -0.25 + k / p)
        gimbal += [g, g]
        rotor += [r, tuple(-x for x in r)]
    beta = math.degrees(math.atan2(sb, cb))
    return CMGArray(gimbal, rotor, h0, label=f"{2 * p}-CMG roof ({p} pairs), skew {round(beta, 4):g} deg")


def box(h0: ArrayLike = 1.0) -> CMGArray:
    """The box array: the four-CMG pyramid with skew 90 deg (gimbal axes +X, +Y, -X, -Y).

    Rotors at zero angle ``+Y, -X, -Y, +X`` as in :func:`~qpsteer.pyramid`; every torque axis is then
    +Z, so zero gimbal angles are singular (rank J = 1). ``theta = (pi/4, -pi/4, pi/4, -pi/4)`` is a
    zero-momentum state with ``J J^T = diag(1, 1, 2) h0^2`` (``m = sqrt(2) h0^3``). The envelope is
    ``2 h0`` along X and Y and ``4 h0`` along Z.

    Args:
        h0: Rotor momentum, N m s: a scalar or one per CMG, shape (4,).
    """
    return cone(4, 90.0, h0)


def custom(gimbal_axes: ArrayLike, rotor_axes: ArrayLike, h0: ArrayLike = 1.0) -> CMGArray:
    """Any array from its axes: ``CMGArray(gimbal_axes, rotor_axes, h0)`` (see :class:`~qpsteer.CMGArray`).

    Raises:
        ShapeError, InputTypeError, NonFiniteError, MagnitudeError: As :class:`~qpsteer.CMGArray`.
    """
    array = CMGArray(gimbal_axes, rotor_axes, h0)  # checked before it is named by its size
    array.label = f"custom {array.n}-CMG array"
    return array
