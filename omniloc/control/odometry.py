"""Wheel odometry: dead reckoning of the pose from encoder rotations.

Encoders report how far each wheel turned in each physics step. The body
displacement of a step is ``B @ rotations`` (inverse kinematics, see
:mod:`omniloc.control.kinematics`), applied along the exact arc. Slip is modelled
as a multiplicative error on each wheel's rotation, ``(1 + slip_std * N(0, 1))``,
drawn once per call (one camera-frame interval) from an explicit
``numpy.random.Generator``: the wheel turned, but the floor moved by a
slightly different amount. With ``slip_std = 0`` odometry equals the truth.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..world.model import RobotParams
from ..geometry.arc import arc_step
from .kinematics import wheel_matrix
from ..errors import InputError

__all__ = ["Odometry", "dead_reckon"]


@njit(inline="always")  # typed into each caller: no compile of its own
def _wheel_arc_step(x, y, th, B, d0, d1, d2):
    """Pose (x, y, th) moved by wheel rotations (d0, d1, d2) [rad]: B maps them to the body displacement."""
    dx = B[0, 0] * d0 + B[0, 1] * d1 + B[0, 2] * d2
    dy = B[1, 0] * d0 + B[1, 1] * d1 + B[1, 2] * d2
    dth = B[2, 0] * d0 + B[2, 1] * d1 + B[2, 2] * d2
    return arc_step(x, y, th, dx, dy, dth)


@njit(keep_gil=True)
def _dead_reckon(pose, increments, n, B, slip):
    """Integrate ``n`` rows of wheel rotations (scaled by ``slip`` (3,)) into ``pose`` (3,) in place."""
    x, y, th = pose[0], pose[1], pose[2]
    s0, s1, s2 = slip[0], slip[1], slip[2]
    for k in range(n):
        x, y, th = _wheel_arc_step(x, y, th, B, increments[k, 0] * s0, increments[k, 1] * s1, increments[k, 2] * s2)
    pose[0], pose[1], pose[2] = x, y, th


def _increments(increments) -> np.ndarray:
    inc = np.ascontiguousarray(increments, dtype=np.float64)
    if inc.ndim != 2 or inc.shape[1] != 3 or not np.all(np.isfinite(inc)):
        raise InputError(f"increments: expected finite wheel rotations of shape (n, 3) [rad], got shape {inc.shape}")
    return inc


def dead_reckon(pose, increments, robot: RobotParams | None = None, slip=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Pose after the wheels turn by ``increments``, step by step.

    Parameters
    ----------
    pose : array_like (3,)
        Start pose (x, y, theta) [m, m, rad].
    increments : array_like (n, 3)
        Rotation of each wheel in each step [rad].
    robot : RobotParams, optional
        Default: the paper's robot.
    slip : array_like (3,)
        Factor applied to each wheel's rotations (1 = no slip).

    Returns
    -------
    ndarray (3,)
        The end pose [m, m, rad], heading wrapped to (-pi, pi].
    """
    p = np.array(pose, dtype=np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"pose: expected (x, y, theta) finite, got {np.asarray(pose).tolist()}")
    sl = np.asarray(slip, dtype=np.float64)
    if sl.shape != (3,) or not np.all(np.isfinite(sl)):
        raise InputError(f"slip: expected three finite factors, got {np.asarray(slip).tolist()}")
    inc = _increments(increments)
    _dead_reckon(p, inc, len(inc), np.array(wheel_matrix(robot)[1]), sl)
    return p


class Odometry:
    """Relative motion from encoder rotations, with optional slip noise.

    Parameters
    ----------
    robot : RobotParams, optional
        Default: the paper's robot.
    slip_std : float
        Standard deviation of the per-wheel multiplicative slip error
        [fraction], drawn once per :meth:`delta` call; 0 disables slip.
    rng : numpy.random.Generator, optional
        Source of the slip noise; required when ``slip_std > 0``.
    """

    def __init__(self, robot: RobotParams | None = None, slip_std: float = 0.0, rng: np.random.Generator | None = None):
        slip_std = float(slip_std)
        if not (slip_std >= 0 and math.isfinite(slip_std)):
            raise InputError(f"slip_std: must be a finite fraction >= 0, got {slip_std!r}")
        if slip_std > 0 and rng is None:
            raise InputError("rng: a numpy.random.Generator is required when slip_std > 0")
        self.slip_std = slip_std
        self.rng = rng
        self._B = np.array(wheel_matrix(robot)[1])
        self._pose = np.zeros(3)
        self._slip = np.ones(3)

    def delta(self, increments) -> np.ndarray:
        """Displacement (dx, dy, dtheta) [m, m, rad] in the start frame after ``increments`` (n, 3) [rad].

        Returns a new array; ``compose(pose, delta)`` carries a pose forward.
        """
        if not (isinstance(increments, np.ndarray) and increments.dtype == np.float64
                and increments.ndim == 2 and increments.shape[1] == 3):
            increments = _increments(increments)
        if self.slip_std > 0:
            self._slip[:] = 1.0 + self.slip_std * self.rng.standard_normal(3)
        p = self._pose
        p[0] = p[1] = p[2] = 0.0
        _dead_reckon(p, increments, len(increments), self._B, self._slip)
        return p.copy()
