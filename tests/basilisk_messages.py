"""Hand-written Basilisk messages for one steering-module step (tests/test_basilisk*.py; needs Basilisk)."""

from __future__ import annotations

from Basilisk.architecture import messaging


def subscribe_messages(module, tau, omega, angles):
    """Write tau, the gimbal angles and omega as messages and subscribe ``module``'s inputs to them.

    Returns the messages: they must outlive the step.
    """
    t = messaging.CmdTorqueBodyMsgPayload()
    t.torqueRequestBody = list(tau)
    s = messaging.VSCMGSpeedMsgPayload()
    g = list(s.gimbalAngles)
    g[: len(angles)] = list(angles)
    s.gimbalAngles = g
    n = messaging.NavAttMsgPayload()
    n.omega_BN_B = list(omega)
    keep = [
        messaging.CmdTorqueBodyMsg().write(t),
        messaging.VSCMGSpeedMsg().write(s),
        messaging.NavAttMsg().write(n),
    ]
    module.vehControlInMsg.subscribeTo(keep[0])
    module.speedsInMsg.subscribeTo(keep[1])
    module.attNavInMsg.subscribeTo(keep[2])
    return keep
