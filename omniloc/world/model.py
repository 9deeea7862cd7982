"""The world: room, ceiling beacons, camera and robot parameters.

Everything is in SI units (metres, seconds, radians) except the few fields
whose names say otherwise (``hfov_deg``, ``wheel_angles_deg``, ``tilt_deg``).
The room is centred on the origin of the world frame: x along its length,
y across its width, z up from the floor (see docs/conventions.md).
"""

from __future__ import annotations

import itertools
import math
import os
import tomllib
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from ..errors import InputError, InputTypeError

__all__ = [
    "Room",
    "Beacon",
    "CameraParams",
    "RobotParams",
    "World",
    "WorldError",
    "CeilingObject",
    "OBJECT_SHAPES",
    "COLOUR_NAMES",
    "DEFAULT_RADII",
    "RING_RATIO_LIMITS",
    "default_radii",
    "valid_codes",
    "is_valid_code",
    "default_world",
    "load_world",
    "world_from_dict",
    "world_to_dict",
    "world_to_toml",
    "code_reuse_spacing",
]

#: Digit of a code -> colour name. Codes list colours from the largest disk.
COLOUR_NAMES = {"1": "red", "2": "green", "3": "blue"}

#: Default disk radii of a beacon [m], outer ring first (three disks; :func:`default_radii`
#: gives them for any count).
DEFAULT_RADII = (0.20, 0.13, 0.06)

#: Least and greatest ratio of a disk's radius to that of the disk around it. The detector
#: tells a disk from the ring around it by their extents in the image, within
#: ``GroupingParams.ring_ratio`` (0.2 to 0.9); these bounds leave room for pixel rounding.
RING_RATIO_LIMITS = (0.25, 0.85)

# Ring (disk) counts a beacon may have: the one definition that world files,
# ``omniloc layout --rings`` and the detector's default search share. Two disks
# are the fewest the detector can tell from a lone blob; six give 96 codes.
RING_COUNTS = (2, 3, 4, 5, 6)


class WorldError(InputError):
    """A world description (file or arguments) is invalid.

    The message names the file (when there is one), the key path and the value.
    """


def valid_codes(rings: int = 3) -> list[str]:
    """Every valid beacon code with ``rings`` disks, sorted.

    A code is a string of digits 1 (red), 2 (green), 3 (blue), largest disk
    first, with adjacent digits different, so there are ``3 * 2**(rings - 1)``.

    >>> len(valid_codes(3))
    12
    """
    if not isinstance(rings, int) or rings < 1:
        raise InputError(f"rings must be a positive integer, got {rings!r}")
    return [
        "".join(digits)
        for digits in itertools.product("123", repeat=rings)
        if all(a != b for a, b in zip(digits, digits[1:]))
    ]


