r"""qpsteer's steering laws inside Basilisk (AVSLab): a drop-in for ``vscmgVelocitySteering``.

Basilisk (``pip install bsk``; the ``basilisk`` extra) models a spacecraft with variable-speed CMGs
(``vscmgStateEffector``); its only CMG steering module, ``vscmgVelocitySteering``, is a gimbal-only
Moore-Penrose inverse. :class:`CMGSteering` is a Basilisk module that runs any qpsteer law instead,
and :func:`run_problem` flies a qpsteer attitude problem file with Basilisk as the truth model.
``import qpsteer`` never imports Basilisk; ``import qpsteer.basilisk`` does, and without it raises
:class:`~qpsteer.errors.OptionalDependencyError` (an ImportError) naming the extra.

**Conventions** (one to one, held by tests to 1e-12): qpsteer's CMG i is Basilisk's VSCMG with

- ``ggHat_B = g_i`` (gimbal axis), ``gsHat0_B = r_i`` (spin axis at zero angle),
  ``gtHat0_B = g_i x r_i`` (the torque axis), ``gamma = theta_i``;
- ``IW1 * Omega = h0_i``: the wheel's spin momentum relative to its gimbal is the rotor momentum;
- Basilisk's ``sigma_BN`` is the MRP of qpsteer's attitude quaternion (body to inertial,
  :func:`mrp_to_quaternion`).

Basilisk's ``CmdTorqueBodyMsgPayload.torqueRequestBody`` is qpsteer's internal moment tau (the
moment the array puts on the body). qpsteer's loop asks the law for :math:`\dot h = -\tau - \omega
\times h`; Basilisk's chain cancels :math:`\omega \times h` nowhere. :class:`CMGSteering` makes the
choice visible: ``gyroscopic="cancel"`` (default, qpsteer's request) or ``"none"`` (Basilisk's).

Modules: :mod:`qpsteer.basilisk.config` (configurations, hub inertia, the servo's configuration
message, MRPs), :mod:`qpsteer.basilisk.steering` (:class:`CMGSteering`), :mod:`qpsteer.basilisk.run`
(:func:`run_problem`), :mod:`qpsteer.basilisk.chain` (:func:`fly_chain`: a steering module in
Basilisk's own message chain), :mod:`qpsteer.basilisk.velocity` (Basilisk's own module behind the
same interface) and :mod:`qpsteer.basilisk.native` (the law's generated C as a C++ module, built
with ``bsk-sdk``: the ``basilisk-native`` extra).
"""

from __future__ import annotations

from qpsteer.errors import OptionalDependencyError

try:
    import Basilisk.architecture.messaging  # noqa: F401 - the check; the modules import what they use
except ImportError as _exc:  # pragma: no cover - the Basilisk environment has it, the main one not
    raise OptionalDependencyError(
        f'qpsteer.basilisk needs Basilisk: pip install "qpsteer[basilisk]" (Basilisk, about 75 MB) ({_exc})'
    ) from _exc

from qpsteer.basilisk.chain import fly_chain
from qpsteer.basilisk.config import (
    MAX_VSCMG,
    add_vscmgs,
    array_config_message,
    array_from_vscmgs,
    cmg_inertia,
    hub_inertia,
    mrp_to_quaternion,
    quaternion_to_mrp,
    vscmg_configs,
)
from qpsteer.basilisk.run import MATCHED_TURN, ROTORS, BasiliskLoop, check_hub, rotor_model, run_problem
from qpsteer.basilisk.steering import GYROSCOPIC, HISTORY, ON_ERROR, CMGSteering
from qpsteer.basilisk.velocity import VELOCITY_STEERING, VelocitySteering

__all__ = [
    "GYROSCOPIC",
    "HISTORY",
    "MATCHED_TURN",
    "MAX_VSCMG",
    "ON_ERROR",
    "ROTORS",
    "VELOCITY_STEERING",
    "BasiliskLoop",
    "CMGSteering",
    "VelocitySteering",
    "add_vscmgs",
    "array_config_message",
    "array_from_vscmgs",
    "check_hub",
    "cmg_inertia",
    "fly_chain",
    "hub_inertia",
    "mrp_to_quaternion",
    "quaternion_to_mrp",
    "rotor_model",
    "run_problem",
    "vscmg_configs",
]
