"""Basilisk's VSCMG configurations from a qpsteer array, and back; attitude in MRPs and quaternions.

The conventions (:mod:`qpsteer.basilisk`): qpsteer's CMG i is Basilisk's VSCMG with ``ggHat_B =
g_i``, ``gsHat0_B = r_i``, ``gtHat0_B = g_i x r_i``, ``gamma = theta_i`` and ``IW1 * Omega = h0_i``.
The inertias are qpsteer's :class:`~qpsteer.attitude.CMGInertia` under Basilisk's names: ``IW1`` =
``wheel_spin``, ``IW2 = IW3`` = ``wheel_transverse``, ``IG1, IG2, IG3`` = ``gimbal_spin``,
``gimbal_transverse``, ``gimbal_axis``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from qpsteer._validate import FloatArray, as_vector, positive_number
from qpsteer.attitude.quaternion import as_quaternion
from qpsteer.attitude.spacecraft import CMGInertia, Spacecraft
from qpsteer.errors import InputTypeError, ParameterError
from qpsteer.model.array import CMGArray, check_array

from Basilisk.architecture import messaging  # isort: skip - after qpsteer's, as the package imports it

__all__ = [
    "MAX_VSCMG",
    "add_vscmgs",
    "array_config_message",
    "array_from_vscmgs",
    "cmg_inertia",
    "hub_inertia",
    "mrp_to_quaternion",
    "quaternion_to_mrp",
    "vscmg_configs",
]

#: Basilisk's message arrays hold this many VSCMGs (``MAX_EFF_CNT``).
MAX_VSCMG = 36


def whole_array(array: CMGArray) -> CMGArray:
    """The array with every gimbal: a ``with_locked`` array's parent, else the array."""
    array = check_array(array)
    return array.parent if array.parent is not None else array


def whole_angles(array: CMGArray, theta0: Any) -> FloatArray:
    """Every gimbal's angle, rad: ``theta0`` of the whole array, or of a locked array's free gimbals.

    A ``with_locked`` array's ``theta0`` may have one angle per free gimbal (its locked ones at their
    angles, :meth:`~qpsteer.CMGArray.expand`) or one per gimbal of its parent; None is zero.
    """
    array = check_array(array)
    whole = whole_array(array)
    if theta0 is None:
        return array.expand(np.zeros(array.n)) if array.parent is not None else np.zeros(whole.n)
    if array.parent is not None and np.size(theta0) == array.n:
        return array.expand(as_vector(theta0, array.n, "theta0", " rad"))
    return as_vector(theta0, whole.n, "theta0", " rad")


def cmg_inertia(rotor_inertia: Any = 0.02, gimbal_inertia: Any = 0.0) -> CMGInertia:
    """The :class:`~qpsteer.attitude.CMGInertia` that ``rotor_inertia`` and ``gimbal_inertia`` describe.

    Args:
        rotor_inertia: The wheel's spin inertia IW1, kg m^2, > 0 (its transverse inertia IW2 = IW3
            is half of it, a thin disc); or a :class:`CMGInertia` (then ``gimbal_inertia`` must be 0).
        gimbal_inertia: The gimbal frame's inertias IG1 = IG2 = IG3, kg m^2, >= 0.

    Raises:
        ParameterError: An inertia out of range, or a CMGInertia with a ``gimbal_inertia`` besides.
    """
    if isinstance(rotor_inertia, CMGInertia):
        if gimbal_inertia not in (0, 0.0, None):
            raise ParameterError("a CMGInertia has its gimbal inertias: pass gimbal_inertia=0")
        return rotor_inertia
    iw1 = positive_number(rotor_inertia, "rotor_inertia", "kg m^2")
    ig = positive_number(gimbal_inertia, "gimbal_inertia", "kg m^2", allow_zero=True)
    return CMGInertia(ig, ig, ig, iw1, 0.5 * iw1)


def _column(v: Any) -> list[list[float]]:
    return [[float(x)] for x in v]


