"""Ray-cast RGB-D frames of the room and its ceiling beacons.

:func:`render` validates its input and prepares small per-frame arrays; the
work is done by the numba kernels in :mod:`omniloc.render._kernels`, one ray
per pixel centre (depth, surface) plus exact disk-edge coverage for the pixels
a beacon edge crosses, so blob centres stay unbiased to a small fraction of a
pixel. The pixel-centre ray decides the surface and the depth; on the ceiling
the colour is the disks' coverage of the pixel's footprint. Surfaces: the ceiling is a light neutral grey, the walls and the floor
darker greys, the beacon disks pure red (255, 0, 0), green (0, 255, 0) and blue
(0, 0, 255). Noise: see :mod:`omniloc.render.noise`.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from functools import lru_cache
from statistics import NormalDist

import numba
import numpy as np

from .._jit import threads_pay
from ..errors import InputError
from ..world.model import CameraParams, World
from . import _kernels
from ..geometry.camera import Camera
from .noise import NoiseProfile, apply_crosstalk, noise_profile, normal_table

__all__ = ["Frame", "render", "CEILING_RGB", "FLOOR_RGB", "END_WALL_RGB", "SIDE_WALL_RGB", "DISK_RGB"]

#: Surface colours (8-bit RGB) with noise "none".
CEILING_RGB = (220, 220, 220)
FLOOR_RGB = (110, 110, 110)
END_WALL_RGB = (150, 150, 150)  # the walls x = +-length / 2
SIDE_WALL_RGB = (170, 170, 170)  # the walls y = +-width / 2
#: Disk colour by code digit: 1 red, 2 green, 3 blue.
DISK_RGB = {1: (255, 0, 0), 2: (0, 255, 0), 3: (0, 0, 255)}

_POLYGON_SIDES = 32
_ROW_CHUNKS = 8
#: Frames of at least this many pixels use numba's threads by default with any threading
#: layer; smaller ones only with TBB, where a busy machine cannot make the frame wait for a
#: descheduled thread (see omniloc._jit), and not below THREADS_MIN_PIXELS, where waking
#: the threads costs more than they save.
PARALLEL_MIN_PIXELS = 2_000_000
THREADS_MIN_PIXELS = 65_536


@dataclass(frozen=True, eq=False)
class Frame:
    """One rendered RGB-D frame.

    Attributes
    ----------
    rgb : ndarray (H, W, 3) uint8
        Colour image, RGB order, C-contiguous, read-only.
    depth : ndarray (H, W) float32
        Planar depth along the camera z axis [m], 0 where invalid; read-only.
    camera : Camera
        The camera that took the frame (intrinsics, mount, depth scale).
    pose : ndarray (3,)
        Robot pose (x, y, theta) [m, m, rad].
    T_world_camera : ndarray (4, 4)
        Pose of the camera in the world [m].
    """

    rgb: np.ndarray
    depth: np.ndarray
    camera: Camera
    pose: np.ndarray
    T_world_camera: np.ndarray


@lru_cache(maxsize=16)
def _default_camera(params: CameraParams) -> Camera:
    return Camera.from_params(params)


def _build_scene(beacons: tuple) -> tuple:
    """Beacon arrays: centres (B, 2), radii (B, R), rings (B,), disk colours (B, R, 3), outer radii (B,)."""
    B = len(beacons)
    nr = max((len(b.radii) for b in beacons), default=1)
    centres = np.array([[b.x, b.y] for b in beacons], dtype=float).reshape(B, 2)
    radii = np.zeros((B, nr))
    rings = np.zeros(B, dtype=np.int64)
    colours = np.zeros((B, nr, 3), dtype=np.uint8)
    for i, b in enumerate(beacons):
        rings[i] = len(b.radii)
        radii[i, : len(b.radii)] = b.radii
        for k, digit in enumerate(b.colours):
            colours[i, k] = DISK_RGB[digit]
    out = (centres, radii, rings, colours, np.ascontiguousarray(radii[:, 0]))
    for a in out:
        a.setflags(write=False)
    return out


class _IdentityCache:
    """Values computed from immutable objects, looked up by identity (hashing a World is slow).

    An entry lives as long as its object.
    """

    def __init__(self, build):
        self._build = build
        self._entries: dict[int, tuple] = {}

    def __call__(self, obj):
        key = id(obj)
        hit = self._entries.get(key)
        if hit is not None and hit[0]() is obj:
            return hit[1]
        value = self._build(obj)
        self._entries[key] = (weakref.ref(obj), value)
        weakref.finalize(obj, self._entries.pop, key, None)
        return value


def _camera_constants(camera: Camera) -> tuple:
    """(K, inv(K), K is a plain pinhole without skew) of a camera."""
    K = np.ascontiguousarray(camera.K)
    Kinv = np.linalg.inv(K)
    plain = bool(K[0, 1] == 0.0 and K[1, 0] == 0.0 and K[2, 0] == 0.0 and K[2, 1] == 0.0 and K[2, 2] == 1.0)
    Kinv.setflags(write=False)
    return K, Kinv, plain


def _world_constants(world: World) -> tuple:
    """Scene arrays, room box (lo, hi) and the default camera of a world."""
    room = world.room
    lo = np.array([-room.length / 2, -room.width / 2, 0.0])
    hi = np.array([room.length / 2, room.width / 2, room.height])
    lo.setflags(write=False)
    hi.setflags(write=False)
    return _build_scene(world.beacons), lo, hi, _default_camera(world.camera)


def _lens_constants(camera: Camera) -> tuple:
    """(LensRays, largest undistorted radius in the image) of a camera with distortion."""
    from ._lens import lens_rays

    K = camera.K
    if not (K[0, 1] == 0.0 and K[1, 0] == 0.0 and K[2, 0] == 0.0 and K[2, 1] == 0.0 and K[2, 2] == 1.0):
        raise InputError(f"camera: rendering through distortion needs K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "
                         f"got {K.tolist()}")
    rays = lens_rays(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), camera.width, camera.height,
                     camera.distortion)
    bad = np.isnan(rays.corners[..., 0])
    if bad.any():
        v, u = np.argwhere(bad)[0]
        raise InputError(
            f"camera: distortion {list(camera.distortion)} cannot be inverted at pixel corner ({u - 0.5:g}, "
            f"{v - 0.5:g}) of the {camera.width} x {camera.height} image: the lens model folds over inside the "
            "image (see omniloc.geometry.distortion); allowed are lenses that are one-to-one over the whole image"
        )
    for a in rays:
        a.setflags(write=False)
    r_max = float(np.sqrt((rays.corners**2).sum(-1)).max()) * (1.0 + 1e-9)
    return rays, r_max


_scene_of = _IdentityCache(_world_constants)
_lens_of = _IdentityCache(_lens_constants)
_camera_of = _IdentityCache(_camera_constants)
_crosstalk_of = _IdentityCache(lambda colours: {})  # scene colours -> {crosstalk: mixed colours}


_FACES = (END_WALL_RGB, END_WALL_RGB, SIDE_WALL_RGB, SIDE_WALL_RGB, FLOOR_RGB, CEILING_RGB)


def _templates_of(width: int, faces) -> np.ndarray:
    """(6, 3 * width) rows of each face's colour, faces ordered x-, x+, y-, y+, floor, ceiling."""
    t = np.array([np.tile(np.array(f, dtype=np.uint8), width) for f in faces])
    t = np.ascontiguousarray(t)
    t.setflags(write=False)
    return t


