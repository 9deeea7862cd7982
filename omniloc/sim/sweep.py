"""Sweeps: localization error against one design parameter.

Each parameter maps a value onto a changed world or evaluation setting:

==================  ==========================  ==================================================
name                value                       what changes
==================  ==========================  ==================================================
``depth-noise``     scale (1 = realistic)       realistic noise, depth sd multiplied
``colour-noise``    scale (1 = realistic)       realistic noise, colour sds multiplied
``hfov``            degrees                     ``camera.hfov_deg``
``image-size``      ``WIDTHxHEIGHT`` pixels     ``camera.width``, ``camera.height``
``mount-height``    metres                      ``camera.mount_height``
``ceiling-height``  metres                      ``room.height`` (beacons stay on the ceiling)
``disk-radii``      outer radius [m], or        every beacon's radii (one number scales the
                    ``R1,R2,...`` [m]           current radii to that outer radius)
``tilt``            degrees, or ``ROLL,PITCH``  camera mount error: rendered with
                                                ``Camera.with_tilt``, estimated with the nominal camera
==================  ==========================  ==================================================

A TOML sweep file holds the same: ``param = "hfov"``, ``values = [50, 60, 70]``
and optionally an ``[evaluate]`` table (``grid``, ``headings``, ``margin``,
``trials``, ``noise``, ``method``, ``seed``) and ``world = "FILE.toml"``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

from ..errors import InputError
from ..validate import check_image_size
from .evaluate import EvalConfig, Evaluation, evaluate
from ..world.model import World, WorldError

__all__ = ["PARAMETERS", "SweepFile", "SweepPoint", "Sweep", "parse_value", "apply_parameter", "run_sweep",
           "load_sweep_file"]

#: Sweepable parameters -> what a value means (for help texts and errors).
PARAMETERS = {
    "depth-noise": "depth noise scale (1 = realistic)",
    "colour-noise": "colour noise scale (1 = realistic)",
    "hfov": "horizontal field of view [deg]",
    "image-size": "image size WIDTHxHEIGHT [px]",
    "mount-height": "camera height above the floor [m]",
    "ceiling-height": "ceiling height [m]",
    "disk-radii": "beacon outer radius [m] (or R1,R2,R3)",
    "tilt": "camera tilt error [deg] (roll, or ROLL,PITCH)",
}


def _name(param: str) -> str:
    key = str(param).strip().lower().replace("_", "-")
    key = {"color-noise": "colour-noise", "radii": "disk-radii", "tilt-error": "tilt"}.get(key, key)
    if key not in PARAMETERS:
        raise InputError(f"param: unknown sweep parameter {param!r} (allowed: {', '.join(PARAMETERS)})")
    return key


def _number(text, param: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{param}: value {text!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{param}: value {text!r} is not a finite number")
    return v


def parse_value(param: str, text) -> object:
    """A sweep value from its text (or TOML number/list) for ``param``.

    Returns a float, or a tuple for ``image-size`` (width, height),
    ``disk-radii`` given as a list and ``tilt`` given as roll, pitch.

    Raises
    ------
    ValueError
        Unknown parameter, unparsable or out-of-range value (the message names both).
    """
    param = _name(param)
    if isinstance(text, (list, tuple)):
        parts = [str(p) for p in text]
    elif param == "image-size":
        parts = str(text).lower().replace("x", ",").split(",")
    else:
        parts = str(text).split(",")
    if param == "image-size":
        if len(parts) != 2:
            raise InputError(f"image-size: expected WIDTHxHEIGHT such as 640x480, got {text!r}")
        try:
            if any(len(p.strip()) > 9 for p in parts):
                raise ValueError
            w, h = (int(p) for p in parts)
        except ValueError:
            raise InputError(f"image-size: expected whole pixel counts such as 640x480, got {text!r}") from None
        if w < 8 or h < 8:
            raise InputError(f"image-size: width and height must be >= 8 pixels, got {text!r}")
        check_image_size(w, h, f"image-size {w}x{h}")
        return (w, h)
    values = [_number(p, param) for p in parts]
    if param == "disk-radii":
        if any(v <= 0 for v in values):
            raise InputError(f"disk-radii: radii must be > 0 metres, got {text!r}")
        return values[0] if len(values) == 1 else tuple(values)
    if param == "tilt":
        if len(values) > 2 or any(abs(v) >= 45 for v in values):
            raise InputError(f"tilt: expected ROLL or ROLL,PITCH within +-45 degrees, got {text!r}")
        return (values[0], values[1] if len(values) == 2 else 0.0)
    if len(values) != 1:
        raise InputError(f"{param}: expected one number, got {text!r}")
    v = values[0]
    if param in ("depth-noise", "colour-noise") and v < 0:
        raise InputError(f"{param}: noise scale must be >= 0, got {text!r}")
    if param == "hfov" and not 0 < v < 180:
        raise InputError(f"hfov: must be in (0, 180) degrees, got {text!r}")
    if param in ("mount-height", "ceiling-height") and v <= 0:
        raise InputError(f"{param}: must be > 0 metres, got {text!r}")
    return v


def apply_parameter(world: World, config: EvalConfig, param: str, value) -> tuple[World, EvalConfig]:
    """The world and evaluation settings with ``param`` set to ``value`` (from :func:`parse_value`).

    Raises
    ------
    ValueError
        When the value gives an invalid world (e.g. the camera above the
        ceiling, disks that no longer fit): the message names the parameter.
    """
    param = _name(param)
    cam, room = world.camera, world.room
    try:
        if param == "depth-noise":
            return world, replace(config, noise="realistic", depth_noise_scale=float(value))
        if param == "colour-noise":
            return world, replace(config, noise="realistic", colour_noise_scale=float(value))
        if param == "tilt":
            return world, replace(config, tilt_deg=tuple(value))
        if param == "hfov":
            cam = replace(cam, hfov_deg=float(value))
        elif param == "image-size":
            cam = replace(cam, width=int(value[0]), height=int(value[1]))
        elif param == "mount-height":
            cam = replace(cam, mount_height=float(value))
        elif param == "ceiling-height":
            room = replace(room, height=float(value))
        elif param == "disk-radii":
            beacons = tuple(replace(b, radii=_radii(b, value)) for b in world.beacons)
            return replace(world, beacons=beacons), config
        return replace(world, room=room, camera=cam), config
    except WorldError as exc:
        raise InputError(f"{param} = {format_value(value)}: {exc}") from None


def _radii(beacon, value) -> tuple[float, ...]:
    if isinstance(value, tuple):
        if len(value) != len(beacon.radii):
            raise WorldError(f"beacon {beacon.code} has {len(beacon.radii)} disks, got {len(value)} radii")
        return value
    k = float(value) / beacon.outer_radius
    return tuple(r * k for r in beacon.radii)


def format_value(value) -> str:
    """A sweep value as text: ``640x480``, ``0.2,0.13,0.06``, ``1.5``."""
    if isinstance(value, tuple) and len(value) == 2 and all(isinstance(v, int) for v in value):
        return f"{value[0]}x{value[1]}"
    if isinstance(value, tuple):
        return ",".join(f"{v:g}" for v in value)
    return f"{value:g}"


def axis_value(param: str, value) -> float:
    """The number plotted on the x axis for ``value``: width for image-size, outer radius, tilt magnitude."""
    param = _name(param)
    if param == "image-size":
        return float(value[0])
    if param == "disk-radii":
        return float(value[0] if isinstance(value, tuple) else value)
    if param == "tilt":
        return math.hypot(*value)
    return float(value)


@dataclass(frozen=True, eq=False)
class SweepPoint:
    """One value of a sweep and its evaluation."""

    value: object
    evaluation: Evaluation


@dataclass(frozen=True, eq=False)
class Sweep:
    """Error against one parameter.

    Attributes
    ----------
    param : str
        The parameter's name (a key of :data:`PARAMETERS`).
    points : tuple of SweepPoint
        In the order the values were given.
    """

    param: str
    points: tuple[SweepPoint, ...]

    def to_dict(self) -> dict:
        """JSON-ready: ``param``, ``description`` and one summary per value (``value`` as text, ``x``)."""
        return {
            "param": self.param,
            "description": PARAMETERS[self.param],
            "results": [
                {"value": format_value(p.value), "x": axis_value(self.param, p.value), **p.evaluation.summary(),
                 "wall_time_s": p.evaluation.wall_time_s}
                for p in self.points
            ],
        }


def run_sweep(world: World, param: str, values, config: EvalConfig | None = None, workers: int | None = None,
              scheduler=None, progress=None) -> Sweep:
    """Evaluate ``world`` once per value of ``param``.

    Parameters
    ----------
    world : World
        The base world.
    param : str
        A key of :data:`PARAMETERS`.
    values : sequence
        Values as text or as :func:`parse_value` returns them.
    config : EvalConfig, optional
        Grid, noise, trials, method and seed of every evaluation.
    workers, scheduler, progress
        As for :func:`omniloc.evaluate.evaluate`.

    Returns
    -------
    Sweep
    """
    param = _name(param)
    config = config or EvalConfig()
    values = [v if not isinstance(v, str) else parse_value(param, v) for v in values]
    if not values:
        raise InputError(f"values: a sweep of {param} needs at least one value")
    cases = [apply_parameter(world, config, param, v) for v in values]  # all checked before any work
    points = []
    for v, (w, c) in zip(values, cases):
        points.append(SweepPoint(v, evaluate(w, c, workers=workers, scheduler=scheduler, progress=progress)))
    return Sweep(param, tuple(points))


def _check_settings(path: Path, settings: dict) -> None:
    """Check the ``[evaluate]`` table's values as EvalConfig would, naming the file and the key."""
    try:
        EvalConfig(**{("step" if k == "grid" else k): v for k, v in settings.items()})
    except ValueError as exc:
        message = str(exc)
        name = message.split(":")[0]
        key = "grid" if name == "step" else name
        raise InputError(f"{path}: evaluate.{key}{message[len(name):]}") from None


