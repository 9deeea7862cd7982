"""Geometry shared by every stage: SE(2) poses, rotations and the pinhole camera model.

``se2`` holds planar poses and angle wrapping (the one ``wrap_angle``); ``camera``
holds ``Camera`` (intrinsics, mount, projection). Nothing here compiles a kernel.
"""

from .camera import Camera, intrinsics, mount_transform, rotation_x, rotation_y
from .se2 import apply, compose, integrate_twist, inverse, matrix_to_xyt, pose_to_T, wrap_angle, xyt_to_matrix

__all__ = [
    "Camera",
    "intrinsics",
    "mount_transform",
    "rotation_x",
    "rotation_y",
    "wrap_angle",
    "compose",
    "inverse",
    "apply",
    "integrate_twist",
    "xyt_to_matrix",
    "matrix_to_xyt",
    "pose_to_T",
]
