"""SE(2) poses: (x, y, theta) of a frame in another, metres and radians.

A pose ``a_b = (x, y, theta)`` is frame b expressed in frame a, so
``compose(a_b, b_c) = a_c`` and ``apply(a_b, p_b) = p_a``.
"""

from __future__ import annotations

import math

import numpy as np
from ..errors import InputError

__all__ = [
    "wrap_angle",
    "compose",
    "inverse",
    "apply",
    "integrate_twist",
    "xyt_to_matrix",
    "matrix_to_xyt",
    "pose_to_T",
]


def wrap_angle(angle):
    """Wrap an angle or array of angles [rad] to (-pi, pi]: a float for a scalar, else an array.

    This is the package's one angle wrap (docs/conventions.md); every module uses it, and
    compiled kernels use :func:`omniloc.geometry.arc.wrap_angle_kernel`, the same formula.

    >>> wrap_angle(3 * math.pi / 2) == -math.pi / 2
    True
    """
    if isinstance(angle, (float, int)) and not isinstance(angle, bool):  # the controllers' hot path
        w = math.pi - (math.pi - angle) % (2.0 * math.pi)
        return w + 2.0 * math.pi if w <= -math.pi else w  # the modulo may round up to 2 pi
    a = np.asarray(angle, dtype=float)
    wrapped = np.pi - np.mod(np.pi - a, 2 * np.pi)
    wrapped = np.where(wrapped <= -np.pi, wrapped + 2 * np.pi, wrapped)  # the modulo may round up to 2 pi
    return float(wrapped) if wrapped.ndim == 0 else wrapped


def _pose(p, name="pose") -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.shape[-1:] != (3,):
        raise InputError(f"{name}: expected (..., 3) as (x, y, theta), got shape {p.shape}")
    return p


def compose(a_b, b_c) -> np.ndarray:
    """Pose of c in a [m, m, rad] from the pose of b in a and of c in b (broadcasts)."""
    a_b, b_c = _pose(a_b, "a_b"), _pose(b_c, "b_c")
    c, s = np.cos(a_b[..., 2]), np.sin(a_b[..., 2])
    x = a_b[..., 0] + c * b_c[..., 0] - s * b_c[..., 1]
    y = a_b[..., 1] + s * b_c[..., 0] + c * b_c[..., 1]
    return np.stack([x, y, wrap_angle(a_b[..., 2] + b_c[..., 2])], axis=-1)


def inverse(a_b) -> np.ndarray:
    """Pose of a in b from the pose of b in a (broadcasts)."""
    a_b = _pose(a_b, "a_b")
    c, s = np.cos(a_b[..., 2]), np.sin(a_b[..., 2])
    x = -(c * a_b[..., 0] + s * a_b[..., 1])
    y = s * a_b[..., 0] - c * a_b[..., 1]
    return np.stack([x, y, wrap_angle(-a_b[..., 2])], axis=-1)


def apply(a_b, points_b) -> np.ndarray:
    """Points (..., 2) [m] given in frame b, expressed in frame a."""
    a_b = _pose(a_b, "a_b")
    p = np.asarray(points_b, dtype=float)
    if p.shape[-1:] != (2,):
        raise InputError(f"points_b: expected (..., 2), got shape {p.shape}")
    c, s = np.cos(a_b[..., 2]), np.sin(a_b[..., 2])
    px, py = p[..., 0], p[..., 1]
    return np.stack(
        [a_b[..., 0] + c * px - s * py, a_b[..., 1] + s * px + c * py], axis=-1
    )


def integrate_twist(pose, twist, dt: float) -> np.ndarray:
    """Pose [m, m, rad] after holding a constant body twist for ``dt`` seconds.

    ``twist = (vx, vy, omega)`` in the robot frame [m/s, m/s, rad/s]. Exact: the
    robot moves along the circular arc, not an Euler step.
    """
    x, y, th = (float(v) for v in _pose(pose))
    vx, vy, w = (float(v) for v in _pose(twist, "twist"))
    dt = float(dt)
    from .arc import arc_step  # compiled: imported on use, so importing geometry stays free of numba

    x, y, th = arc_step(x, y, wrap_angle(th), vx * dt, vy * dt, w * dt)
    return np.array([x, y, wrap_angle(th)])


def xyt_to_matrix(pose) -> np.ndarray:
    """3 x 3 homogeneous matrix of an SE(2) pose (x, y, theta)."""
    x, y, th = _pose(pose)
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def matrix_to_xyt(T) -> np.ndarray:
    """(x, y, theta) of a 3 x 3 homogeneous SE(2) matrix."""
    T = np.asarray(T, dtype=float)
    if T.shape != (3, 3):
        raise InputError(f"T: expected a 3 x 3 matrix, got shape {T.shape}")
    return np.array([T[0, 2], T[1, 2], math.atan2(T[1, 0], T[0, 0])])


def pose_to_T(pose, z: float = 0.0) -> np.ndarray:
    """4 x 4 transform T_world_robot of a floor pose (x, y, theta), origin at height z [m]."""
    x, y, th = _pose(pose)
    c, s = math.cos(th), math.sin(th)
    return np.array(
        [[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]]
    )
