"""Closed-loop attitude control: a spacecraft, its CMG array, gimbal servos and an attitude controller.

A steering law flies inside an attitude loop: the controller asks for an internal moment, the law
turns it into gimbal-rate commands, the servos follow them, the array's momentum exchange and
gyroscopic coupling move the body (:class:`Spacecraft`), and the controller sees the result
(:func:`simulate_attitude` -> :class:`AttitudeTrajectory`; many runs in lockstep:
:func:`simulate_attitude_batch`). Conventions: quaternions scalar first,
body to inertial (:mod:`qpsteer.attitude.quaternion`); every vector in the body frame unless said
otherwise; SI units (rad, rad/s, N m, N m s, kg m^2, s).
"""

from qpsteer.attitude import quaternion
from qpsteer.attitude.batch import simulate_attitude_batch
from qpsteer.attitude.controllers import Controller, MomentReference, QuaternionPD
from qpsteer.attitude.eigenaxis import EigenaxisSlew
from qpsteer.attitude.plant import ADAPTIVE_METHODS
from qpsteer.attitude.servo import ComputedTorqueServo, GimbalServo, IdealServo, Servo
from qpsteer.attitude.simulate import METHODS, simulate_attitude
from qpsteer.attitude.spacecraft import CMGInertia, Spacecraft
from qpsteer.attitude.trajectory import AttitudeTrajectory

__all__ = [
    "ADAPTIVE_METHODS", "METHODS", "AttitudeTrajectory", "CMGInertia", "ComputedTorqueServo", "Controller",
    "EigenaxisSlew", "GimbalServo", "IdealServo", "MomentReference", "QuaternionPD", "Servo", "Spacecraft",
    "quaternion", "simulate_attitude", "simulate_attitude_batch",
]  # fmt: skip