def vscmg_configs(
    array: CMGArray,
    theta0: Any = None,
    rotor_inertia: Any = 0.02,
    gimbal_inertia: Any = 0.0,
) -> list[Any]:
    """One ``VSCMGConfigMsgPayload`` per CMG of ``array`` (the conventions of the module docstring).

    Args:
        array: The CMG array (every gimbal; a ``with_locked`` array is described by its parent).
        theta0: Initial gimbal angles, rad, (n,); for a locked array its free gimbals' or every
            gimbal's (:func:`whole_angles`); default zero (a locked array's locked angles).
        rotor_inertia: The wheel's spin inertia IW1, kg m^2, > 0 (IW2 = IW3 = IW1 / 2), or a
            :class:`~qpsteer.attitude.CMGInertia` with every inertia (:func:`cmg_inertia`). The wheel
            speed is ``h0 / IW1``; Basilisk cannot model a massless rotor: with a 1 ms step keep
            ``Omega dt`` to a few rad.
        gimbal_inertia: The gimbal frame's inertias IG1 = IG2 = IG3, kg m^2, >= 0.

    Raises:
        ParameterError, ShapeError: A bad inertia or ``theta0``; more than :data:`MAX_VSCMG` CMGs.
    """
    whole = whole_array(array)
    if whole.n > MAX_VSCMG:
        raise ParameterError(f"Basilisk's messages hold at most {MAX_VSCMG} VSCMGs, the array has {whole.n}")
    theta = whole_angles(array, theta0)
    inertia = cmg_inertia(rotor_inertia, gimbal_inertia)
    inertia.per_cmg(whole.n)  # first: a per-CMG value of the wrong length is a ShapeError, not numpy's
    each = {
        name: np.broadcast_to(np.asarray(v, dtype=float), (whole.n,)) for name, v in inertia.params().items()
    }
    torque = whole.torque_axes
    configs = []
    for i in range(whole.n):
        c = messaging.VSCMGConfigMsgPayload()
        c.ggHat_B = _column(whole.gimbal_axes[i])
        c.gsHat0_B = _column(whole.rotor_axes[i])
        c.gtHat0_B = _column(torque[i])
        c.gamma = float(theta[i])
        c.IW1 = float(each["wheel_spin"][i])
        c.IW2 = c.IW3 = float(each["wheel_transverse"][i])
        c.IG1 = float(each["gimbal_spin"][i])
        c.IG2 = float(each["gimbal_transverse"][i])
        c.IG3 = float(each["gimbal_axis"][i])
        c.Omega = float(whole.h0[i]) / c.IW1
        configs.append(c)
    return configs


def add_vscmgs(
    effector: Any,
    array: CMGArray,
    theta0: Any = None,
    rotor_inertia: Any = 0.02,
    gimbal_inertia: Any = 0.0,
) -> list[Any]:
    """Add ``array``'s CMGs to a ``vscmgStateEffector.VSCMGStateEffector``; returns their configurations.

    The arguments as for :func:`vscmg_configs`.

    Raises:
        InputTypeError: ``effector`` has no ``AddVSCMG``; and as :func:`vscmg_configs`.
    """
    if not callable(getattr(effector, "AddVSCMG", None)):
        raise InputTypeError(f"effector must be a VSCMGStateEffector, got {type(effector).__name__}")
    configs = vscmg_configs(array, theta0, rotor_inertia, gimbal_inertia)
    for config in configs:
        effector.AddVSCMG(config)
    return configs


def hub_inertia(
    array: CMGArray,
    J_B: Any,
    theta0: Any = None,
    rotor_inertia: Any = 0.02,
    gimbal_inertia: Any = 0.0,
) -> FloatArray:
    """The hub inertia that makes Basilisk's spacecraft weigh ``J_B`` with the CMGs at ``theta0``, kg m^2.

    Basilisk adds each VSCMG's wheel and gimbal inertias to the hub's; qpsteer's rigid model has one
    body inertia ``J_B`` with them in it. The hub is ``J_B`` less the CMGs' inertias at ``theta0``
    (:meth:`~qpsteer.attitude.Spacecraft.total_inertia`), (3, 3). As the gimbals turn, the total
    changes by the wheels' unequal spin and transverse inertias.

    Raises:
        ParameterError: The CMGs weigh more than ``J_B`` (the hub would not be positive definite);
            and as :func:`vscmg_configs` and :class:`~qpsteer.attitude.Spacecraft`.
    """
    whole = whole_array(array)
    theta = whole_angles(array, theta0)
    body = Spacecraft(J_B, whole, cmg_inertia(rotor_inertia, gimbal_inertia))
    hub = 2.0 * body.inertia - body.total_inertia(theta)
    eig = np.linalg.eigvalsh(hub)
    if eig[0] <= 1e-9 * float(np.max(np.abs(body.inertia))):
        raise ParameterError(
            f"the CMGs' inertias exceed J_B: the hub's would have eigenvalues {eig.tolist()} kg m^2"
        )
    return hub


