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

import numba
import numpy as np

from .._jit import threads_pay
from ..errors import InputError
from ..world.model import CameraParams, World
from . import _kernels, effects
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
#: Row sets of a threaded frame (see "row sets" in _kernels).
_ROW_CHUNKS = 8
#: Frames of at least this many pixels use numba's threads by default with any threading
#: layer; smaller ones only with TBB, where a busy machine cannot make the frame wait for a
#: descheduled thread (see omniloc._jit), and not below THREADS_MIN_PIXELS, where waking
#: the threads costs more than they save.
PARALLEL_MIN_PIXELS = 2_000_000
THREADS_MIN_PIXELS = 65_536
#: Worlds with more beacons than this hand the kernels only those that can be in view: the ones
#: within the camera footprint's reach of the robot, found in the world's uniform grid
#: (omniloc.world.coverage.beacon_grid), so a frame's cost does not grow with the beacons out of view.
CULL_MIN_BEACONS = 32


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
    """Scene arrays, room box (lo, hi), the default camera and the object table of a world."""
    room = world.room
    lo = np.array([-room.length / 2, -room.width / 2, 0.0])
    hi = np.array([room.length / 2, room.width / 2, room.height])
    lo.setflags(write=False)
    hi.setflags(write=False)
    return _build_scene(world.beacons), lo, hi, _default_camera(world.camera), _object_table(world)


_SHAPE_CODES = {"rect": 0, "disk": 1, "cylinder": 2, "box": 3}  # _lens.SHAPE_*


def _object_table(world: World) -> np.ndarray:
    """(N, 13) float rows of the world's ceiling objects in the layout of _lens.O_* (read-only)."""
    rows = []
    for o in world.objects:
        a = math.radians(o.angle_deg)
        z0 = world.room.height - o.drop
        if o.shape == "disk":
            hl = hw = o.size[0] / 2
        elif o.shape == "cylinder":
            hl, hw = o.size[0] / 2, o.size[1] / 2
        else:
            hl, hw = o.size[0] / 2, o.size[1] / 2
        rows.append([_SHAPE_CODES[o.shape], o.x, o.y, math.cos(a), math.sin(a), hl, hw, z0, z0 + o.thickness,
                     *o.colour, 1.0 if o.kind == "lamp" else 0.0])
    table = np.array(rows, dtype=float).reshape(len(rows), 13)
    table.setflags(write=False)
    return table


def _lens_constants(camera: Camera) -> tuple:
    """(LensRays, extent) of a camera: extent = (largest undistorted radius, x0, x1, y0, y1 of the image's
    undistorted bounding box) over the pixel corners."""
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
    x, y = rays.corners[..., 0], rays.corners[..., 1]
    return rays, (r_max, float(x.min()), float(x.max()), float(y.min()), float(y.max()))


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
_NO_BLUR = np.zeros(1)  # the sub-frame times of a frame without motion blur
for _a in (_NO_TABLE, _CEILING, _NO_BLUR):
    _a.setflags(write=False)


def _check_pose(pose, world: World) -> np.ndarray:
    try:
        x, y, th = (float(v) for v in pose)
    except (TypeError, ValueError):
        raise InputError(f"pose: expected (x, y, theta) [m, m, rad], got {pose!r}") from None
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        raise InputError(f"pose: every value must be finite, got {[x, y, th]}")
    room = world.room
    if not room.contains(x, y):
        raise InputError(
            f"pose: ({x:g}, {y:g}) m is outside the {room.length:g} x {room.width:g} m room "
            f"(|x| <= {room.length / 2:g}, |y| <= {room.width / 2:g})"
        )
    return np.array([x, y, th])


