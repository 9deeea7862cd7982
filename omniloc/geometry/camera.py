"""Pinhole camera model: intrinsics, mounting on the robot, projection.

Frames follow docs/conventions.md: the camera frame C has x right in the image, y down,
z along the optical axis; pixel (u, v) = (column, row) with the centre of the
top-left pixel at (0, 0). ``T_a_b`` is the 4 x 4 pose of frame b in frame a.
The default camera looks straight up with the image top towards the robot's
front, so camera x = robot y (left), camera y = robot -x, camera z = up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .distortion import NO_DISTORTION, check_coefficients, distort, is_zero, undistort
from .se2 import pose_to_T
from ..errors import InputError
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
        raise InputError(f"hfov_deg: must be in (0, 180) degrees, got {hfov_deg!r}")
    if width <= 0 or height <= 0:
        raise InputError(f"image size: width and height must be positive, got {width} x {height}")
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
    """A calibrated RGB-D camera and, when known, where it sits on the robot.

    Attributes
    ----------
    width, height : int
        Image size [pixels].
    K : ndarray (3, 3)
        Intrinsics [pixels].
    T_robot_camera : ndarray (4, 4) or None
        Pose of the camera in the robot frame [m]. None means "no mount known":
        a camera file with intrinsics only (see docs/conventions.md). Detection
        needs no mount; whatever places the camera in the world (rendering,
        ``estimate_pose``, :meth:`T_world_camera`) needs one, so callers fill it
        with :meth:`with_mount`, e.g. from the world's ``[camera]``.
    depth_scale : float
        Metres per unit of a 16-bit depth PNG (0.001: millimetres).
    distortion : tuple of 5 float
        Lens distortion ``(k1, k2, p1, p2, k3)`` in OpenCV's Brown-Conrady
        order (see :mod:`omniloc.geometry.distortion`); zeros for a pinhole lens.
    """

    width: int
    height: int
    K: np.ndarray
    T_robot_camera: np.ndarray | None = None
    depth_scale: float = 0.001
    distortion: tuple = NO_DISTORTION

    def __post_init__(self):
        from ..validate import check_image_size, check_intrinsics, check_number

        check_image_size(self.width, self.height, "Camera")
        check_number("depth_scale", self.depth_scale, positive=True, unit="m")
        check_intrinsics(self.K)
        K = _frozen(self.K)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise InputError(f"K: expected a finite 3 x 3 matrix, got {K.tolist()}")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise InputError(f"K: focal lengths fx, fy must be > 0, got {K[0, 0]}, {K[1, 1]}")
        T = None
        if self.T_robot_camera is not None:
            T = _frozen(self.T_robot_camera)
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                raise InputError(f"T_robot_camera: expected a finite 4 x 4 matrix, got shape {T.shape}")
            if not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6) or np.linalg.det(T[:3, :3]) < 0:
                raise InputError("T_robot_camera: the rotation part is not a proper rotation matrix")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise InputError(f"image size: must be positive, got {self.width} x {self.height}")
        if not (self.depth_scale > 0 and math.isfinite(self.depth_scale)):
            raise InputError(f"depth_scale: must be a positive number, got {self.depth_scale!r}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "T_robot_camera", T)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "depth_scale", float(self.depth_scale))
        object.__setattr__(self, "distortion", check_coefficients(self.distortion))
        object.__setattr__(self, "_distorted", not is_zero(self.distortion))

    @classmethod
    def from_params(cls, params: CameraParams) -> "Camera":
        """The camera that a world's ``[camera]`` table describes (mount and distortion included)."""
        return cls(
            width=params.width,
            height=params.height,
            K=intrinsics(params.width, params.height, params.hfov_deg),
            T_robot_camera=mount_transform(params.mount_height, params.tilt_deg),
            distortion=params.distortion,
        )

    @property
    def has_mount(self) -> bool:
        """True when the camera knows its pose on the robot (``T_robot_camera`` is not None)."""
        return self.T_robot_camera is not None

    @property
    def distorted(self) -> bool:
        """True when the lens has distortion (any coefficient non-zero)."""
        return self._distorted

    def _require_mount(self, what: str) -> np.ndarray:
        if self.T_robot_camera is None:
            raise InputError(
                f"camera: {what} needs the camera's mount T_robot_camera, which this camera does not have "
                "(an intrinsics-only camera file); give it with Camera.with_mount, e.g. from the world's [camera]"
            )
        return self.T_robot_camera

    def with_mount(self, T_robot_camera) -> "Camera":
        """A copy with the mount ``T_robot_camera`` (4 x 4) [m] (None: no mount known)."""
        return replace(self, T_robot_camera=T_robot_camera)

    def or_mount_of(self, params: CameraParams) -> "Camera":
        """This camera if it knows its mount, else a copy with the mount of ``params`` (a world's
        ``[camera]``): what an intrinsics-only camera.json means (docs/conventions.md)."""
        return self if self.has_mount else self.with_mount(Camera.from_params(params).T_robot_camera)

    def with_distortion(self, distortion) -> "Camera":
        """A copy with other lens coefficients ``(k1, k2, p1, p2, k3)``."""
        return replace(self, distortion=distortion)

    def with_tilt(self, tilt_deg) -> "Camera":
        """A copy whose mount is additionally tilted by (roll, pitch) [degrees] about the robot x, y axes."""
        roll, pitch = (math.radians(t) for t in tilt_deg)
        T = np.array(self._require_mount("with_tilt"))
        T[:3, :3] = rotation_x(roll) @ rotation_y(pitch) @ T[:3, :3]
        return replace(self, T_robot_camera=T)

    def T_world_camera(self, pose) -> np.ndarray:
        """Pose of the camera in the world [m] for a robot pose (x, y, theta) [m, m, rad]."""
        return pose_to_T(pose) @ self._require_mount("T_world_camera")

    def project(self, points_camera) -> np.ndarray:
        """Pixels (..., 2) as (u, v) of points (..., 3) given in the camera frame [m], through the lens distortion."""
        p = np.asarray(points_camera, dtype=float)
        if self.distorted:
            xy = distort(p[..., :2] / p[..., 2:3], self.distortion)
            p = np.concatenate([xy, np.ones_like(xy[..., :1])], axis=-1)
        uvw = p @ self.K.T
        return uvw[..., :2] / uvw[..., 2:3]

    def normalized(self, uv) -> np.ndarray:
        """Undistorted normalized coordinates (..., 2) = (X / Z, Y / Z) of pixels (..., 2).

        Raises :class:`~omniloc.geometry.distortion.DistortionError` for a pixel
        outside the range where the lens model can be inverted.
        """
        uv = np.asarray(uv, dtype=float)
        x = (uv[..., 0] - self.K[0, 2]) / self.K[0, 0]
        y = (uv[..., 1] - self.K[1, 2]) / self.K[1, 1]
        xy = np.stack([x, y], axis=-1)
        return undistort(xy, self.distortion) if self.distorted else xy

    def back_project(self, uv, depth) -> np.ndarray:
        """Camera-frame points (..., 3) [m] of pixels (..., 2) at planar depth (Z) [m], through the lens distortion."""
        xy = self.normalized(uv)
        depth = np.asarray(depth, dtype=float)
        return np.stack([xy[..., 0] * depth, xy[..., 1] * depth, depth * np.ones_like(xy[..., 0])], axis=-1)