@lru_cache(maxsize=8)
def _templates(width: int) -> np.ndarray:
    return _templates_of(width, _FACES)


@lru_cache(maxsize=1)
def _polygon() -> np.ndarray:
    """Unit polygon circumscribing the unit circle."""
    phi = np.linspace(0.0, 2.0 * np.pi, _POLYGON_SIDES, endpoint=False)
    r = 1.0 / math.cos(math.pi / _POLYGON_SIDES) * (1.0 + 1e-9)
    p = np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
    p.setflags(write=False)
    return p


# Every array handed to the kernels is read-only (except the outputs and the per-frame noise
# vector), so every noise profile shares one compiled signature: numba types read-only and
# writable arrays differently, and each signature costs a full compile.
_EMPTY = np.zeros(0)
_NO_TABLE = np.zeros(1, dtype=np.int16)
_CEILING = np.array(CEILING_RGB, dtype=float)
for _a in (_NO_TABLE, _CEILING):
    _a.setflags(write=False)


def _check_pose(pose, world: World) -> np.ndarray:
    try:
        x, y, th = (float(v) for v in pose)
    except (TypeError, ValueError):
        raise ValueError(f"pose: expected (x, y, theta) [m, m, rad], got {pose!r}") from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise ValueError(f"pose: every value must be finite, got {[x, y, th]}")
    room = world.room
    if not room.contains(x, y):
        raise ValueError(
            f"pose: ({x:g}, {y:g}) m is outside the {room.length:g} x {room.width:g} m room "
            f"(|x| <= {room.length / 2:g}, |y| <= {room.width / 2:g})"
        )
    return np.array([x, y, th])


