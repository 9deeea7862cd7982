"""Camera model and the ray-cast renderer of RGB and depth frames."""

from ..geometry.camera import Camera, intrinsics, mount_transform
from .noise import NONE, REALISTIC, NoiseProfile
from .renderer import Frame, render

__all__ = ["Camera", "intrinsics", "mount_transform", "render", "Frame", "NoiseProfile", "NONE", "REALISTIC"]
