"""Camera model and the ray-cast renderer of RGB and depth frames.

``render`` and ``Frame`` come from :mod:`omniloc.render.renderer`, imported on first use: the
noise profiles (:mod:`omniloc.render.noise`) are read by commands before anything compiles,
and importing the renderer imports numba (about a third of a second).
"""

from .. import _import_on_use
from ..geometry.camera import Camera, intrinsics, mount_transform
from .noise import NONE, REALISTIC, NoiseProfile

__all__ = ["Camera", "intrinsics", "mount_transform", "render", "Frame", "NoiseProfile", "NONE", "REALISTIC"]


_ON_USE = {"render": "renderer", "Frame": "renderer"}


def __getattr__(name):
    return _import_on_use(__name__, globals(), _ON_USE, name)


def __dir__():
    return sorted(set(globals()) | set(__all__))
