"""Omni-wheel kinematics, wheel motors, odometry and pose controllers."""

from .controllers import Controller, HolonomicController, PaperController, make_controller
from .kinematics import body_twist, saturate_twist, wheel_matrix, wheel_speeds
from .motors import Drive, advance
from .odometry import Odometry, dead_reckon

__all__ = [
    "wheel_speeds",
    "body_twist",
    "saturate_twist",
    "wheel_matrix",
    "Drive",
    "advance",
    "Odometry",
    "dead_reckon",
    "Controller",
    "PaperController",
    "HolonomicController",
    "make_controller",
]
