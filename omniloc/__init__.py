"""omniloc: design and test ceiling-beacon localization for an omni-wheel robot with an RGB-D camera.

Packages, in the order data flows through them (``docs/architecture.md``):
``omniloc.world`` (world files, coverage, layout), ``omniloc.geometry`` (poses,
camera model), ``omniloc.render``, ``omniloc.vision``, ``omniloc.localize``,
``omniloc.control``, ``omniloc.sim``, ``omniloc.io``, ``omniloc.cli``.
The names below are imported lazily, so ``import omniloc`` stays fast and a
command pays only for what it uses.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    "World": "world.model",
    "Beacon": "world.model",
    "Room": "world.model",
    "CameraParams": "world.model",
    "RobotParams": "world.model",
    "WorldError": "world.model",
    "default_world": "world.model",
    "load_world": "world.model",
    "valid_codes": "world.model",
    "code_reuse_spacing": "world.model",
    "EvalConfig": "sim.evaluate",
    "Evaluation": "sim.evaluate",
    "propose_layout": "world.layout",
    "LayoutConfig": "world.layout",
    "Layout": "world.layout",
    "run_sweep": "sim.sweep",
    "simulate": "sim.simulation",
    "SimConfig": "sim.simulation",
    "SimResult": "sim.simulation",
    "Sweep": "sim.sweep",
    "Camera": "geometry.camera",
    "Frame": "render.renderer",
    "NoiseProfile": "render.noise",
    "detect": "vision.detect",
    "find_blobs": "vision.blobs",
    "Detection": "vision.detection",
    "trilaterate": "localize.trilateration",
    "multilaterate": "localize.trilateration",
    "dop": "localize.trilateration",
    "DegenerateGeometryError": "localize.trilateration",
    "estimate_pose": "localize.estimate",
    "PoseFix": "localize.estimate",
    "LocalizerConfig": "localize.estimate",
    "multilaterate_with_covariance": "localize.trilateration",
}

__all__ = sorted(_EXPORTS)


def _import_on_use(package: str, namespace: dict, homes: dict, name: str):
    """The attribute ``name`` of ``package`` from its module ``homes[name]`` (relative to it),
    imported now and kept in ``namespace`` (the package's globals) for the next lookup;
    AttributeError for a name ``homes`` lacks. The ``__getattr__`` of this package and of the
    subpackages that import their compiled modules on use."""
    module = homes.get(name)
    if module is None:
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{package}.{module}"), name)
    namespace[name] = value
    return value


def __getattr__(name):
    return _import_on_use(__name__, globals(), _EXPORTS, name)


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
