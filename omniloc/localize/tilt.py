"""The camera's real attitude from the ceiling plane it sees.

A real camera is never mounted exactly as designed, the floor is not flat and
the robot rocks when it brakes: the camera's tilt relative to the ceiling
differs from the nominal mount by a degree or two. At 4 m, one degree moves
every beacon's apparent position by about 7 cm. The depth image sees the
ceiling plane, whose unit normal in the camera frame is the world's "up"
direction: from it the tilt follows on every frame.

The tilt is expressed as the mount error of :meth:`omniloc.render.camera.Camera.with_tilt`:
``R_true = Rx(roll) @ Ry(pitch) @ R_nominal`` with ``R_nominal`` the rotation of
``T_robot_camera``. Any attitude can be written so; a yaw about the vertical
cannot be seen in a plane normal and ends up in the heading estimate.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry.camera import rotation_x, rotation_y
from ..errors import InputError

__all__ = ["estimate_up", "plane_normal", "tilt_from_up", "levelling_rotation"]


def _unit_rows(v, name) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"{name}: expected an array of shape (N, 3), got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name}: must be finite, got {v.tolist()}")
    n = np.sqrt((v**2).sum(axis=1))
    if np.any(n <= 0):
        raise InputError(f"{name}: zero-length vector in {v.tolist()}")
    return v / n[:, None]


def estimate_up(normals_camera, weights=None, reference=None, max_angle_deg: float = 10.0):
    """Robust mean of ceiling-plane normals: the world's up direction in the camera frame.

    Normals further than ``max_angle_deg`` from ``reference`` (or, without one,
    from the plain mean) are dropped; the rest are averaged with ``weights``.

    Parameters
    ----------
    normals_camera : array_like (N, 3)
        Unit normals of the ceiling plane, camera frame, pointing towards the ceiling.
    weights : array_like (N,), optional
        Non-negative weights, e.g. pixel counts (default all 1).
    reference : array_like (3,), optional
        Expected up direction (the nominal mount's), camera frame.
    max_angle_deg : float
        Largest accepted angle from the reference [degrees].

    Returns
    -------
    up : ndarray (3,) or None
        Unit vector, camera frame; None when no normal is accepted.
    std_rad : float
        Standard error of ``up``'s direction about each horizontal axis [rad],
        from the scatter of the normals (``nan`` with fewer than two).
    used : ndarray (N,) of bool
        Which normals were averaged.
    """
    n = _unit_rows(normals_camera, "normals_camera")
    w = np.ones(len(n)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(n),) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InputError(f"weights: expected {len(n)} finite numbers >= 0, got {np.asarray(weights).tolist()}")
    if not 0 < max_angle_deg <= 90:
        raise InputError(f"max_angle_deg: must be in (0, 90] degrees, got {max_angle_deg!r}")
    cos_max = math.cos(math.radians(max_angle_deg))
    if reference is None:
        ref = n.sum(axis=0)
    else:
        ref = np.asarray(reference, dtype=float)
        if ref.shape != (3,) or not np.all(np.isfinite(ref)):
            raise InputError(f"reference: expected 3 finite numbers, got {np.asarray(reference).tolist()}")
    up, used = None, np.zeros(len(n), dtype=bool)
    for _ in range(2):
        norm = math.sqrt(float(ref @ ref))
        if norm == 0:
            break
        used = (n @ (ref / norm) >= cos_max) & (w > 0)
        if not used.any():
            return None, math.nan, used
        ref = (w[used, None] * n[used]).sum(axis=0)
        up = ref / math.sqrt(float(ref @ ref))
    if up is None:
        return None, math.nan, used
    k = int(used.sum())
    if k < 2:
        return up, math.nan, used
    wu = w[used] / w[used].sum()
    spread = float((wu * ((n[used] - up) ** 2).sum(axis=1)).sum())
    n_eff = 1.0 / float((wu**2).sum())
    # per-axis variance of one normal ~ spread * n_eff / (n_eff - 1) / 2; of the mean: that / n_eff
    return up, math.sqrt(spread / (2.0 * max(n_eff - 1.0, 1e-9))), used


def plane_normal(points_camera) -> np.ndarray:
    """Unit normal of the best plane through N >= 3 points (total least squares), camera frame.

    Oriented away from the camera (towards the plane), as a ceiling normal is.

    Parameters
    ----------
    points_camera : array_like (N, 3)
        Points [m], not all on one line.

    Raises
    ------
    ValueError
        Fewer than three points, non-finite values, or collinear points.
    """
    p = np.asarray(points_camera, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 3 or not np.all(np.isfinite(p)):
        raise InputError(f"points_camera: expected (N >= 3, 3) finite points [m], got shape {p.shape}")
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c)
    if not s[1] > 1e-9 * max(s[0], 1e-300):
        raise InputError("points_camera: the points are collinear, they define no plane")
    nrm = vt[2]
    return -nrm if nrm @ c < 0 else nrm


def tilt_from_up(up_camera, R_robot_camera) -> tuple[float, float]:
    """Mount error (roll, pitch) [rad] that makes the measured up direction vertical.

    Solves ``Rx(roll) @ Ry(pitch) @ R_robot_camera @ up_camera = (0, 0, 1)``:
    with ``u = R_robot_camera @ up_camera``, ``roll = asin(u_y)`` and
    ``pitch = atan2(-u_x, u_z)``.

    Parameters
    ----------
    up_camera : array_like (3,)
        World up in the camera frame (need not be unit length).
    R_robot_camera : array_like (3, 3)
        The nominal mount rotation (camera axes in the robot frame).
    """
    u = np.asarray(R_robot_camera, dtype=float) @ np.asarray(up_camera, dtype=float)
    norm = math.sqrt(float(u @ u))
    if not norm > 0 or not math.isfinite(norm):
        raise InputError(f"up_camera: expected a finite non-zero vector, got {np.asarray(up_camera).tolist()}")
    u = u / norm
    roll = math.asin(max(-1.0, min(1.0, float(u[1]))))
    pitch = math.atan2(-float(u[0]), float(u[2]))
    return roll, pitch


def levelling_rotation(up_camera, R_robot_camera) -> np.ndarray:
    """Rotation (3, 3) from the camera frame to the levelled robot frame.

    ``Rx(roll) @ Ry(pitch) @ R_robot_camera`` with (roll, pitch) from
    :func:`tilt_from_up`: its third row is ``up_camera``, so camera-frame points
    it maps have z along the world vertical, and x, y along the robot's
    forward and left directions (up to a yaw that cannot be seen).
    """
    roll, pitch = tilt_from_up(up_camera, R_robot_camera)
    return rotation_x(roll) @ rotation_y(pitch) @ np.asarray(R_robot_camera, dtype=float)
