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
    "code_reuse_spacing": "world",
    "EvalConfig": "evaluate",
    "Evaluation": "evaluate",
    "propose_layout": "layout",
    "LayoutConfig": "layout",
    "Layout": "layout",
    "run_sweep": "sweep",
    "simulate": "simulation",
    "SimConfig": "simulation",
    "SimResult": "simulation",
    "Sweep": "sweep",
    "Camera": "render.camera",
    "Frame": "render.renderer",
    "NoiseProfile": "render.noise",
    "detect": "vision.detect",
    "find_blobs": "vision.blobs",
    "Detection": "vision.detection",
    "trilaterate": "trilateration",
    "multilaterate": "trilateration",
    "dop": "trilateration",
    "DegenerateGeometryError": "trilateration",
    "estimate_pose": "localization",
    "PoseFix": "localization",
    "LocalizerConfig": "localization",
    "multilaterate_with_covariance": "trilateration",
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