def is_valid_code(code: object) -> bool:
    """True when ``code`` is a string of digits 1-3 with no two adjacent alike, of a length in ``RING_COUNTS``."""
    return (
        isinstance(code, str)
        and len(code) in RING_COUNTS
        and all(c in COLOUR_NAMES for c in code)
        and all(a != b for a, b in zip(code, code[1:]))
    )


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise WorldError(f"{name}: expected a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:
        raise WorldError(f"{name}: {str(value)[:20]}... ({len(str(value))} digits) is too large a number") from None
    if not math.isfinite(value):
        raise WorldError(f"{name}: expected a finite number, got {value!r}")
    return value


def _positive(name: str, value: float) -> float:
    value = _finite(name, value)
    if value <= 0:
        raise WorldError(f"{name}: must be > 0, got {value!r}")
    return value


def _positive_int(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise WorldError(f"{name}: expected a positive integer, got {value!r}")
    return value


@dataclass(frozen=True)
class Room:
    """A box-shaped room centred on the origin.

    Attributes
    ----------
    length : float
        Extent along the world x axis [m].
    width : float
        Extent along the world y axis [m].
    height : float
        Height of the ceiling above the floor [m].
    """

    length: float = 8.0
    width: float = 3.0
    height: float = 4.0

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _positive(f"room.{f.name}", getattr(self, f.name)))

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """True when floor point (x, y) [m] lies inside the room, ``margin`` [m] from the walls."""
        return abs(x) <= self.length / 2 - margin and abs(y) <= self.width / 2 - margin


def default_radii(rings: int) -> tuple[float, ...]:
    """Disk radii [m] of a beacon of ``rings`` disks, outer first: :data:`DEFAULT_RADII` for
    three, else evenly spaced below 0.20 m (0.2 * (rings - k) / rings for disk k = 0, 1, ...)."""
    if isinstance(rings, bool) or int(rings) != rings or rings < 2:
        raise InputError(f"rings: must be an integer >= 2 (the detector needs two or more disks), got {rings!r}")
    if rings == 3:
        return DEFAULT_RADII
    outer = DEFAULT_RADII[0]
    return tuple(round(outer * (rings - k) / rings, 4) for k in range(int(rings)))


@dataclass(frozen=True)
class Beacon:
    """A ceiling beacon: concentric disks, largest first.

    Attributes
    ----------
    code : str
        Colours from the largest disk to the smallest: 1 red, 2 green, 3 blue.
    x, y : float
        Centre of the disks on the ceiling, world frame [m].
    radii : tuple of float
        Disk radii [m], strictly decreasing, one per digit of ``code``, each disk
        :data:`RING_RATIO_LIMITS` of the one around it; default :func:`default_radii`
        for the code's disk count.
    """

    code: str
    x: float
    y: float
    radii: tuple[float, ...] | None = None

    def __post_init__(self):
        if not is_valid_code(self.code):
            raise WorldError(
                f"beacon code: {self.code!r} is not valid; use {RING_COUNTS[0]} to {RING_COUNTS[-1]} digits "
                "1 (red), 2 (green), 3 (blue), adjacent digits different, e.g. '121'"
            )
        object.__setattr__(self, "x", _finite("beacon x", self.x))
        object.__setattr__(self, "y", _finite("beacon y", self.y))
        if self.radii is None:
            object.__setattr__(self, "radii", default_radii(len(self.code)))
        try:
            radii = tuple(self.radii)
        except TypeError:
            raise WorldError(f"beacon radii: expected a list of numbers, got {self.radii!r}") from None
        radii = tuple(_positive("beacon radii", r) for r in radii)
        if len(radii) != len(self.code):
            raise WorldError(
                f"beacon radii: code {self.code!r} has {len(self.code)} disks but "
                f"{len(radii)} radii were given: {list(radii)}"
            )
        if any(a <= b for a, b in zip(radii, radii[1:])):
            raise WorldError(f"beacon radii: must be strictly decreasing (outer first), got {list(radii)}")
        lo, hi = RING_RATIO_LIMITS
        for k, (a, b) in enumerate(zip(radii, radii[1:]), start=2):
            if not lo <= b / a <= hi:
                raise WorldError(
                    f"beacon radii: disk {k} is {b / a:.3g} of the radius of the disk around it in {list(radii)}; "
                    f"each disk must be {lo:g} to {hi:g} of the one around it for the detector to tell them apart")
        object.__setattr__(self, "radii", radii)

    @property
    def colours(self) -> tuple[int, ...]:
        """Colour index of each disk, largest first: 1 red, 2 green, 3 blue."""
        return tuple(int(c) for c in self.code)

    @property
    def outer_radius(self) -> float:
        """Radius of the largest disk [m]."""
        return self.radii[0]


@dataclass(frozen=True)
class CameraParams:
    """The upward-looking RGB-D camera on the robot.

    Attributes
    ----------
    width, height : int
        Image size [pixels].
    hfov_deg : float
        Horizontal field of view across the image width [degrees], in (0, 180).
    mount_height : float
        Height of the optical centre above the floor [m], directly above the
        robot centre.
    tilt_deg : tuple of float
        Mount error (roll about robot x, pitch about robot y) [degrees];
        (0, 0) looks straight up.
    distortion : tuple of 5 float
        Lens distortion ``[k1, k2, p1, p2, k3]`` in OpenCV's Brown-Conrady
        order (see ``omniloc.geometry.distortion``); zeros: a pinhole lens.
    """

    width: int = 640
    height: int = 480
    hfov_deg: float = 60.0
    mount_height: float = 0.10
    tilt_deg: tuple[float, float] = (0.0, 0.0)
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        self._check_distortion()
        _positive_int("camera.width", self.width)
        _positive_int("camera.height", self.height)
        from ..validate import check_image_size

        try:
            check_image_size(self.width, self.height, "camera.width x camera.height")
        except InputError as exc:
            raise WorldError(str(exc)) from None
        hfov = _finite("camera.hfov_deg", self.hfov_deg)
        if not 0 < hfov < 180:
            raise WorldError(f"camera.hfov_deg: must be in (0, 180) degrees, got {hfov!r}")
        object.__setattr__(self, "hfov_deg", hfov)
        object.__setattr__(self, "mount_height", _positive("camera.mount_height", self.mount_height))
        try:
            tilt = tuple(_finite("camera.tilt_deg", t) for t in self.tilt_deg)
        except TypeError:
            raise WorldError(f"camera.tilt_deg: expected [roll, pitch] in degrees, got {self.tilt_deg!r}") from None
        if len(tilt) != 2 or any(abs(t) >= 45 for t in tilt):
            raise WorldError(f"camera.tilt_deg: expected [roll, pitch], each within +-45 degrees, got {list(tilt)}")
        object.__setattr__(self, "tilt_deg", tilt)

    # --- lens distortion (its own block: [camera] distortion = [k1, k2, p1, p2, k3])
    def _check_distortion(self):
        d = self.distortion
        if isinstance(d, (str, bytes)) or not hasattr(d, "__len__") or len(d) != 5:
            raise WorldError(f"camera.distortion: expected 5 numbers [k1, k2, p1, p2, k3], got {d!r}")
        try:
            values = tuple(_finite("camera.distortion", v) for v in d)
        except TypeError:
            raise WorldError(f"camera.distortion: expected 5 numbers [k1, k2, p1, p2, k3], got {list(d)!r}") from None
        object.__setattr__(self, "distortion", values)


@dataclass(frozen=True)
class RobotParams:
    """The three-wheel omnidirectional robot (paper section 2).

    Attributes
    ----------
    wheel_radius : float
        Omni-wheel radius r [m].
    wheel_distance : float
        Distance l from the robot centre to each wheel [m].
    wheel_angles_deg : tuple of float
        Mounting angle alpha_i of each wheel around the centre, from robot +x [degrees].
    max_wheel_speed : float
        Largest wheel angular speed a command may ask for [rad/s]; faster
        twists are scaled down with their direction kept.
    motor_time_constant : float
        First-order time constant of a wheel motor [s].
    motor_command_limit : float
        Saturation of the motor drive, expressed as the no-load wheel speed it
        would reach [rad/s]; must be at least ``max_wheel_speed``.
    pi_kp : float
        Proportional gain of the wheel speed loop [dimensionless].
    pi_ki : float
        Integral gain of the wheel speed loop [1/s].
    radius : float
        Radius of the robot base [m] (paper: 0.14 m diameter).
    """

    wheel_radius: float = 0.0176
    wheel_distance: float = 0.093
    wheel_angles_deg: tuple[float, float, float] = (0.0, 120.0, 240.0)
    max_wheel_speed: float = 20.0
    motor_time_constant: float = 0.02
    motor_command_limit: float = 25.0
    pi_kp: float = 3.0
    pi_ki: float = 150.0
    radius: float = 0.07

    def __post_init__(self):
        for name in (
            "wheel_radius",
            "wheel_distance",
            "max_wheel_speed",
            "motor_time_constant",
            "motor_command_limit",
            "radius",
        ):
            object.__setattr__(self, name, _positive(f"robot.{name}", getattr(self, name)))
        for name in ("pi_kp", "pi_ki"):
            value = _finite(f"robot.{name}", getattr(self, name))
            if value < 0:
                raise WorldError(f"robot.{name}: must be >= 0, got {value!r}")
            object.__setattr__(self, name, value)
        try:
            angles = tuple(_finite("robot.wheel_angles_deg", a) for a in self.wheel_angles_deg)
        except TypeError:
            raise WorldError(f"robot.wheel_angles_deg: expected three angles, got {self.wheel_angles_deg!r}") from None
        if len(angles) != 3:
            raise WorldError(f"robot.wheel_angles_deg: expected three angles in degrees, got {list(angles)}")
        object.__setattr__(self, "wheel_angles_deg", angles)
        a1, a2, a3 = (math.radians(a) for a in angles)
        # det of the kinematic matrix rows (-sin a, cos a, wheel_distance): zero when two wheels share
        # an angle (three distinct points of a circle are never on one line)
        if abs(self.wheel_distance * (math.sin(a2 - a1) + math.sin(a3 - a2) + math.sin(a1 - a3))) < 1e-12:
            raise WorldError(f"robot.wheel_angles_deg: {list(angles)} gives singular kinematics; "
                             "use three distinct mounting angles such as (0, 120, 240)")
        if self.motor_command_limit < self.max_wheel_speed:
            raise WorldError(
                f"robot.motor_command_limit: must be >= robot.max_wheel_speed ({self.max_wheel_speed}), "
                f"got {self.motor_command_limit}"
            )


@dataclass(frozen=True)
class World:
    """A room, its ceiling beacons, and the robot and camera that move in it."""

    room: Room = field(default_factory=Room)
    beacons: tuple[Beacon, ...] = ()
    camera: CameraParams = field(default_factory=CameraParams)
    robot: RobotParams = field(default_factory=RobotParams)
    objects: tuple = ()  # ceiling clutter: CeilingObject, see [[objects]]

    def __post_init__(self):
        object.__setattr__(self, "beacons", tuple(self.beacons))
        object.__setattr__(self, "objects", tuple(self.objects))
        _check_world(self)
        _check_objects(self)

    def beacon(self, code: str) -> Beacon:
        """The first beacon with ``code``; KeyError when there is none."""
        for b in self.beacons:
            if b.code == code:
                return b
        raise KeyError(f"no beacon with code {code!r} in this world")

    @property
    def codes(self) -> tuple[str, ...]:
        """The beacons' codes, in map order."""
        return tuple(b.code for b in self.beacons)

    @property
    def ring_counts(self) -> tuple[int, ...]:
        """The distinct numbers of disks of this world's beacons, ascending (what a detector must look for)."""
        return tuple(sorted({len(b.code) for b in self.beacons}))


def _check_world(world: World, where: str = "") -> None:
    """Cross-field checks: beacons inside the ceiling, camera below it."""
    room = world.room
    for i, b in enumerate(world.beacons):
        r = b.outer_radius
        if abs(b.x) + r > room.length / 2 or abs(b.y) + r > room.width / 2:
            raise WorldError(
                f"{where}beacons[{i}] (code {b.code}): disks of radius {r} m at ({b.x}, {b.y}) do not fit "
                f"inside the {room.length} x {room.width} m ceiling (|x| <= {room.length / 2 - r:g}, "
                f"|y| <= {room.width / 2 - r:g} allowed)"
            )
    if world.camera.mount_height >= room.height:
        raise WorldError(
            f"{where}camera.mount_height: {world.camera.mount_height} m is not below the ceiling "
            f"(room.height = {room.height} m)"
        )


# --------------------------------------------------------------------------- ceiling clutter ([[objects]])

#: Kinds of ceiling objects and the shapes each may take (the first is the default).
OBJECT_SHAPES = {
    "lamp": ("rect", "disk"),
    "poster": ("rect", "disk"),
    "sign": ("rect", "disk"),
    "pipe": ("cylinder",),
    "duct": ("box",),
}
#: Number of ``size`` values per shape: rect (length, width), disk (diameter,),
#: cylinder (length, diameter), box (length, width, height) [m].
SHAPE_SIZES = {"rect": ("length", "width"), "disk": ("diameter",), "cylinder": ("length", "diameter"),
               "box": ("length", "width", "height")}
# Defaults per kind: colour (8-bit RGB) and drop below the ceiling of the lowest point [m].
_OBJECT_DEFAULTS = {
    "lamp": ((255, 255, 255), 0.03),
    "poster": ((200, 60, 40), 0.0),
    "sign": ((30, 120, 40), 0.25),
    "pipe": ((150, 150, 150), 0.3),
    "duct": ((185, 185, 185), 0.4),
}


@dataclass(frozen=True)
class CeilingObject:
    """Something on or under the ceiling other than a beacon: clutter the camera sees.

    Attributes
    ----------
    kind : {"lamp", "poster", "sign", "pipe", "duct"}
        A lamp is a flat emitting panel that saturates the camera (drawn at full
        white whatever the exposure); posters and signs are flat coloured
        panels; a pipe is a horizontal cylinder, a duct a horizontal box.
    x, y : float
        Centre [m] in the world frame (inside the ceiling).
    size : tuple of float
        [m] rect: (length, width); disk: (diameter,); cylinder: (length, diameter);
        box: (length, width, height). Length runs along ``angle_deg``.
    shape : str
        "rect" or "disk" for flat objects, "cylinder" for pipes, "box" for ducts;
        default the kind's first shape.
    angle_deg : float
        Direction of the length from the world x axis [degrees].
    colour : tuple of 3 int
        8-bit RGB (a lamp's colour is what it looks like when not saturated: unused).
    drop : float
        Distance of the object's lowest point below the ceiling [m]; a flat
        object hangs there, a pipe's or duct's top is ``drop - diameter`` or
        ``drop - height`` below the ceiling (>= 0). 0: on the ceiling (posters).
    """

    kind: str
    x: float
    y: float
    size: tuple
    shape: str = ""
    angle_deg: float = 0.0
    colour: tuple = ()
    drop: float = -1.0

    def __post_init__(self):
        if self.kind not in OBJECT_SHAPES:
            raise WorldError(f"kind: {self.kind!r} is not a ceiling object (allowed: {', '.join(OBJECT_SHAPES)})")
        shapes = OBJECT_SHAPES[self.kind]
        shape = self.shape or shapes[0]
        if shape not in shapes:
            raise WorldError(f"shape: a {self.kind} may be {' or '.join(shapes)}, got {self.shape!r}")
        object.__setattr__(self, "shape", shape)
        object.__setattr__(self, "x", _finite("x", self.x))
        object.__setattr__(self, "y", _finite("y", self.y))
        object.__setattr__(self, "angle_deg", _finite("angle_deg", self.angle_deg))
        names = SHAPE_SIZES[shape]
        try:
            size = tuple(self.size)
        except TypeError:
            raise WorldError(f"size: expected [{', '.join(names)}] in metres, got {self.size!r}") from None
        if len(size) != len(names):
            raise WorldError(f"size: a {shape} takes [{', '.join(names)}] in metres, got {list(size)}")
        object.__setattr__(self, "size", tuple(_positive("size", v) for v in size))
        colour, drop = _OBJECT_DEFAULTS[self.kind]
        colour = self.colour if self.colour != () else colour
        if (isinstance(colour, (str, bytes)) or not hasattr(colour, "__len__") or len(colour) != 3
                or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in colour)):
            raise WorldError(f"colour: expected [r, g, b], each an integer 0-255, got {colour!r}")
        object.__setattr__(self, "colour", tuple(int(c) for c in colour))
        drop = drop if self.drop == -1.0 else _finite("drop", self.drop)
        thickness = self.thickness
        if not drop >= thickness:
            raise WorldError(
                f"drop: the {self.kind}'s lowest point must be at least its thickness ({thickness:g} m) below the "
                f"ceiling (>= 0 for flat objects), got {drop!r}"
            )
        object.__setattr__(self, "drop", float(drop))

    @property
    def thickness(self) -> float:
        """Vertical extent [m]: 0 for flat objects, the diameter of a pipe, the height of a duct."""
        return {"cylinder": self.size[-1], "box": self.size[-1]}.get(self.shape, 0.0)

    @property
    def radius(self) -> float:
        """Radius [m] of the smallest vertical cylinder about (x, y) that holds the object."""
        if self.shape == "disk":
            return self.size[0] / 2
        return math.hypot(self.size[0], self.size[1]) / 2


