"""Wheel motors with PI speed loops, and the 1 kHz stepping of the true robot.

Each wheel is a first-order motor ``tau * dw/dt = u - w``: the drive ``u`` is
expressed as the no-load wheel speed it would reach [rad/s] and saturates at
``robot.motor_command_limit``. A PI loop per wheel sets ``u`` from the speed
error, ``u = kp * e + I`` with ``dI/dt = ki * e``; anti-windup by conditional
integration (the integrator stops while the drive is saturated in the
direction of the error) and a clamp of ``I`` to the drive limit.

One step of ``dt`` holds ``u`` constant and advances the motor exactly
(``w += (u - w) * (1 - exp(-dt / tau))``); the wheels' rotation over the step is
taken as the mean of the start and end speeds times ``dt``; the robot moves by
the body twist those rotations give, along the exact arc
(:func:`omniloc.geometry.arc.arc_step`, the SE(2) exponential).

:class:`Drive` runs many steps per call in a compiled kernel, so the closed
loop can advance from one camera frame to the next in one call, with no Python
or numpy work per step.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..world.model import RobotParams
from .kinematics import wheel_matrix
from .odometry import _wheel_arc_step
from ..errors import InputError

__all__ = ["Drive", "advance", "STATE_FIELDS"]

#: Layout of the state vector: pose, wheel speeds, PI integrators.
STATE_FIELDS = ("x", "y", "theta", "w0", "w1", "w2", "i0", "i1", "i2")


@njit(keep_gil=True)
def _advance(state, ref, B, params, n, dt, increments):
    """Advance ``state`` (9,) in place by ``n`` steps of ``dt`` [s] towards wheel speeds ``ref`` (3,).

    ``params = (1 - exp(-dt / tau), u_limit, kp, ki)``; ``B`` (3, 3) maps wheel
    speeds to the body twist. Row k of ``increments`` (>= n, 3) receives the
    wheel rotations [rad] during step k (what encoders measure).
    """
    alpha, lim, kp, ki = params[0], params[1], params[2], params[3]
    x, y, th = state[0], state[1], state[2]
    for k in range(n):
        for i in range(3):
            w = state[3 + i]
            e = ref[i] - w
            integ = state[6 + i]
            u = kp * e + integ + ki * e * dt
            if u > lim:
                u = lim
                if e < 0.0:
                    integ += ki * e * dt
            elif u < -lim:
                u = -lim
                if e > 0.0:
                    integ += ki * e * dt
            else:
                integ += ki * e * dt
            if integ > lim:
                integ = lim
            elif integ < -lim:
                integ = -lim
            state[6 + i] = integ
            w_new = w + (u - w) * alpha
            state[3 + i] = w_new
            increments[k, i] = 0.5 * (w + w_new) * dt
        x, y, th = _wheel_arc_step(x, y, th, B, increments[k, 0], increments[k, 1], increments[k, 2])
    state[0], state[1], state[2] = x, y, th


def _params(robot: RobotParams, dt: float) -> np.ndarray:
    return np.array(
        [-math.expm1(-dt / robot.motor_time_constant), robot.motor_command_limit, robot.pi_kp, robot.pi_ki]
    )


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt: must be a positive number of seconds, got {dt!r}")
    return dt


def advance(state, wheel_ref, n_steps: int, dt: float = 1e-3, robot: RobotParams | None = None):
    """Advance the true robot state by ``n_steps`` steps of ``dt`` (a pure function).

    Parameters
    ----------
    state : array_like (9,)
        ``(x, y, theta, w0, w1, w2, i0, i1, i2)``: pose [m, m, rad], wheel speeds
        [rad/s], PI integrators [rad/s] (see :data:`STATE_FIELDS`).
    wheel_ref : array_like (3,)
        Commanded wheel speeds [rad/s], held for all steps; clipped to
        ``robot.max_wheel_speed``.
    n_steps : int
        Number of steps (>= 0).
    dt : float
        Step length [s].
    robot : RobotParams, optional
        Default: the paper's robot.

    Returns
    -------
    state : ndarray (9,)
        The new state.
    increments : ndarray (n_steps, 3)
        Wheel rotation during each step [rad].
    """
    robot = RobotParams() if robot is None else robot
    s = np.array(state, dtype=np.float64)
    if s.shape != (9,) or not np.all(np.isfinite(s)):
        raise InputError(f"state: expected 9 finite numbers {STATE_FIELDS}, got {np.asarray(state).tolist()}")
    ref = np.asarray(wheel_ref, dtype=np.float64)
    if ref.shape != (3,) or not np.all(np.isfinite(ref)):
        raise InputError(f"wheel_ref: expected 3 finite wheel speeds [rad/s], got {np.asarray(wheel_ref).tolist()}")
    if int(n_steps) != n_steps or n_steps < 0:
        raise InputError(f"n_steps: expected a non-negative integer, got {n_steps!r}")
    ref = np.clip(ref, -robot.max_wheel_speed, robot.max_wheel_speed)
    _, B = wheel_matrix(robot)
    dt = _check_dt(dt)
    inc = np.zeros((int(n_steps), 3))
    _advance(s, ref, np.array(B), _params(robot, dt), int(n_steps), dt, inc)
    return s, inc


class Drive:
    """The true robot: pose, wheel speeds and PI integrators, stepped at ``1 / dt`` Hz.

    Parameters
    ----------
    robot : RobotParams, optional
        Default: the paper's robot.
    pose : array_like (3,)
        Initial pose (x, y, theta) [m, m, rad]; the robot starts at rest.
    dt : float
        Physics step [s] (default 1 ms).
    max_steps : int
        Most steps one :meth:`run` call may take (size of the encoder buffer).
    """

    def __init__(self, robot: RobotParams | None = None, pose=(0.0, 0.0, 0.0), dt: float = 1e-3, max_steps: int = 1000):
        self.robot = RobotParams() if robot is None else robot
        self.dt = _check_dt(dt)
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise InputError(f"pose: expected (x, y, theta) finite, got {pose.tolist()}")
        self.state = np.zeros(9)
        self.state[:3] = pose
        self._B = np.array(wheel_matrix(self.robot)[1])
        self._params = _params(self.robot, self.dt)
        self._ref = np.zeros(3)
        self._inc = np.zeros((int(max_steps), 3))
        self._limit = self.robot.max_wheel_speed

    @property
    def pose(self) -> np.ndarray:
        """Current true pose (x, y, theta) [m, m, rad] (a copy)."""
        return self.state[:3].copy()

    @property
    def wheel_speeds(self) -> np.ndarray:
        """Current wheel angular speeds [rad/s] (a copy)."""
        return self.state[3:6].copy()

    def run(self, wheel_ref, n_steps: int) -> np.ndarray:
        """Hold the wheel-speed command ``wheel_ref`` [rad/s] for ``n_steps`` steps.

        Returns a view (n_steps, 3) of the wheel rotations [rad] in each step,
        valid until the next call.
        """
        n = int(n_steps)
        if not 0 <= n <= len(self._inc):
            raise InputError(f"n_steps: must be in [0, {len(self._inc)}], got {n_steps!r}")
        ref = self._ref
        lim = self._limit
        for i in range(3):
            ref[i] = min(max(float(wheel_ref[i]), -lim), lim)
        _advance(self.state, ref, self._B, self._params, n, self.dt, self._inc)
        return self._inc[:n]
