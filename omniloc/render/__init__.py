"""Camera model and the ray-cast renderer of RGB and depth frames."""

from .camera import Camera, intrinsics, mount_transform

__all__ = ["Camera", "intrinsics", "mount_transform"]