def _noise_vector(profile: NoiseProfile, camera: Camera, rng) -> tuple[np.ndarray, np.uint64]:
    """Kernel parameters of a noise profile (see _kernels.N_*) and the per-frame key."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(
            f"rng: noise {profile.name!r} needs a numpy.random.Generator "
            f"(e.g. numpy.random.default_rng(0)), got {rng!r}"
        )
    key = rng.integers(0, 2**63, dtype=np.int64)
    phi = 2.0 * math.pi * rng.random()  # the same draw as rng.uniform(0, 2 pi), in half the time
    base, gradient = _noise_base(profile, float(camera.K[0, 2]), float(camera.K[1, 2]), camera.width, camera.height)
    n = base.copy()
    n[_kernels.N_GX] = gradient * math.cos(phi)
    n[_kernels.N_GY] = gradient * math.sin(phi)
    return n, np.uint64(key)


@lru_cache(maxsize=16)
def _noise_base(profile: NoiseProfile, cx: float, cy: float, width: int, height: int) -> tuple[np.ndarray, float]:
    """The kernel parameters that do not change from frame to frame, and the gradient per pixel [1/px]."""
    rho = math.hypot(max(cx, width - 1 - cx, 1.0), max(cy, height - 1 - cy, 1.0))
    n = np.zeros(_kernels.N_PARAMS)
    n[_kernels.N_GAIN] = profile.gain
    n[_kernels.N_VIG] = profile.vignetting / rho**2
    n[_kernels.N_CX] = cx
    n[_kernels.N_CY] = cy
    n[_kernels.N_BLACK] = profile.black_level
    n[_kernels.N_SD0] = profile.colour_sd
    n[_kernels.N_SD1] = profile.colour_sd_rel
    n[_kernels.N_DEPTH_K] = profile.depth_sd_coeff
    n[_kernels.N_INVALID] = _dropout_threshold(profile.invalid_fraction)
    n[_kernels.N_QUANTUM] = profile.depth_quantum
    n.setflags(write=False)
    return n, profile.gradient / rho


@lru_cache(maxsize=16)
def _dropout_threshold(fraction: float) -> float:
    """Table value below which a depth pixel is dropped, so that ``fraction`` of them are."""
    return -32768.0 if fraction == 0 else round(NormalDist().inv_cdf(fraction) * _kernels.TABLE_SCALE)


def _crosstalk_colours(colours: np.ndarray, crosstalk: float) -> np.ndarray:
    """Disk colours (B, R, 3) uint8 after the camera's crosstalk, cached per scene array."""
    by_crosstalk = _crosstalk_of(colours)
    mixed = by_crosstalk.get(crosstalk)
    if mixed is None:
        mixed = np.clip(np.rint(apply_crosstalk(colours, crosstalk)), 0, 255).astype(np.uint8)
        mixed.setflags(write=False)
        by_crosstalk[crosstalk] = mixed
    return mixed