def _noise_vector(profile: NoiseProfile, camera: Camera, rng, time_s=None) -> tuple[np.ndarray, np.uint64]:
    """Kernel parameters of a noise profile (see _kernels.N_*) and the per-frame key.

    Draws the key and the gradient's direction from ``rng``, then (only when the
    profile drifts) the white balance and exposure (effects.drift_gains).
    """
    if not isinstance(rng, np.random.Generator):
        raise InputError(
            f"rng: noise {profile.name!r} needs a numpy.random.Generator "
            f"(e.g. numpy.random.default_rng(0)), got {rng!r}"
        )
    key = rng.integers(0, 2**63, dtype=np.int64)
    phi = 2.0 * math.pi * rng.random()  # the same draw as rng.uniform(0, 2 pi), in half the time
    base, gradient = _noise_base(profile, float(camera.K[0, 2]), float(camera.K[1, 2]), camera.width, camera.height)
    n = base.copy()
    n[_kernels.N_GX] = gradient * math.cos(phi)
    n[_kernels.N_GY] = gradient * math.sin(phi)
    if profile.wb_gain_sd or profile.exposure_sd:
        exposure, wb = effects.drift_gains(profile, rng, time_s)
        n[_kernels.N_GAIN] *= exposure
        n[_kernels.N_WB_R], n[_kernels.N_WB_G], n[_kernels.N_WB_B] = wb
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
    n[_kernels.N_WB_R] = n[_kernels.N_WB_G] = n[_kernels.N_WB_B] = 1.0
    n.setflags(write=False)
    return n, profile.gradient / rho


@lru_cache(maxsize=16)
def _dropout_threshold(fraction: float) -> float:
    """Table value below which a depth pixel is dropped, so that ``fraction`` of them are."""
    from statistics import NormalDist  # (only noisy profiles need it: kept out of the import)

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


def render(world: World, pose, noise="none", rng=None, camera: Camera | None = None, parallel=None,
           time_s=None, velocity=None) -> Frame:
    """Render the RGB image and planar depth the robot's camera sees at ``pose``.

    Parameters
    ----------
    world : World
        Room, beacons and (unless ``camera`` is given) camera parameters.
    pose : array_like (3,)
        Robot pose (x, y, theta) [m, m, rad]; (x, y) must lie inside the room.
    noise : {"none", "realistic", "harsh"} or NoiseProfile
        Camera model, see :mod:`omniloc.render.noise` and, for the effects a
        profile may switch on (white balance and exposure drift, motion blur,
        JPEG, stereo depth holes and flying pixels), :mod:`omniloc.render.effects`.
        "none" gives exact colours and exact depth.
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
    time_s : float, optional
        Time of the frame [s]: white balance and exposure follow the profile's
        drift path at this time (same seed and time, same gains). Without it
        each frame draws its own from ``rng``.
    velocity : array_like (3,), optional
        The robot's body twist (vx, vy, omega) [m/s, m/s, rad/s] during the
        exposure, for the profile's motion blur (``exposure_time_s``).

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
    p, camera, arrays = _check_inputs(world, pose, camera)
    T, M = _camera_in_room(world, camera, p)
    (templates, ceiling, colours), (noise_vec, key, table) = _sensor(profile, camera, rng, time_s, arrays[3])
    threads = _use_threads(camera.width * camera.height, parallel)
    offsets = _blur_offsets(profile, velocity, camera, world, T[2, 3])
    centres, radii, rings, _, outer = arrays[:5]
    if len(centres) > CULL_MIN_BEACONS:
        motion = (0.0, 0.0, 0.0) if len(offsets) == 1 else (*_check_velocity(velocity), float(np.ptp(offsets)))
        centres, radii, rings, colours, outer = _in_reach(world, camera, p, (centres, radii, rings, colours, outer),
                                                          motion)
    lo, hi, objects = arrays[5:]
    scene = (templates, ceiling, centres, radii, rings, colours, outer, lo, hi, objects)
    if len(offsets) > 1:
        rgb, depth = _motion_blurred(camera, world, p, velocity, offsets, scene, threads)
        _kernels._noise_image(rgb, depth, noise_vec, key, table)
    else:
        rgb, depth = _draw(camera, world, T, M, scene, (noise_vec, key, table), threads)
    if profile.has_effects:
        rgb, depth = _after_effects(profile, rgb, depth, rng)
    for a in (rgb, depth, p, T):
        a.setflags(write=False)
    return Frame(rgb=rgb, depth=depth, camera=camera, pose=p, T_world_camera=T)


def _check_inputs(world, pose, camera) -> tuple:
    """(pose (3,), camera, (centres, radii, rings, colours, outer, lo, hi, objects)) of render's checked input."""
    if not isinstance(world, World):
        raise InputError(f"world: expected an omniloc World, got {type(world).__name__}")
    p = _check_pose(pose, world)
    (centres, radii, rings, colours, outer), lo, hi, default_camera, objects = _scene_of(world)
    if camera is None:
        camera = default_camera
    elif not isinstance(camera, Camera):
        raise InputError(f"camera: expected an omniloc Camera or None, got {type(camera).__name__}")
    if camera.T_robot_camera is None:
        raise InputError(
            "camera: rendering needs the camera's mount T_robot_camera, which this camera does not have; "
            "give it with camera.with_mount(T), e.g. Camera.from_params(world.camera).T_robot_camera"
        )
    return p, camera, (centres, radii, rings, colours, outer, lo, hi, objects)