def _objects_from(raw_objects, where: str) -> tuple:
    """CeilingObjects of the ``[[objects]]`` tables, naming ``objects[i].key`` in every error."""
    if not isinstance(raw_objects, list):
        raise WorldError(f"{where}objects: expected [[objects]] tables, got {raw_objects!r}")
    out = []
    allowed = {f.name for f in fields(CeilingObject)}
    for i, raw in enumerate(raw_objects):
        path = f"objects[{i}]"
        if not isinstance(raw, dict):
            raise WorldError(f"{where}{path}: expected a table, got {raw!r}")
        unknown = sorted(set(raw) - allowed)
        if unknown:
            raise WorldError(f"{where}{path}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(allowed))})")
        for key in ("kind", "x", "y", "size"):
            if key not in raw:
                raise WorldError(f"{where}{path}.{key}: missing")
        for key in ("kind", "shape"):
            if key in raw and not isinstance(raw[key], str):
                raise WorldError(f"{where}{path}.{key}: expected a string, got {raw[key]!r}")
        for key in ("size", "colour"):
            if key in raw and not isinstance(raw[key], (list, tuple)):
                raise WorldError(f"{where}{path}.{key}: expected a list, got {raw[key]!r}")
        try:
            out.append(CeilingObject(**{k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}))
        except WorldError as exc:
            raise WorldError(f"{where}{path}.{exc}") from None
    return tuple(out)