@lru_cache(maxsize=8)
def _palette(width: int, crosstalk: float) -> tuple:
    """Face templates and the ceiling colour after the camera's crosstalk."""
    faces = np.clip(np.rint(apply_crosstalk(_FACES, crosstalk)), 0, 255).astype(np.uint8)
    ceiling = faces[5].astype(float)
    ceiling.setflags(write=False)
    return _templates_of(width, faces), ceiling


def _use_threads(pixels: int, parallel) -> bool:
    """Whether to render on numba's threads (see PARALLEL_MIN_PIXELS)."""
    if parallel is None:
        if pixels >= PARALLEL_MIN_PIXELS:
            return numba.get_num_threads() > 1
        return pixels >= THREADS_MIN_PIXELS and threads_pay(None)
    return threads_pay(parallel)


def render(world: World, pose, noise="none", rng=None, camera: Camera | None = None, parallel=None) -> Frame:
    """Render the RGB image and planar depth the robot's camera sees at ``pose``.

    Parameters
    ----------
    world : World
        Room, beacons and (unless ``camera`` is given) camera parameters.
    pose : array_like (3,)
        Robot pose (x, y, theta) [m, m, rad]; (x, y) must lie inside the room.
    noise : {"none", "realistic"} or NoiseProfile
        Camera model, see :mod:`omniloc.render.noise`. "none" gives exact
        colours and exact depth.
    rng : numpy.random.Generator, optional
        Source of the noise; required unless the profile is exact. The same
        Generator state gives the identical frame.
    camera : Camera, optional
        The camera that takes the picture; default ``Camera.from_params(world.camera)``.
        Pass e.g. ``camera.with_tilt((0.5, -0.3))`` to simulate a mounting error.
    parallel : bool, optional
        Render the rows on numba's threads (``numba.set_num_threads``). Default:
        threads when numba's threading layer is TBB (frames of at least
        ``THREADS_MIN_PIXELS`` pixels), otherwise only for frames of at least
        ``PARALLEL_MIN_PIXELS``: OpenMP threads make a small frame wait on a
        busy machine. The frame is the same either way.

    Returns
    -------
    Frame
        ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 [m], the camera,
        the pose and ``T_world_camera``.

    Raises
    ------
    ValueError
        For a non-finite pose or one outside the room, a camera outside the room
        or not below the ceiling, an unknown noise profile, or a missing ``rng``.

    Examples
    --------
    >>> from omniloc.world import default_world
    >>> frame = render(default_world(), (0.0, 0.0, 0.0))
    >>> frame.rgb.shape, frame.depth.dtype
    ((480, 640, 3), dtype('float32'))
    """
    profile = noise_profile(noise)
    if not isinstance(world, World):
        raise ValueError(f"world: expected an omniloc World, got {type(world).__name__}")
    p = _check_pose(pose, world)
    (centres, radii, rings, colours, outer), lo, hi, default_camera = _scene_of(world)
    if camera is None:
        camera = default_camera
    elif not isinstance(camera, Camera):
        raise ValueError(f"camera: expected an omniloc Camera or None, got {type(camera).__name__}")
    if camera.T_robot_camera is None:
        raise InputError(
            "camera: rendering needs the camera's mount T_robot_camera, which this camera does not have; "
            "give it with camera.with_mount(T), e.g. Camera.from_params(world.camera).T_robot_camera"
        )
    _, Kinv, _ = _camera_of(camera)
    T, M = _kernels._camera_pose(p, camera.T_robot_camera, Kinv)
    room = world.room
    cx, cy, cz = T[0, 3], T[1, 3], T[2, 3]
    if not (abs(cx) < room.length / 2 and abs(cy) < room.width / 2 and 0.0 < cz < room.height):
        raise ValueError(
            f"camera: its optical centre ({cx:g}, {cy:g}, {cz:g}) m is not strictly inside the room "
            f"(|x| < {room.length / 2:g}, |y| < {room.width / 2:g}, 0 < z < ceiling at {room.height:g})"
        )
    templates, ceiling, table = _templates(camera.width), _CEILING, _NO_TABLE
    if profile.is_exact:
        noise_vec, key = _EMPTY, np.uint64(0)
    else:
        noise_vec, key = _noise_vector(profile, camera, rng)
        table = normal_table()
        if table.shape[0] < 10 * camera.width:
            table = normal_table(16 * camera.width)
        if profile.crosstalk:
            templates, ceiling = _palette(camera.width, profile.crosstalk)
            colours = _crosstalk_colours(colours, profile.crosstalk)
    rgb = np.empty((camera.height, camera.width, 3), dtype=np.uint8)
    depth = np.empty((camera.height, camera.width), dtype=np.float32)
    threads = _use_threads(camera.width * camera.height, parallel)
    scene = (templates, ceiling, centres, radii, rings, colours, outer, lo, hi)
    if camera.distorted:
        _render_lens(rgb, depth, camera, world, T, scene, (noise_vec, key, table), threads)
    else:
        _render_pinhole(rgb, depth, camera, world, T, M, scene, (noise_vec, key, table), threads)
    rgb.setflags(write=False)
    depth.setflags(write=False)
    p.setflags(write=False)
    T.setflags(write=False)
    return Frame(rgb=rgb, depth=depth, camera=camera, pose=p, T_world_camera=T)


