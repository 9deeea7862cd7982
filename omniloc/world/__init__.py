"""The world: room, beacon map, camera and robot parameters, world files; coverage and layout.

``model`` holds the dataclasses and the TOML/JSON world files (imported here);
``coverage`` (which beacons a pose sees) and ``layout`` (proposing a ceiling
layout) are imported on use, since they pull in numerical code.
"""

from .model import (
    COLOUR_NAMES,
    DEFAULT_RADII,
    Beacon,
    CameraParams,
    RobotParams,
    Room,
    World,
    WorldError,
    code_reuse_spacing,
    default_world,
    is_valid_code,
    load_world,
    valid_codes,
    world_from_dict,
    world_to_dict,
    world_to_toml,
)

__all__ = [
    "COLOUR_NAMES",
    "DEFAULT_RADII",
    "Beacon",
    "CameraParams",
    "RobotParams",
    "Room",
    "World",
    "WorldError",
    "code_reuse_spacing",
    "default_world",
    "is_valid_code",
    "load_world",
    "valid_codes",
    "world_from_dict",
    "world_to_dict",
    "world_to_toml",
]
