"""Camera model and the ray-cast renderer of RGB and depth frames.

``render`` and ``Frame`` come from :mod:`omniloc.render.renderer`, imported on first use: the
noise profiles (:mod:`omniloc.render.noise`) are read by commands before anything compiles,
and importing the renderer imports numba (about a third of a second).
"""

from ..geometry.camera import Camera, intrinsics, mount_transform
from .noise import NONE, REALISTIC, NoiseProfile

__all__ = ["Camera", "intrinsics", "mount_transform", "render", "Frame", "NoiseProfile", "NONE", "REALISTIC"]


def __getattr__(name):
    if name not in ("render", "Frame"):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from . import renderer

    value = getattr(renderer, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
