"""Pose controllers that drive the robot to a target from its estimated pose.

Both return a body twist (vx, vy, omega) [m/s, m/s, rad/s], already scaled so
that no wheel exceeds ``robot.max_wheel_speed`` (direction kept), and expose
the current ``stage`` so a caller can mark where each stage ends.

``paper`` (the paper's section 5, eqs. 14-15), three stages:

1. ``rotate``: turn in place to face the target, ``omega = k_theta * (theta_d - theta)``
   with ``theta_d = atan2(y_t - y, x_t - x)``; ends when within ``face_tol_deg``.
2. ``drive``: ``vx = k_rho * rho * cos(alpha)``, ``vy = 0``, where ``alpha`` is the
   target's bearing in the robot frame. **omniloc:** the heading keeps being
   corrected, ``omega = k_theta * alpha``, while ``rho > lock_m``, so a small
   heading error left by stage 1 does not become a lateral miss; closer in,
   ``alpha`` is dominated by noise and only ``rho * cos(alpha)`` (the distance
   along the heading) is driven to zero. Ends when that is below ``drive_tol_m``.
3. ``turn``: turn in place to the target heading with the law of stage 1;
   ends when within ``turn_tol_deg``.

Then ``hold`` (zero twist). If the estimate later drifts more than
``replan_m`` from the target it starts over at stage 1, or at stage 3 when
only the heading is off by more than ``2 * turn_tol_deg``.

``holonomic``: translate and rotate at once, ``v_world = k_pos * (p_t - p)``,
``omega = k_theta * (theta_t - theta)``, the whole twist scaled into the wheel
limits; ``hold`` once inside a small dead band (left again only beyond
``release`` times it), ``move`` otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.se2 import wrap_angle
from ..world.model import RobotParams
from .kinematics import wheel_matrix
from ..errors import InputError

__all__ = ["PaperGains", "HolonomicGains", "Controller", "PaperController", "HolonomicController",
           "make_controller", "CONTROLLERS"]

CONTROLLERS = ("paper", "holonomic")


def _positive(name: str, value: float) -> None:
    if not (value > 0 and math.isfinite(value)):
        raise InputError(f"{name}: must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class PaperGains:
    """Gains and thresholds of the paper's rotate-drive-rotate controller.

    Attributes
    ----------
    k_theta : float
        Heading gain of eq. 14 [1/s]; 1/s turns 18-27 degrees in 3.5-4 s, as the
        paper's first rotations (about 4 and 5 s).
    k_rho : float
        Distance gain of eq. 15 [1/s]; with the wheel limit (about 0.4 m/s
        straight ahead) the paper's scenarios take about 30 s (the paper: 40-50 s).
    face_tol_deg : float
        Stage 1 ends when the target's bearing is within this [degrees].
    lock_m : float
        Below this distance [m] the heading is no longer steered at the target.
    drive_tol_m : float
        Stage 2 ends when the distance along the heading is below this [m].
    turn_tol_deg : float
        Stage 3 ends when the heading error is below this [degrees].
    replan_m : float
        While holding, start over when the estimate is farther than this [m].
    """

    k_theta: float = 1.0
    k_rho: float = 0.5
    face_tol_deg: float = 0.5
    lock_m: float = 0.05
    drive_tol_m: float = 5e-4
    turn_tol_deg: float = 0.05
    replan_m: float = 2.5e-3

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            _positive(f"gains.{name}", getattr(self, name))


@dataclass(frozen=True)
class HolonomicGains:
    """Gains of the holonomic controller.

    Attributes
    ----------
    k_pos : float
        Position gain [1/s].
    k_theta : float
        Heading gain [1/s].
    max_speed : float
        Cap on the translation speed [m/s] before the wheel-limit scaling.
    deadband_m, deadband_deg : float
        Inside both the robot stops and holds still [m, degrees].
    release : float
        While holding, it moves again only beyond ``release`` times the dead band.
    """

    k_pos: float = 1.0
    k_theta: float = 2.0
    max_speed: float = 0.35
    deadband_m: float = 3e-4
    deadband_deg: float = 0.03
    release: float = 3.0

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            _positive(f"gains.{name}", getattr(self, name))


class Controller:
    """Common part: the target, the wheel-limit scaling, the current stage."""

    name = "controller"
    stages: tuple[str, ...] = ()

    def __init__(self, target, robot: RobotParams | None = None):
        t = np.asarray(target, dtype=float)
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise InputError(f"target: expected (x, y, theta) finite [m, m, rad], got {np.asarray(target).tolist()}")
        self.target = (float(t[0]), float(t[1]), wrap_angle(float(t[2])))
        self.robot = RobotParams() if robot is None else robot
        W = wheel_matrix(self.robot)[0]
        self._W = [[float(v) for v in row] for row in W]
        self._limit = self.robot.max_wheel_speed
        self.stage = self.stages[0]

    @property
    def done(self) -> bool:
        """True while the controller holds still at the target."""
        return self.stage == "hold"

    def _saturate(self, vx: float, vy: float, w: float) -> np.ndarray:
        peak = max(abs(r[0] * vx + r[1] * vy + r[2] * w) for r in self._W)
        s = self._limit / peak if peak > self._limit else 1.0
        return np.array([vx * s, vy * s, w * s])

    def _errors(self, pose):
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        dx, dy = self.target[0] - x, self.target[1] - y
        return x, y, th, dx, dy, math.hypot(dx, dy)

    def command(self, pose) -> np.ndarray:  # pragma: no cover - abstract
        """Body twist (vx, vy, omega) [m/s, m/s, rad/s] for the estimated pose (x, y, theta)."""
        raise NotImplementedError


class PaperController(Controller):
    """The paper's three-stage controller (see the module docstring)."""

    name = "paper"
    stages = ("rotate", "drive", "turn", "hold")

    def __init__(self, target, robot: RobotParams | None = None, gains: PaperGains | None = None):
        self.gains = PaperGains() if gains is None else gains
        super().__init__(target, robot)
        self._started = False

    def command(self, pose) -> np.ndarray:
        g = self.gains
        x, y, th, dx, dy, rho = self._errors(pose)
        if not self._started:  # first call: skip the stages that have nothing to do
            self._started = True
            if rho <= g.replan_m:
                self.stage = "turn"
        heading_err = wrap_angle(self.target[2] - th)
        if self.stage == "hold":
            if rho > g.replan_m:
                self.stage = "rotate"
            elif abs(heading_err) > math.radians(2 * g.turn_tol_deg):
                self.stage = "turn"
            else:
                return np.zeros(3)
        if self.stage == "rotate":
            err = wrap_angle(math.atan2(dy, dx) - th)
            if abs(err) > math.radians(g.face_tol_deg):
                return self._saturate(0.0, 0.0, g.k_theta * err)
            self.stage = "drive"
        if self.stage == "drive":
            alpha = wrap_angle(math.atan2(dy, dx) - th)
            along = rho * math.cos(alpha)
            if abs(along) > g.drive_tol_m:
                w = g.k_theta * alpha if rho > g.lock_m else 0.0
                return self._saturate(g.k_rho * along, 0.0, w)
            self.stage = "turn"
        if self.stage == "turn":
            if abs(heading_err) > math.radians(g.turn_tol_deg):
                return self._saturate(0.0, 0.0, g.k_theta * heading_err)
            self.stage = "hold"
        return np.zeros(3)


