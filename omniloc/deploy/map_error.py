"""The believed map: beacon positions as a robot's map holds them, not as they are.

A map made with a tape measure is off by 10-30 mm per beacon; a surveyed map
by a millimetre or so. :func:`believed_map` gives the map the localizer uses:
the true world, or a map read from a file, with an optional random error per
beacon and axis drawn from the run's seed. The renderer always uses the true
world; only the localizer sees the believed one.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import InputError
from ..world.model import World

__all__ = ["MapError", "perturb_map", "believed_map", "map_rng", "localizer_config"]

# The spawn key of the map-error stream under a run's seed: distinct from the
# simulation's streams (keys (0,), (1,)) and from the evaluation's per-frame
# streams (keys of length 2), so adding a map error changes no other draw.
_MAP_STREAM = 0x6D6170  # "map"


class MapError(InputError):
    """A believed map that cannot stand in for the world (bad sigma, or a map of another room)."""


def map_rng(seed: int) -> np.random.Generator:
    """The generator of a run's map error: a function of ``seed`` only."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(_MAP_STREAM,)))


def _check_sigma(sigma_m) -> float:
    try:
        s = float(sigma_m)
    except (TypeError, ValueError):
        raise MapError(f"map error: expected a standard deviation in metres, got {sigma_m!r}") from None
    if not (math.isfinite(s) and 0 <= s <= 1.0):
        raise MapError(f"map error: the standard deviation must be in [0, 1] m, got {sigma_m!r}")
    return s


def perturb_map(world: World, sigma_m: float, rng: np.random.Generator) -> World:
    """A copy of ``world`` whose beacons are moved by N(0, sigma_m) along x and y each.

    Parameters
    ----------
    world : World
        The map to perturb.
    sigma_m : float
        Standard deviation of the error per beacon and axis [m], in [0, 1].
    rng : numpy.random.Generator
        Source of the errors (two draws per beacon, in map order).

    Returns
    -------
    World
        Same room, codes, radii, camera and robot; a beacon the error would push
        past the ceiling's edge is kept just inside it (the renderer would not
        draw it there either).

    Raises
    ------
    MapError
        When ``sigma_m`` is not a finite number in [0, 1] m.
    """
    s = _check_sigma(sigma_m)
    if s == 0:
        return world
    err = rng.normal(0.0, s, size=(len(world.beacons), 2))
    room = world.room
    beacons = []
    for b, (dx, dy) in zip(world.beacons, err):
        lx, ly = room.length / 2 - b.outer_radius, room.width / 2 - b.outer_radius
        beacons.append(replace(b, x=float(np.clip(b.x + dx, -lx, lx)), y=float(np.clip(b.y + dy, -ly, ly))))
    return replace(world, beacons=tuple(beacons))


def believed_map(world: World, sigma_m: float = 0.0, seed: int = 0, map_world: World | None = None) -> World:
    """The map the localizer uses in a run: ``map_world`` (or ``world``), plus a seeded error.

    Parameters
    ----------
    world : World
        The true world (what the camera sees).
    sigma_m : float
        Per-axis standard deviation of each beacon's believed position [m];
        0 (default) adds none.
    seed : int
        Seed of the run; the error is drawn from :func:`map_rng` of it.
    map_world : World, optional
        A believed map read from a file; its room must match the true one's
        length and width (the ceiling height may differ: it is part of what a
        survey measures).

    Returns
    -------
    World
        The believed map; ``world`` itself when there is no map and no error.

    Raises
    ------
    MapError
        For a bad ``sigma_m`` or a map of a room of another size.
    """
    s = _check_sigma(sigma_m)
    base = world if map_world is None else map_world
    if map_world is not None:
        check_same_room(world, map_world)
    return perturb_map(base, s, map_rng(seed)) if s > 0 else base


def check_same_room(world: World, map_world: World) -> None:
    """MapError unless ``map_world``'s room has ``world``'s length and width [m] (within 1 um):
    a believed map describes the same room. Cheap, so commands check it with their other inputs."""
    a, b = world.room, map_world.room
    if not (math.isclose(a.length, b.length, abs_tol=1e-6) and math.isclose(a.width, b.width, abs_tol=1e-6)):
        raise MapError(
            f"map: its room is {b.length:g} x {b.width:g} m but the world's is {a.length:g} x {a.width:g} m; "
            "a believed map must describe the same room"
        )


def localizer_config(sigma_m: float):
    """The :class:`~omniloc.localize.estimate.LocalizerConfig` for a map known to be off by ``sigma_m``.

    A beacon of such a map lies up to about 3.7 ``sigma_m`` (99.9 %) from
    where the others put it, so the outlier threshold is widened to
    ``5 * sqrt(2) * sigma_m`` when that exceeds the default; None (the
    default configuration) for an exact map.

    Parameters
    ----------
    sigma_m : float
        Per-axis standard deviation of the map's beacon positions [m].
    """
    from ..localize.estimate import LocalizerConfig

    s = _check_sigma(sigma_m)
    threshold = 5 * math.sqrt(2) * s
    default = LocalizerConfig()
    return None if threshold <= default.outlier_threshold else replace(default, outlier_threshold=threshold)