def _check_objects(world, where: str = "") -> None:
    """Objects inside the ceiling and above the camera."""
    room = world.room
    for i, o in enumerate(world.objects):
        if abs(o.x) > room.length / 2 or abs(o.y) > room.width / 2:
            raise WorldError(f"{where}objects[{i}] ({o.kind}): centre ({o.x}, {o.y}) is outside the "
                             f"{room.length} x {room.width} m ceiling")
        if room.height - o.drop <= world.camera.mount_height:
            raise WorldError(f"{where}objects[{i}].drop: the {o.kind}'s lowest point {room.height - o.drop:g} m above "
                             f"the floor is not above the camera ({world.camera.mount_height:g} m)")


def _objects_to_dicts(objects) -> list:
    return [{"kind": o.kind, "shape": o.shape, "x": o.x, "y": o.y, "size": list(o.size), "angle_deg": o.angle_deg,
             "colour": list(o.colour), "drop": o.drop} for o in objects]


# Twelve beacons for the paper's 8 m x 3 m corridor, one of each 3-ring code.
# Every pose at least 0.25 m from the walls sees at least two complete beacons
# at every heading, and 99.6 % of (pose, heading) pairs see three or more
# non-collinear ones (0.1 m grid, 36 headings); three everywhere is impossible
# with twelve beacons and this camera (docs/coverage.md). tests/test_coverage.py
# checks it; benchmarks/layout_default.py is the search that found the positions.
_DEFAULT_BEACONS = (
    ("121", 3.58, 0.09),
    ("123", 2.64, -0.68),
    ("131", 2.95, 0.00),
    ("132", 2.11, 0.49),
    ("212", 1.24, 0.13),
    ("213", 0.18, 0.23),
    ("231", -3.58, -0.09),
    ("232", -2.64, 0.68),
    ("312", -2.95, 0.00),
    ("313", -2.11, -0.49),
    ("321", -1.24, -0.13),
    ("323", -0.18, -0.23),
)