def _camera_pose(camera, pose) -> tuple[np.ndarray, np.ndarray]:
    """(T_world_camera (4, 4), M = R_world_camera @ inv(K)) of ``camera`` at robot pose ``pose``."""
    T = np.zeros((4, 4))
    M = np.zeros((3, 3))
    _kernels._camera_pose(pose, camera.T_robot_camera, _camera_of(camera)[1], T, M)
    return T, M


def _camera_in_room(world, camera, p) -> tuple[np.ndarray, np.ndarray]:
    """(T_world_camera (4, 4), M = R_world_camera @ inv(K)) at robot pose ``p``; the optical centre must be in the room."""
    T, M = _camera_pose(camera, p)
    room = world.room
    cx, cy, cz = T[0, 3], T[1, 3], T[2, 3]
    if not (abs(cx) < room.length / 2 and abs(cy) < room.width / 2 and 0.0 < cz < room.height):
        raise InputError(
            f"camera: its optical centre ({cx:g}, {cy:g}, {cz:g}) m is not strictly inside the room "
            f"(|x| < {room.length / 2:g}, |y| < {room.width / 2:g}, 0 < z < ceiling at {room.height:g})"
        )
    return T, M


def _reach_of_camera(camera: Camera, ceiling: float) -> float:
    """Largest distance [m] from the robot centre to a ceiling point the camera can see (inf: unbounded)."""
    from ..world.coverage import footprint_reach

    if not camera.distorted:
        return footprint_reach(camera, ceiling)
    # through a lens: the corners of the image's undistorted bounding box bound its footprint
    _, (_, x0, x1, y0, y1) = _lens_of(camera)
    T = camera.T_robot_camera
    h = ceiling - T[2, 3]
    reach = 0.0
    for x in (x0, x1):
        for y in (y0, y1):
            ray = T[:3, :3] @ np.array([x, y, 1.0])
            if not (h > 0 and ray[2] > 1e-12):
                return math.inf
            reach = max(reach, float(np.hypot(*(T[:2, 3] + ray[:2] * (h / ray[2])))))
    return reach


_reach_cache: dict = {}


def _in_reach(world: World, camera: Camera, pose: np.ndarray, arrays: tuple, motion) -> tuple:
    """The beacon arrays restricted (in map order, read-only) to the beacons whose disks can reach into the image.

    ``motion`` = (vx, vy, omega, duration): the robot's twist over the exposure of a
    motion-blurred frame, which widens the reach; (0, 0, 0) otherwise.
    """
    from ..world.coverage import beacon_grid
    from ..world.grid import query_radius

    key = (id(camera), world.room.height)
    hit = _reach_cache.get(key)
    if hit is None or hit[0]() is not camera:
        hit = (weakref.ref(camera), _reach_of_camera(camera, world.room.height))
        _reach_cache[key] = hit
        weakref.finalize(camera, _reach_cache.pop, key, None)
    reach = hit[1]
    if not math.isfinite(reach):
        return arrays
    grid, outer = beacon_grid(world)
    if len(motion) == 4:  # the footprint moves by speed * duration, and turns by omega * duration
        vx, vy, w, duration = motion
        reach += 0.5 * duration * (math.hypot(vx, vy) + abs(w) * reach)
    keep = query_radius(grid, float(pose[0]), float(pose[1]), reach + float(outer.max()))
    out = tuple(np.ascontiguousarray(a[keep]) for a in arrays)
    for a in out:
        a.setflags(write=False)
    return out


