"""Omni-wheel kinematics, wheel motors, odometry and pose controllers.

``Drive``, ``advance``, ``Odometry`` and ``dead_reckon`` come from the compiled modules
:mod:`omniloc.control.motors` and :mod:`omniloc.control.odometry`, imported on first use: a
command checks its controller (:mod:`omniloc.control.controllers`) before anything compiles,
and importing a compiled module imports numba (about a third of a second).
"""

from .. import _import_on_use
from .controllers import Controller, HolonomicController, PaperController, make_controller
from .kinematics import body_twist, saturate_twist, wheel_matrix, wheel_speeds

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

_ON_USE = {"Drive": "motors", "advance": "motors", "Odometry": "odometry", "dead_reckon": "odometry"}


def __getattr__(name):
    return _import_on_use(__name__, globals(), _ON_USE, name)


def __dir__():
    return sorted(set(globals()) | set(__all__))
