"""The camera's real attitude from the ceiling plane it sees.

A real camera is never mounted exactly as designed, the floor is not flat and
the robot rocks when it brakes: the camera's tilt relative to the ceiling
differs from the nominal mount by a degree or two. At 4 m, one degree moves
every beacon's apparent position by about 7 cm. The depth image sees the
ceiling plane, whose unit normal in the camera frame is the world's "up"
direction: from it the tilt follows on every frame.

The tilt is expressed as the mount error of :meth:`omniloc.geometry.camera.Camera.with_tilt`:
``R_true = Rx(roll) @ Ry(pitch) @ R_nominal`` with ``R_nominal`` the rotation of
``T_robot_camera``. Any attitude can be written so; a yaw about the vertical
cannot be seen in a plane normal and ends up in the heading estimate.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..errors import InputError
from ..validate import check_number

__all__ = ["estimate_up", "plane_normal", "tilt_from_up", "levelling_rotation", "up_kernel", "levelling_kernel"]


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
    from the plain mean) are dropped; the rest are averaged with ``weights``,
    and the gate is applied once more around that mean (:func:`up_kernel`, the
    kernel :func:`omniloc.localize.estimate.estimate_pose` levels with).

    Parameters
    ----------
    normals_camera : array_like (N, 3)
        Unit normals of the ceiling plane, camera frame, pointing towards the ceiling.
    weights : array_like (N,), optional
        Non-negative weights, e.g. pixel counts (default all 1); a normal of weight 0 is never used.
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
    max_angle_deg = check_number("max_angle_deg", max_angle_deg, unit="degrees")  # numpy scalars too
    if not 0 < max_angle_deg <= 90:
        raise InputError(f"max_angle_deg: must be in (0, 90] degrees, got {max_angle_deg!r}")
    if reference is None:
        ref = n.sum(axis=0)
    else:
        ref = np.asarray(reference, dtype=float)
        if ref.shape != (3,) or not np.all(np.isfinite(ref)):
            raise InputError(f"reference: expected 3 finite numbers, got {np.asarray(reference).tolist()}")
    used = np.zeros(len(n), dtype=np.bool_)
    n_used, up, std = up_kernel(np.ascontiguousarray(n), np.ascontiguousarray(w), np.ascontiguousarray(ref),
                                math.cos(math.radians(max_angle_deg)), used)
    return (up if n_used else None), float(std), used


@njit(keep_gil=True)
def up_kernel(normals, weights, reference, cos_max, used):
    """Compiled core of :func:`estimate_up` (no validation): two gated passes of a weighted mean.

    A pass accepts normal ``i`` when ``weights[i] > 0`` and its angle to the
    current reference is at most ``acos(cos_max)``, and makes the weighted mean
    of the accepted unit normals the next reference. A pass that accepts none
    keeps the previous pass's mean.

    Parameters
    ----------
    normals : ndarray (N, 3) float64
        Ceiling normals, camera frame, any non-zero length (rows of weight 0 are not read).
    weights : ndarray (N,) float64
        Weights >= 0.
    reference : ndarray (3,) float64
        Where the first gate is centred (any length).
    cos_max : float
        Cosine of the largest accepted angle.
    used : ndarray (N,) bool
        Filled with which normals the mean is made of.

    Returns
    -------
    n_used : int
        Normals averaged (0: none accepted, ``up`` is NaN).
    up : ndarray (3,)
        Unit mean normal.
    std : float
        Standard error of ``up`` about each horizontal axis [rad] (NaN with fewer than two normals).
    """
    n = normals.shape[0]
    r0, r1, r2 = reference[0], reference[1], reference[2]  # the current reference
    for i in range(n):
        used[i] = False
    n_used = 0
    for _ in range(2):
        rn = math.sqrt(r0 ** 2 + r1 ** 2 + r2 ** 2)
        a0 = a1 = a2 = 0.0
        cnt = 0
        for i in range(n):
            if _accepted(normals, weights, i, r0, r1, r2, rn, cos_max):
                nn = math.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
                a0 += weights[i] * normals[i, 0] / nn
                a1 += weights[i] * normals[i, 1] / nn
                a2 += weights[i] * normals[i, 2] / nn
                cnt += 1
        if cnt == 0:  # keep the previous pass's normals and mean
            break
        n_used = cnt
        for i in range(n):  # the same test again: the accepted normals, without a buffer
            used[i] = _accepted(normals, weights, i, r0, r1, r2, rn, cos_max)
        r0, r1, r2 = a0, a1, a2
    up = np.empty(3)
    if n_used == 0:
        for k in range(3):
            up[k] = np.nan
        return 0, up, np.nan
    un = math.sqrt(r0 ** 2 + r1 ** 2 + r2 ** 2)
    up[0] = r0 / un
    up[1] = r1 / un
    up[2] = r2 / un
    if n_used < 2:
        return n_used, up, np.nan
    wsum = 0.0
    w2 = 0.0
    spread = 0.0
    for i in range(n):
        if used[i]:
            nn = math.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
            dev = 0.0
            for k in range(3):
                dev += (normals[i, k] / nn - up[k]) ** 2
            wsum += weights[i]
            w2 += weights[i] ** 2
            spread += weights[i] * dev
    spread /= wsum
    n_eff = wsum * wsum / w2
    # per-axis variance of one normal ~ spread * n_eff / (n_eff - 1) / 2; of the mean: that / n_eff
    return n_used, up, math.sqrt(spread / (2.0 * max(n_eff - 1.0, 1e-9)))


@njit(inline="always")
def _accepted(normals, weights, i, r0, r1, r2, rn, cos_max) -> bool:
    """Whether :func:`up_kernel`'s gate accepts normal ``i`` about the reference (r0, r1, r2) of
    length ``rn``: a weight > 0 and an angle to the reference of at most ``acos(cos_max)``."""
    if not weights[i] > 0:
        return False
    nn = math.sqrt(normals[i, 0] ** 2 + normals[i, 1] ** 2 + normals[i, 2] ** 2)
    d = (normals[i, 0] * r0 + normals[i, 1] * r1 + normals[i, 2] * r2) / rn
    return d >= cos_max * nn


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


def _up_vector(up_camera, R_robot_camera):
    """Validated float64 copies of a non-zero finite up vector (3,) and a finite rotation (3, 3)."""
    up = np.asarray(up_camera, dtype=float)
    R = np.asarray(R_robot_camera, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InputError(f"R_robot_camera: expected a finite 3 x 3 rotation, got shape {R.shape}")
    if up.shape != (3,) or not np.all(np.isfinite(up)):
        raise InputError(f"up_camera: expected a finite non-zero vector of 3 numbers, got {up.tolist()}")
    u = R @ up
    if not float(u @ u) > 0:
        raise InputError(f"up_camera: expected a finite non-zero vector, got {up.tolist()}")
    return np.ascontiguousarray(up), np.ascontiguousarray(R)


def tilt_from_up(up_camera, R_robot_camera) -> tuple[float, float]:
    """Mount error (roll, pitch) [rad] that makes the measured up direction vertical.

    Solves ``Rx(roll) @ Ry(pitch) @ R_robot_camera @ up_camera = (0, 0, 1)``:
    with ``u = R_robot_camera @ up_camera`` scaled to unit length, ``roll = asin(u_y)`` and
    ``pitch = atan2(-u_x, u_z)``.

    Parameters
    ----------
    up_camera : array_like (3,)
        World up in the camera frame (need not be unit length).
    R_robot_camera : array_like (3, 3)
        The nominal mount rotation (camera axes in the robot frame).
    """
    up, R = _up_vector(up_camera, R_robot_camera)
    roll, pitch = levelling_kernel(up, R, np.empty((3, 3)))
    return float(roll), float(pitch)


def levelling_rotation(up_camera, R_robot_camera) -> np.ndarray:
    """Rotation (3, 3) from the camera frame to the levelled robot frame.

    ``Rx(roll) @ Ry(pitch) @ R_robot_camera`` with (roll, pitch) from
    :func:`tilt_from_up`: its third row is ``up_camera``, so camera-frame points
    it maps have z along the world vertical, and x, y along the robot's
    forward and left directions (up to a yaw that cannot be seen).

    Parameters
    ----------
    up_camera : array_like (3,)
        World up in the camera frame (need not be unit length).
    R_robot_camera : array_like (3, 3)
        The nominal mount rotation (camera axes in the robot frame).
    """
    up, R = _up_vector(up_camera, R_robot_camera)
    RL = np.empty((3, 3))
    levelling_kernel(up, R, RL)
    return RL


@njit(keep_gil=True)
def levelling_kernel(up, R_rc, RL):
    """Compiled core of :func:`tilt_from_up` and :func:`levelling_rotation` (no validation).

    Parameters
    ----------
    up : ndarray (3,) float64
        World up in the camera frame, such that ``R_rc @ up`` is not zero.
    R_rc : ndarray (3, 3) float64
        Nominal mount rotation.
    RL : ndarray (3, 3) float64
        Filled with ``Rx(roll) @ Ry(pitch) @ R_rc``.

    Returns
    -------
    (roll, pitch) : tuple of float
        Mount error [rad].
    """
    ux = R_rc[0, 0] * up[0] + R_rc[0, 1] * up[1] + R_rc[0, 2] * up[2]
    uy = R_rc[1, 0] * up[0] + R_rc[1, 1] * up[1] + R_rc[1, 2] * up[2]
    uz = R_rc[2, 0] * up[0] + R_rc[2, 1] * up[1] + R_rc[2, 2] * up[2]
    un = math.sqrt(ux * ux + uy * uy + uz * uz)
    roll = math.asin(max(-1.0, min(1.0, uy / un)))
    pitch = math.atan2(-ux, uz)
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    # Rx(roll) @ Ry(pitch), written out, then times R_rc
    T = ((cp, 0.0, sp), (sr * sp, cr, -sr * cp), (-cr * sp, sr, cr * cp))
    for i in range(3):
        for j in range(3):
            RL[i, j] = T[i][0] * R_rc[0, j] + T[i][1] * R_rc[1, j] + T[i][2] * R_rc[2, j]
    return roll, pitch