def _sensor(profile: NoiseProfile, camera: Camera, rng, time_s, colours) -> tuple:
    """((face templates, ceiling colour, disk colours) after crosstalk, (noise vector, key, deviate table))."""
    templates, ceiling, table = _templates(camera.width), _CEILING, _NO_TABLE
    if profile.is_exact:
        return (templates, ceiling, colours), (_EMPTY, np.uint64(0), table)
    noise_vec, key = _noise_vector(profile, camera, rng, time_s)
    table = normal_table()
    if table.shape[0] < 10 * camera.width:
        table = normal_table(16 * camera.width)
    if profile.crosstalk:
        templates, ceiling = _palette(camera.width, profile.crosstalk)
        colours = _crosstalk_colours(colours, profile.crosstalk)
    return (templates, ceiling, colours), (noise_vec, key, table)


def _draw(camera, world, T, M, scene, noise, threads) -> tuple[np.ndarray, np.ndarray]:
    """A new (rgb, depth) pair rendered from camera pose T (M = R @ inv(K)), through the lens if it has distortion."""
    rgb = np.empty((camera.height, camera.width, 3), dtype=np.uint8)
    depth = np.empty((camera.height, camera.width), dtype=np.float32)
    if camera.distorted or scene[-1].shape[0]:
        _render_lens(rgb, depth, camera, world, T, scene, noise, threads)
    else:
        _render_pinhole(rgb, depth, camera, world, T, M, scene, noise, threads)
    return rgb, depth