def default_world() -> World:
    """The paper's corridor: 8 m x 3 m, ceiling at 4 m, twelve beacons, default camera and robot."""
    return World(
        room=Room(),
        beacons=tuple(Beacon(code, x, y) for code, x, y in _DEFAULT_BEACONS),
        camera=CameraParams(),
        robot=RobotParams(),
    )


# --------------------------------------------------------------------------- files

_TOP_KEYS = {"room", "beacons", "camera", "robot", "objects"}
_TUPLE_FIELDS = {"radii", "tilt_deg", "wheel_angles_deg", "distortion"}


def _table(cls, data: object, path: str, where: str):
    """Build dataclass ``cls`` from a TOML table, naming ``path`` in every error."""
    if not isinstance(data, dict):
        raise WorldError(f"{where}{path}: expected a table, got {data!r}")
    allowed = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise WorldError(
            f"{where}{path}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(allowed))})"
        )
    kwargs = {}
    for key, value in data.items():
        if key in _TUPLE_FIELDS:
            if not isinstance(value, list):
                raise WorldError(f"{where}{path}.{key}: expected a list of numbers, got {value!r}")
            value = tuple(value)
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except WorldError as exc:
        message = str(exc)
        if message.startswith(f"{path}."):  # already names the key, e.g. "room.length: ..."
            raise WorldError(f"{where}{message}") from None
        raise WorldError(f"{where}{path}: {message}") from None
    except TypeError as exc:  # missing required keys
        missing = [f.name for f in fields(cls) if f.name not in data and f.default is f.default_factory]
        raise WorldError(f"{where}{path}: missing key {missing[0] if missing else '?'} ({exc})") from None