def _render_pinhole(rgb, depth, camera, world, T, M, scene, noise, threads) -> None:
    """Fill rgb and depth for a camera without distortion (row runs, see _kernels)."""
    templates, ceiling, centres, radii, rings, colours, outer, lo, hi = scene
    K, _, plain = _camera_of(camera)
    upright = plain and T[2, 0] == 0.0 and T[2, 1] == 0.0 and T[2, 2] > 0.0
    cz = T[2, 3]
    a = world.room.height - cz
    scale = np.array([a / K[0, 0], a / K[1, 1]])
    R = np.ascontiguousarray(T[:3, :3])
    c = np.ascontiguousarray(T[:3, 3])
    bbox, centre_px, G = _kernels._beacon_setup(
        M, R, c, K, world.room.height, centres, outer, camera.width, camera.height, upright, _polygon(),
    )
    args = (rgb, depth, M, c, lo, hi, templates, upright, bbox, centre_px, scale, G, radii, rings, colours,
            ceiling, *noise)
    if threads:
        _kernels._render_parallel(*args, _ROW_CHUNKS)
    else:
        _kernels._render_rows(0, 1, *args)


def _render_lens(rgb, depth, camera, world, T, scene, noise, threads) -> None:
    """Fill rgb and depth through the camera's lens distortion, one ray per pixel (see _lens)."""
    from . import _lens

    templates, ceiling, centres, radii, rings, colours, outer, lo, hi = scene
    rays, r_max = _lens_of(camera)
    R = np.ascontiguousarray(T[:3, :3])
    c = np.ascontiguousarray(T[:3, 3])
    bbox = _lens.beacon_boxes(R, c, world.room.height, centres, outer, camera.K, camera.distortion, r_max,
                              (camera.width, camera.height), _polygon())
    view = _lens.LensView(R, c, bbox)
    lens_scene = _lens.LensScene(lo, hi, templates, centres, radii, rings, colours, ceiling)
    noise_in = _lens.NoiseInput(*noise)
    if threads:
        _lens.render_parallel(rgb, depth, view, lens_scene, rays, noise_in, _ROW_CHUNKS)
    else:
        _lens.render_rows(0, 1, rgb, depth, view, lens_scene, rays, noise_in)