def _check_velocity(velocity) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in velocity)
    except (TypeError, ValueError):
        raise InputError(f"velocity: expected (vx, vy, omega) [m/s, m/s, rad/s], got {velocity!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise InputError(f"velocity: expected 3 finite numbers (vx, vy, omega) [m/s, m/s, rad/s], got {velocity!r}")
    return v


def _blur_offsets(profile, velocity, camera, world, cz) -> np.ndarray:
    """Sub-frame times of the motion blur (one: no blur)."""
    if velocity is None:
        return _NO_BLUR
    v = _check_velocity(velocity)
    if not profile.exposure_time_s or not any(v):
        return _NO_BLUR
    pixels_per_m = float(camera.K[0, 0]) / max(world.room.height - cz, 1e-3)
    radius = math.hypot(camera.width / 2, camera.height / 2)
    return effects.blur_offsets(v, profile.exposure_time_s, pixels_per_m, radius)


def _motion_blurred(camera, world, pose, velocity, offsets, scene, threads) -> tuple[np.ndarray, np.ndarray]:
    """Clean frame averaged over the sub-frame poses (those inside the room); depth of the middle one."""
    clean = (_EMPTY, np.uint64(0), _NO_TABLE)
    total = np.zeros((camera.height, camera.width, 3))
    count = 0
    depth = None
    for i, q in enumerate(effects.blur_poses(pose, _check_velocity(velocity), offsets)):
        if not world.room.contains(q[0], q[1]):
            continue
        T, M = _camera_pose(camera, q)
        if not 0.0 < T[2, 3] < world.room.height:
            continue
        rgb_i, depth_i = _draw(camera, world, T, M, scene, clean, threads)
        total += rgb_i
        count += 1
        if i == len(offsets) // 2:
            depth = depth_i
    rgb = np.clip(np.rint(total / count), 0, 255).astype(np.uint8)
    return rgb, depth


def _after_effects(profile, rgb, depth, rng) -> tuple[np.ndarray, np.ndarray]:
    """Depth holes, flying pixels and JPEG, in that order, from ``rng`` (see effects)."""
    if profile.depth_holes:
        depth = effects.depth_holes(depth, profile.depth_holes, profile.hole_radius_px, rng)
    if profile.flying_pixels:
        depth = effects.flying_pixels(depth, profile.flying_pixels, rng)
    if profile.jpeg_quality:
        rgb = effects.jpeg_round_trip(rgb, profile.jpeg_quality)
    return np.ascontiguousarray(rgb), np.ascontiguousarray(depth, dtype=np.float32)


def _row_sets(threads: bool) -> tuple:
    """The ``sets`` argument of the row kernels (see "row sets" in _kernels): fresh counters, the
    number of row sets, whether the caller waits for the others' sets (the serial call does;
    numba's threads end together) and the number of calls (one per numba thread)."""
    if threads:
        return np.zeros(2, np.int64), _ROW_CHUNKS, False, min(_ROW_CHUNKS, numba.get_num_threads())
    return np.zeros(2, np.int64), 1, True, 1


def _render_pinhole(rgb, depth, camera, world, T, M, scene, noise, threads) -> None:
    """Fill rgb and depth for a camera without distortion (row runs, see _kernels)."""
    templates, ceiling, centres, radii, rings, colours, outer, lo, hi, _ = scene
    K, _, plain = _camera_of(camera)
    upright = plain and T[2, 0] == 0.0 and T[2, 1] == 0.0 and T[2, 2] > 0.0
    cz = T[2, 3]
    a = world.room.height - cz
    scale = np.array([a / K[0, 0], a / K[1, 1]])
    B = len(centres)
    bbox, centre_px, G = np.zeros((B, 4), np.int64), np.zeros((B, 2)), np.zeros((B, 3, 3))
    _kernels._beacon_setup((bbox, centre_px, G), M, T, (K, (camera.width, camera.height)), world.room.height,
                           centres, outer, _polygon())
    # plain tuples in the named tuples' field order: numba types them faster (see _kernels)
    room = tuple(_kernels.RoomView(M, T, lo, hi, templates))
    beacons = tuple(_kernels.BeaconView(bbox, centre_px, scale, G, upright))
    disks = tuple(_kernels.Disks(radii, rings, colours, ceiling))
    noise_in = tuple(_kernels.NoiseInput(*noise))
    if threads:
        _kernels._render_parallel(_row_sets(True), rgb, depth, room, beacons, disks, noise_in)
    else:
        _kernels._render_rows(_row_sets(False), rgb, depth, room, beacons, disks, noise_in)


def _render_lens(rgb, depth, camera, world, T, scene, noise, threads) -> None:
    """Fill rgb and depth one ray per pixel, through the lens distortion and with the ceiling objects (see _lens)."""
    from . import _lens

    templates, ceiling, centres, radii, rings, colours, outer, lo, hi, objects = scene
    rays, extent = _lens_of(camera)
    R = np.ascontiguousarray(T[:3, :3])
    c = np.ascontiguousarray(T[:3, 3])
    cam = tuple(_lens.LensCamera(camera.K, camera.distortion, extent, (camera.width, camera.height)))
    bbox = _lens.beacon_boxes(R, c, world.room.height, centres, outer, cam, _polygon())
    obox = _lens.object_boxes(R, c, objects, cam)
    view = tuple(_lens.LensView(R, c, bbox, obox))
    lens_scene = tuple(_lens.LensScene(lo, hi, templates, centres, radii, rings, colours, ceiling, objects))
    noise_in = tuple(_kernels.NoiseInput(*noise))
    if threads:
        _lens.render_parallel(_row_sets(True), rgb, depth, view, lens_scene, tuple(rays), noise_in)
    else:
        _lens.render_rows(_row_sets(False), rgb, depth, view, lens_scene, tuple(rays), noise_in)