def world_from_dict(data: dict, source: str | None = None) -> World:
    """Build a World from the TOML/JSON structure of docs/conventions.md.

    Parameters
    ----------
    data : dict
        ``{"room": {...}, "beacons": [{...}, ...], "camera": {...}, "robot": {...}}``;
        ``room`` and ``beacons`` are required, the rest optional.
    source : str, optional
        File name put in front of every error message.

    Raises
    ------
    WorldError
        For missing or unknown keys, wrong types, non-finite numbers, invalid codes,
        a code reused closer than :func:`code_reuse_spacing` allows, bad radii,
        beacons outside the ceiling, a camera above it.
    """
    where = f"{source}: " if source else ""
    if not isinstance(data, dict):
        raise WorldError(f"{where}expected a table at the top level, got {type(data).__name__}")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise WorldError(f"{where}{unknown[0]}: unknown key (allowed: beacons, camera, objects, robot, room)")
    for key in ("room", "beacons"):
        if key not in data:
            raise WorldError(f"{where}{key}: missing (a world needs [room] and at least one [[beacons]])")
    room = _table(Room, data["room"], "room", where)
    raw_beacons = data["beacons"]
    if not isinstance(raw_beacons, list) or not raw_beacons:
        raise WorldError(f"{where}beacons: expected one or more [[beacons]] tables, got {raw_beacons!r}")
    beacons = []
    for i, raw in enumerate(raw_beacons):
        path = f"beacons[{i}]"
        if not isinstance(raw, dict):
            raise WorldError(f"{where}{path}: expected a table, got {raw!r}")
        for key in ("code", "x", "y"):
            if key not in raw:
                raise WorldError(f"{where}{path}.{key}: missing")
        if not isinstance(raw["code"], str):
            raise WorldError(f"{where}{path}.code: expected a string such as \"121\", got {raw['code']!r}")
        try:
            beacons.append(_table(Beacon, raw, path, ""))
        except WorldError as exc:
            msg = str(exc)
            # "beacons[i]: beacon x: ..." -> "beacons[i].x: ..."
            msg = msg.replace(f"{path}: beacon code", f"{path}.code").replace(f"{path}: beacon ", f"{path}.")
            raise WorldError(f"{where}{msg}") from None
    camera = _table(CameraParams, data.get("camera", {}), "camera", where)
    _check_code_reuse(beacons, code_reuse_spacing(room, camera), where)
    robot = _table(RobotParams, data.get("robot", {}), "robot", where)
    objects = _objects_from(data.get("objects", []), where)
    try:
        return World(room=room, beacons=tuple(beacons), camera=camera, robot=robot, objects=objects)
    except WorldError as exc:
        raise WorldError(f"{where}{exc}") from None