@dataclass(frozen=True)
class SweepFile:
    """A sweep read from TOML: the parameter, its values, evaluation settings and an optional world file."""

    param: str
    values: tuple
    settings: dict
    world: str | None = None


_SETTINGS = {"grid": float, "headings": int, "margin": float, "trials": int, "noise": str, "method": str, "seed": int}


def load_sweep_file(path) -> SweepFile:
    """Read a TOML sweep file (see the module docstring).

    Raises
    ------
    ValueError
        Missing file, bad TOML, unknown keys, bad values; the message names the file and key.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: sweep file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read sweep file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML: {exc}") from None
    unknown = sorted(set(data) - {"param", "values", "evaluate", "world"})
    if unknown:
        raise InputError(f"{path}: {unknown[0]}: unknown key (allowed: evaluate, param, values, world)")
    for key in ("param", "values"):
        if key not in data:
            raise InputError(f"{path}: {key}: missing")
    try:
        param = _name(data["param"])
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
    if not isinstance(data["values"], list) or not data["values"]:
        raise InputError(f"{path}: values: expected a non-empty list, got {data['values']!r}")
    try:
        values = tuple(parse_value(param, v) for v in data["values"])
    except ValueError as exc:
        raise InputError(f"{path}: values: {exc}") from None
    settings = dict(data.get("evaluate", {})) if isinstance(data.get("evaluate", {}), dict) else data["evaluate"]
    if not isinstance(settings, dict):
        raise InputError(f"{path}: evaluate: expected a table, got {settings!r}")
    for key, value in settings.items():
        kind = _SETTINGS.get(key)
        if kind is None:
            raise InputError(f"{path}: evaluate.{key}: unknown key (allowed: {', '.join(sorted(_SETTINGS))})")
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise InputError(f"{path}: evaluate.{key}: expected {kind.__name__}, got {value!r}")
        settings[key] = value
    _check_settings(path, settings)
    world = data.get("world")
    if world is not None and not isinstance(world, str):
        raise InputError(f"{path}: world: expected a file name, got {world!r}")
    if world is not None and not Path(world).is_absolute():
        world = str(path.parent / world)
    return SweepFile(param, values, dict(settings), world)