def array_config_message(
    array: CMGArray,
    theta0: Any = None,
    rotor_inertia: Any = 0.02,
    gimbal_inertia: Any = 0.0,
    theta_dot0: Any = None,
) -> Any:
    """The ``VSCMGArrayConfigMsgPayload`` Basilisk's ``vscmgGimbalRateServo`` reads (``vsmcgParamsInMsg``).

    What ``fswSetupVSCMGs`` would build, without its module-global lists: per CMG the axes at zero
    angle, ``IwsList`` (IW1), ``JsList``, ``JtList``, ``JgList`` (the gimbal frame plus the wheel
    about the spin, transverse and gimbal axes), ``Omega0List``, ``gamma0List``, ``gammaDot0List``.
    The arguments as for :func:`vscmg_configs`; ``theta_dot0`` the initial gimbal rates, rad/s.
    """
    whole = whole_array(array)
    configs = vscmg_configs(array, theta0, rotor_inertia, gimbal_inertia)
    rates = (
        np.zeros(whole.n) if theta_dot0 is None else as_vector(theta_dot0, whole.n, "theta_dot0", " rad/s")
    )
    per = cmg_inertia(rotor_inertia, gimbal_inertia).per_cmg(whole.n)
    message = messaging.VSCMGArrayConfigMsgPayload()
    message.numVSCMG = whole.n

    def padded(values: Any, size: int) -> list[float]:
        items = [float(v) for v in values]
        return items + [0.0] * (size - len(items))

    axes = 3 * MAX_VSCMG
    message.Gs0Matrix_B = padded(whole.rotor_axes.ravel(), axes)
    message.Gt0Matrix_B = padded(whole.torque_axes.ravel(), axes)
    message.GgMatrix_B = padded(whole.gimbal_axes.ravel(), axes)
    message.IwsList = padded([c.IW1 for c in configs], MAX_VSCMG)
    message.JsList = padded(per["spin"], MAX_VSCMG)
    message.JtList = padded(per["transverse"], MAX_VSCMG)
    message.JgList = padded(per["gimbal"], MAX_VSCMG)
    message.Omega0List = padded([c.Omega for c in configs], MAX_VSCMG)
    message.gamma0List = padded([c.gamma for c in configs], MAX_VSCMG)
    message.gammaDot0List = padded(rates, MAX_VSCMG)
    return message


def array_from_vscmgs(configs: Sequence[Any]) -> CMGArray:
    """The CMG array the VSCMG ``configs`` describe (gimbal and spin axes, ``h0 = IW1 * Omega``).

    ``configs``: ``VSCMGConfigMsgPayload`` objects, or a ``VSCMGStateEffector`` (its ``VSCMGData``).

    Raises:
        ParameterError: No configuration, a configuration whose axes are not unit and orthogonal
            (to 1e-9), or a wheel at rest.
    """
    data = getattr(configs, "VSCMGData", configs)
    items = [data[i] for i in range(len(data))]
    if not items:
        raise ParameterError("no VSCMG configuration: add VSCMGs to the effector first")
    g = np.array([np.ravel(c.ggHat_B) for c in items], dtype=float)
    r = np.array([np.ravel(c.gsHat0_B) for c in items], dtype=float)
    h0 = np.array([float(c.IW1) * float(c.Omega) for c in items])
    if np.any(np.abs(np.linalg.norm(g, axis=1) - 1.0) > 1e-9) or np.any(np.abs(np.sum(g * r, axis=1)) > 1e-9):
        raise ParameterError("every VSCMG needs unit, orthogonal ggHat_B and gsHat0_B")
    if np.any(h0 <= 0.0):
        raise ParameterError(f"every VSCMG needs a spinning wheel (IW1 * Omega > 0), got {h0.tolist()}")
    return CMGArray(g, r, h0)


def mrp_to_quaternion(sigma: Any, previous: Any = None) -> FloatArray:
    """The attitude quaternion (4,), scalar first, body to inertial, of Basilisk's MRP ``sigma_BN``.

    ``q = ((1 - |s|^2), 2 s) / (1 + |s|^2)``. Basilisk switches to the shadow set at ``|s| > 1``,
    which flips the quaternion's sign; with ``previous`` (the last quaternion) the sign is chosen
    so that ``q . previous >= 0`` (a continuous history).

    Raises:
        ShapeError, NonFiniteError: ``sigma`` is not three finite numbers.
    """
    s = as_vector(sigma, 3, "sigma")
    s2 = float(s @ s)
    q = np.concatenate([[1.0 - s2], 2.0 * s]) / (1.0 + s2)
    if previous is not None and float(q @ np.asarray(previous, dtype=float)) < 0.0:
        q = -q
    return q


def quaternion_to_mrp(q: Any) -> FloatArray:
    """Basilisk's MRP ``sigma_BN`` (3,), ``|sigma| <= 1``, of the quaternion ``q`` (scalar first).

    ``sigma = q_v / (1 + q_0)`` of the sign of ``q`` with ``q_0 >= 0`` (the short rotation).

    Raises:
        ParameterError, ShapeError: ``q`` is not a unit quaternion
            (:func:`~qpsteer.attitude.quaternion.as_quaternion`).
    """
    q = as_quaternion(q, "q")
    if q[0] < 0.0:
        q = -q
    return q[1:] / (1.0 + q[0])