class HolonomicController(Controller):
    """Translate and rotate at once (see the module docstring)."""

    name = "holonomic"
    stages = ("move", "hold")

    def __init__(self, target, robot: RobotParams | None = None, gains: HolonomicGains | None = None):
        self.gains = HolonomicGains() if gains is None else gains
        super().__init__(target, robot)

    def command(self, pose) -> np.ndarray:
        g = self.gains
        x, y, th, dx, dy, rho = self._errors(pose)
        heading_err = wrap_angle(self.target[2] - th)
        band = g.release if self.stage == "hold" else 1.0  # hysteresis: leave hold only well outside
        if rho <= band * g.deadband_m and abs(heading_err) <= math.radians(band * g.deadband_deg):
            self.stage = "hold"
            return np.zeros(3)
        self.stage = "move"
        vwx, vwy = g.k_pos * dx, g.k_pos * dy
        speed = math.hypot(vwx, vwy)
        if speed > g.max_speed:
            vwx, vwy = vwx * g.max_speed / speed, vwy * g.max_speed / speed
        c, s = math.cos(th), math.sin(th)
        return self._saturate(c * vwx + s * vwy, -s * vwx + c * vwy, g.k_theta * heading_err)


def make_controller(name: str, target, robot: RobotParams | None = None) -> Controller:
    """A controller by name, ``"paper"`` or ``"holonomic"``, with default gains."""
    if name == "paper":
        return PaperController(target, robot)
    if name == "holonomic":
        return HolonomicController(target, robot)
    raise InputError(f"controller: {name!r} is not known; choose one of {', '.join(CONTROLLERS)}")
