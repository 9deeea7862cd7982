"""omniloc: design and test ceiling-beacon localization for an omni-wheel robot with an RGB-D camera.

Subpackages: ``omniloc.render`` (camera model, ``render``), ``omniloc.vision`` (``detect``),
``omniloc.control`` (kinematics, motors, controllers); ``omniloc.coverage`` (visibility).
The names below are imported lazily, so ``import omniloc`` stays fast and a
command pays only for what it uses.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    "World": "world",
    "Beacon": "world",
    "Room": "world",
    "CameraParams": "world",
    "RobotParams": "world",
    "WorldError": "world",
    "default_world": "world",
    "load_world": "world",
    "valid_codes": "world",
    "Camera": "render.camera",
    "Frame": "render.renderer",
    "detect": "vision.detect",
    "Detection": "vision.detection",
    "trilaterate": "trilateration",
    "multilaterate": "trilateration",
    "dop": "trilateration",
    "DegenerateGeometryError": "trilateration",
    "estimate_pose": "localization",
    "PoseFix": "localization",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'omniloc' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"omniloc.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