def _check_code_reuse(beacons, spacing: float, where: str) -> None:
    """Raise WorldError for the first beacon (in file order) whose code an earlier beacon uses
    ``spacing`` plus the larger outer radius or less away; linear in the beacons (spatial grid)."""
    import numpy as np

    from .grid import close_pairs

    if len(beacons) < 2:
        return
    labels = np.unique([b.code for b in beacons], return_inverse=True)[1]
    xy = np.array([[b.x, b.y] for b in beacons])
    outer = np.array([b.outer_radius for b in beacons])
    if math.isfinite(spacing):
        pairs = close_pairs(xy, spacing + outer.max(), labels)
    else:  # the footprint has no bound: a code may not repeat at all
        order = np.lexsort((np.arange(len(labels)), labels))
        same = labels[order[1:]] == labels[order[:-1]]
        pairs = np.sort(np.column_stack([order[:-1][same], order[1:][same]]), axis=1)
    if len(pairs):
        j, i = pairs[:, 0], pairs[:, 1]
        gap = np.hypot(*(xy[i] - xy[j]).T)
        need = spacing + np.maximum(outer[i], outer[j])
        bad = np.flatnonzero(gap <= need)
        if len(bad):
            k = bad[np.lexsort((j[bad], i[bad]))[0]]  # the first offender in file order, its earliest twin
            b = beacons[i[k]]
            raise WorldError(
                f"{where}beacons[{i[k]}].code: {b.code!r} is already used by beacons[{j[k]}] only {gap[k]:.3g} m "
                f"away; a code may repeat only more than {need[k]:.3g} m apart "
                "(camera footprint diagonal on the ceiling plus the outer radius)"
            )


