"""Omni-wheel kinematics of the three-wheel robot (paper eq. 1).

A wheel mounted at angle ``alpha_i`` around the robot centre, at distance ``l``,
rolls tangentially, so its angular speed for a body twist (vx, vy, omega) in the
robot frame is::

    omega_i = (-sin(alpha_i) * vx + cos(alpha_i) * vy + l * omega) / r

i.e. ``w = H @ twist / r`` with rows ``[-sin a_i, cos a_i, l]``; ``H`` is
invertible, so ``twist = r * inv(H) @ w``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..world.model import RobotParams
from ..errors import InputError

__all__ = ["wheel_matrix", "wheel_speeds", "body_twist", "saturate_twist", "max_wheel_ratio"]

_DEFAULT_ROBOT = RobotParams()


@functools.lru_cache(maxsize=32)
def _matrices(r: float, l: float, angles_deg: tuple[float, float, float]):
    """(W, B): wheel speeds = W @ twist, twist = B @ wheel speeds (read-only)."""
    a = np.radians(np.asarray(angles_deg, dtype=float))
    H = np.stack([-np.sin(a), np.cos(a), np.full(3, l)], axis=1)
    if abs(np.linalg.det(H)) < 1e-12:
        raise InputError(f"robot.wheel_angles_deg: {list(angles_deg)} gives singular kinematics; "
                         "use three distinct mounting angles such as (0, 120, 240)")
    W = H / r
    B = np.linalg.inv(W)
    W.setflags(write=False)
    B.setflags(write=False)
    return W, B


def wheel_matrix(robot: RobotParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The 3 x 3 kinematic matrices of ``robot``.

    Returns
    -------
    W : ndarray (3, 3)
        Wheel speeds [rad/s] = ``W @ (vx, vy, omega)`` [m/s, m/s, rad/s].
    B : ndarray (3, 3)
        Body twist = ``B @ wheel speeds``; ``B = inv(W)``.
    """
    robot = _DEFAULT_ROBOT if robot is None else robot
    return _matrices(robot.wheel_radius, robot.wheel_distance, tuple(robot.wheel_angles_deg))


def _triples(value, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.shape[-1:] != (3,):
        raise InputError(f"{name}: expected shape (3,) or (..., 3), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: expected finite numbers, got {a.tolist()}")
    return a


def wheel_speeds(twist, robot: RobotParams | None = None) -> np.ndarray:
    """Wheel angular speeds [rad/s] for a body twist (paper eq. 1).

    Parameters
    ----------
    twist : array_like (3,) or (..., 3)
        (vx, vy, omega) in the robot frame [m/s, m/s, rad/s].
    robot : RobotParams, optional
        Wheel radius, distance and angles; default: the paper's robot.

    Returns
    -------
    ndarray, same shape as ``twist``
        One speed per wheel [rad/s], positive turning the robot counter-clockwise.

    Examples
    --------
    >>> wheel_speeds([0.0, 0.0, 1.0]).round(3)   # l * omega / r for every wheel
    array([5.284, 5.284, 5.284])
    """
    W, _ = wheel_matrix(robot)
    return _triples(twist, "twist") @ W.T


def body_twist(speeds, robot: RobotParams | None = None) -> np.ndarray:
    """Body twist (vx, vy, omega) [m/s, m/s, rad/s] from wheel angular speeds [rad/s].

    The inverse of :func:`wheel_speeds`; accepts (3,) or (..., 3).
    """
    _, B = wheel_matrix(robot)
    return _triples(speeds, "wheel_speeds") @ B.T


def max_wheel_ratio(twist, robot: RobotParams | None = None, max_wheel_speed: float | None = None) -> float:
    """Largest |wheel speed| the twist needs, as a fraction of the allowed maximum."""
    robot = _DEFAULT_ROBOT if robot is None else robot
    limit = robot.max_wheel_speed if max_wheel_speed is None else float(max_wheel_speed)
    return float(np.max(np.abs(wheel_speeds(twist, robot)))) / limit


def saturate_twist(twist, robot: RobotParams | None = None, max_wheel_speed: float | None = None) -> np.ndarray:
    """Scale a body twist down, keeping its direction, so no wheel exceeds the maximum speed.

    Parameters
    ----------
    twist : array_like (3,)
        (vx, vy, omega) [m/s, m/s, rad/s].
    robot : RobotParams, optional
        Default: the paper's robot.
    max_wheel_speed : float, optional
        Limit [rad/s]; default ``robot.max_wheel_speed``.

    Returns
    -------
    ndarray (3,)
        ``s * twist`` with the largest ``s <= 1`` for which every
        ``|wheel speed| <= max_wheel_speed``.
    """
    robot = _DEFAULT_ROBOT if robot is None else robot
    limit = robot.max_wheel_speed if max_wheel_speed is None else float(max_wheel_speed)
    if not (limit > 0 and math.isfinite(limit)):
        raise InputError(f"max_wheel_speed: must be a positive number of rad/s, got {max_wheel_speed!r}")
    t = _triples(twist, "twist")
    if t.shape != (3,):
        raise InputError(f"twist: expected shape (3,), got shape {t.shape}")
    peak = float(np.max(np.abs(wheel_speeds(t, robot))))
    if peak <= limit:
        return t.copy()
    return t * (limit / peak)
