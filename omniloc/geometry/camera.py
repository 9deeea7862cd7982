"""Pinhole camera model: intrinsics, mounting on the robot, projection.

Frames follow CONVENTIONS: the camera frame C has x right in the image, y down,
z along the optical axis; pixel (u, v) = (column, row) with the centre of the
top-left pixel at (0, 0). ``T_a_b`` is the 4 x 4 pose of frame b in frame a.
The default camera looks straight up with the image top towards the robot's
front, so camera x = robot y (left), camera y = robot -x, camera z = up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .se2 import pose_to_T
from ..world.model import CameraParams

__all__ = [
    "Camera",
    "intrinsics",
    "mount_transform",
    "rotation_x",
    "rotation_y",
]

# Columns: camera x, y, z axes expressed in the robot frame (looking up, image top = robot front).
_R_ROBOT_CAMERA_UP = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def intrinsics(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """Pinhole K for square pixels: fx = fy = (width / 2) / tan(hfov / 2), centre at ((w-1)/2, (h-1)/2).

    Parameters
    ----------
    width, height : int
        Image size [pixels].
    hfov_deg : float
        Horizontal field of view [degrees], in (0, 180).
    """
    if not 0 < hfov_deg < 180:
        raise ValueError(f"hfov_deg: must be in (0, 180) degrees, got {hfov_deg!r}")
    if width <= 0 or height <= 0:
        raise ValueError(f"image size: width and height must be positive, got {width} x {height}")
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def rotation_x(angle: float) -> np.ndarray:
    """3 x 3 rotation about x by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_y(angle: float) -> np.ndarray:
    """3 x 3 rotation about y by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def mount_transform(mount_height: float, tilt_deg=(0.0, 0.0)) -> np.ndarray:
    """T_robot_camera [m]: camera ``mount_height`` above the robot centre, looking up.

    ``tilt_deg = (roll, pitch)`` [degrees] tilts the camera about the robot's
    x then y axis, as a mounting error would.
    """
    roll, pitch = (math.radians(t) for t in tilt_deg)
    T = np.eye(4)
    T[:3, :3] = rotation_x(roll) @ rotation_y(pitch) @ _R_ROBOT_CAMERA_UP
    T[2, 3] = mount_height
    return T


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated RGB-D camera and where it sits on the robot.

    Attributes
    ----------
    width, height : int
        Image size [pixels].
    K : ndarray (3, 3)
        Intrinsics [pixels].
    T_robot_camera : ndarray (4, 4)
        Pose of the camera in the robot frame [m].
    depth_scale : float
        Metres per unit of a 16-bit depth PNG (0.001: millimetres).
    """

    width: int
    height: int
    K: np.ndarray
    T_robot_camera: np.ndarray
    depth_scale: float = 0.001

    def __post_init__(self):
        from ..validate import check_image_size, check_intrinsics, check_number

        check_image_size(self.width, self.height, "Camera")
        check_number("depth_scale", self.depth_scale, positive=True, unit="m")
        check_intrinsics(self.K)
        K = _frozen(self.K)
        T = _frozen(self.T_robot_camera)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise ValueError(f"K: expected a finite 3 x 3 matrix, got {K.tolist()}")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"K: focal lengths fx, fy must be > 0, got {K[0, 0]}, {K[1, 1]}")
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"T_robot_camera: expected a finite 4 x 4 matrix, got shape {T.shape}")
        if not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6) or np.linalg.det(T[:3, :3]) < 0:
            raise ValueError("T_robot_camera: the rotation part is not a proper rotation matrix")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"image size: must be positive, got {self.width} x {self.height}")
        if not (self.depth_scale > 0 and math.isfinite(self.depth_scale)):
            raise ValueError(f"depth_scale: must be a positive number, got {self.depth_scale!r}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "T_robot_camera", T)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @classmethod
    def from_params(cls, params: CameraParams) -> "Camera":
        """The camera that a world's ``[camera]`` table describes."""
        return cls(
            width=params.width,
            height=params.height,
            K=intrinsics(params.width, params.height, params.hfov_deg),
            T_robot_camera=mount_transform(params.mount_height, params.tilt_deg),
        )

    def with_tilt(self, tilt_deg) -> "Camera":
        """A copy whose mount is additionally tilted by (roll, pitch) [degrees] about the robot x, y axes."""
        roll, pitch = (math.radians(t) for t in tilt_deg)
        T = np.array(self.T_robot_camera)
        T[:3, :3] = rotation_x(roll) @ rotation_y(pitch) @ T[:3, :3]
        return Camera(self.width, self.height, self.K, T, self.depth_scale)

    def T_world_camera(self, pose) -> np.ndarray:
        """Pose of the camera in the world [m] for a robot pose (x, y, theta) [m, m, rad]."""
        return pose_to_T(pose) @ self.T_robot_camera

    def project(self, points_camera) -> np.ndarray:
        """Pixels (..., 2) as (u, v) of points (..., 3) given in the camera frame [m]."""
        p = np.asarray(points_camera, dtype=float)
        uvw = p @ self.K.T
        return uvw[..., :2] / uvw[..., 2:3]

    def back_project(self, uv, depth) -> np.ndarray:
        """Camera-frame points (..., 3) [m] of pixels (..., 2) at planar depth [m]."""
        uv = np.asarray(uv, dtype=float)
        depth = np.asarray(depth, dtype=float)
        x = (uv[..., 0] - self.K[0, 2]) / self.K[0, 0]
        y = (uv[..., 1] - self.K[1, 2]) / self.K[1, 1]
        return np.stack([x * depth, y * depth, depth], axis=-1)