def code_reuse_spacing(room: Room, camera: CameraParams) -> float:
    """Diagonal [m] of the camera's footprint on the ceiling, for the untilted and tilted mount.

    Two beacons with one code whose centres are more than this plus the outer
    radius apart can never be in view together, so a world may reuse the code.
    """
    distance = max(room.height - camera.mount_height, 0.0)
    half_w = math.tan(math.radians(camera.hfov_deg) / 2)
    half_h = half_w * camera.height / camera.width
    tilt = math.radians(math.hypot(*camera.tilt_deg))
    # a tilt widens the footprint; bound it by tilting both half-angles outwards
    a_w, a_h = math.atan(half_w) + tilt, math.atan(half_h) + tilt
    if max(a_w, a_h) >= math.pi / 2:
        return math.inf
    return 2 * distance * math.hypot(math.tan(a_w), math.tan(a_h))


def load_world(path: str | Path) -> World:
    """Read a world file in the TOML format of docs/conventions.md.

    Parameters
    ----------
    path : str or Path
        The ``.toml`` file.

    Raises
    ------
    WorldError
        When the file is missing, is not valid TOML, or describes an invalid
        world; the message names the file, the key path and the value.
    """
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not isinstance(path, (str, os.PathLike)):
        raise InputTypeError(f"path: expected a world file path (str or Path), got {type(path).__name__} {path!r}")
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise WorldError(f"{path}: world file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldError(f"{path}: cannot read world file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(f"{path}: not valid TOML: {exc}") from None
    except ValueError as exc:  # e.g. an integer beyond Python's digit limit
        raise WorldError(f"{path}: not a valid world file: {' '.join(str(exc).split())[:160]}") from None
    return world_from_dict(data, source=str(path))


def world_to_dict(world: World) -> dict:
    """The world as plain data in the shape of the TOML file, every default filled in."""
    return {
        "room": asdict(world.room),
        "beacons": [
            {"code": b.code, "x": b.x, "y": b.y, "radii": list(b.radii)} for b in world.beacons
        ],
        "camera": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(world.camera).items()},
        "robot": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(world.robot).items()},
        **({"objects": _objects_to_dicts(world.objects)} if world.objects else {}),
    }


def world_to_toml(world: World) -> str:
    """The world as TOML text that :func:`load_world` reads back to an equal World."""

    def fmt(v):
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return repr(v)

    d = world_to_dict(world)
    lines = []
    if not any(d["camera"]["distortion"]):  # a pinhole lens: the key is left out, as files without it read
        del d["camera"]["distortion"]
    for table in ("room", "camera", "robot"):
        lines.append(f"[{table}]")
        lines += [f"{k} = {fmt(v)}" for k, v in d[table].items()]
        lines.append("")
    for b in d["beacons"]:
        lines.append("[[beacons]]")
        lines += [f"{k} = {fmt(v)}" for k, v in b.items()]
        lines.append("")
    for o in d.get("objects", []):
        lines.append("[[objects]]")
        lines += [f"{k} = {fmt(v)}" for k, v in o.items()]
        lines.append("")
    return "\n".join(lines)
