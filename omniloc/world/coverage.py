"""Which beacons the camera sees completely, and how well a world covers its room.

A beacon counts as *visible* when its whole outer disk projects inside the
image with a margin of ``border_px`` pixels: that is what the detector needs to
decode it. A set of visible beacons is *non-collinear* when their positions are
spread at least ``min_spread`` metres (RMS) away from their best-fit line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from numba import prange

from .._jit import njit
from ..errors import InputError
from ..geometry.camera import Camera
from ._grid_kernels import radius_into
from .grid import PointGrid, build_grid
from .model import World

__all__ = ["visible_mask", "visible_beacons", "Coverage", "coverage", "pose_grid", "pose_axes", "spread_m",
           "footprint_reach", "beacon_grid", "view_counts", "MAX_POSES"]

_EDGE_SAMPLES = 24

#: Most poses one coverage grid may have: the per-pose counts stay a few hundred MB at most.
MAX_POSES = 20_000_000


class _View(NamedTuple):
    """What the visibility kernel needs of the camera and the ceiling (camera frame as OpenCV's)."""

    R: np.ndarray  # R_robot_camera (3, 3)
    t: np.ndarray  # t_robot_camera (3,) [m]
    fx: float
    fy: float
    cx: float
    cy: float
    u_lo: float  # allowed pixel range of a disk's edge [px]
    u_hi: float
    v_lo: float
    v_hi: float
    ceiling: float  # height of the beacons above the floor [m]
    reach: float  # a visible beacon's centre is at most this far from the robot centre [m] (inf: no bound)


def footprint_reach(camera: Camera, ceiling: float) -> float:
    """Largest horizontal distance [m] from the robot centre to a ceiling point in the image.

    The image rectangle projects onto the ceiling plane as a quadrilateral, so
    the farthest point is one of its four corners; ``inf`` when a corner's
    ray does not rise (the footprint is unbounded).

    Parameters
    ----------
    camera : Camera
        Intrinsics and mount (``T_robot_camera``, tilt included).
    ceiling : float
        Ceiling height above the floor [m].
    """
    K, T = camera.K, camera.T_robot_camera
    h = ceiling - T[2, 3]
    if not h > 0:
        return math.inf
    reach = 0.0
    for u in (-0.5, camera.width - 0.5):
        for v in (-0.5, camera.height - 0.5):
            ray = T[:3, :3] @ np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
            if ray[2] <= 1e-12:
                return math.inf
            p = T[:2, 3] + ray[:2] * (h / ray[2])
            reach = max(reach, float(np.hypot(*p)))
    return reach


def _view(world: World, camera: Camera, border_px: float) -> _View:
    return _view_at(float(world.room.height), camera, border_px)


def _view_at(ceiling: float, camera: Camera, border_px: float) -> _View:
    K, T = camera.K, camera.T_robot_camera
    return _View(
        np.ascontiguousarray(T[:3, :3], dtype=np.float64), np.ascontiguousarray(T[:3, 3], dtype=np.float64),
        float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
        border_px - 0.5, camera.width - 0.5 - border_px, border_px - 0.5, camera.height - 0.5 - border_px,
        ceiling, footprint_reach(camera, ceiling),
    )


_GRIDS: list = []  # [(world, grid, outer radii)], identity-keyed, a few entries


def beacon_grid(world: World) -> tuple[PointGrid, np.ndarray]:
    """The world's beacon centres in a :class:`~omniloc.world.grid.PointGrid` (1 m cells) and their outer radii [m].

    Cached per World object (worlds are immutable).
    """
    for w, grid, outer in _GRIDS:
        if w is world:
            return grid, outer
    xy = np.array([[b.x, b.y] for b in world.beacons], dtype=np.float64).reshape(-1, 2)
    outer = np.array([b.outer_radius for b in world.beacons], dtype=np.float64)
    grid = build_grid(xy, 1.0)
    _GRIDS.insert(0, (world, grid, outer))
    del _GRIDS[4:]
    return grid, outer


@njit(inner=True)
def _point_in_view(view, dx, dy, c, s) -> bool:
    """True when the ceiling point at (dx, dy) [m] from the robot, heading (cos, sin), projects inside the image."""
    R, t = view.R, view.t
    a = c * dx + s * dy - t[0]
    b = -s * dx + c * dy - t[1]
    h = view.ceiling - t[2]
    z = a * R[0, 2] + b * R[1, 2] + h * R[2, 2]
    if not z > 0.0:
        return False
    u = view.fx * (a * R[0, 0] + b * R[1, 0] + h * R[2, 0]) / z + view.cx
    v = view.fy * (a * R[0, 1] + b * R[1, 1] + h * R[2, 1]) / z + view.cy
    return view.u_lo <= u <= view.u_hi and view.v_lo <= v <= view.v_hi


@njit(inner=True)
def _disk_in_view(view, edge_cos, edge_sin, bx, by, r, x, y, c, s) -> bool:
    """True when all edge samples of the disk (bx, by, r) [m] project inside the image at pose (x, y, cos, sin)."""
    # the centre first: the disk's projection contains the centre's, so a centre outside the image rejects it
    if not _point_in_view(view, bx - x, by - y, c, s):
        return False
    for k in range(edge_cos.shape[0]):
        if not _point_in_view(view, bx + r * edge_cos[k] - x, by + r * edge_sin[k] - y, c, s):
            return False
    return True


@njit(parallel=True)
def _visibility_kernel(positions, thetas, grid, outer, view, edge_cos, edge_sin, mask, counts, spread):
    """At each position q (x, y [m]) and each of its headings ``thetas[q, k]`` [rad]: the beacons in
    full view (``mask[q * K + k, b]`` when ``mask`` has rows), their count and the RMS distance [m]
    of their centres from their best-fit line (0 below three). The map is searched once per position."""
    r_max = outer.max() if outer.shape[0] else 0.0
    n_head = thetas.shape[1]
    for q in prange(positions.shape[0]):
        x, y = positions[q, 0], positions[q, 1]
        buf = np.empty(grid.points.shape[0], dtype=np.int64)
        m = radius_into(grid, x, y, view.reach + r_max, buf)
        for k in range(n_head):
            c, s = math.cos(thetas[q, k]), math.sin(thetas[q, k])
            n = 0
            sx = 0.0
            sy = 0.0
            sxx = 0.0
            syy = 0.0
            sxy = 0.0
            for i in range(m):
                b = buf[i]
                bx, by = grid.points[b, 0], grid.points[b, 1]
                if _disk_in_view(view, edge_cos, edge_sin, bx, by, outer[b], x, y, c, s):
                    n += 1
                    ex, ey = bx - x, by - y  # about the robot: no cancellation far from the origin
                    sx += ex
                    sy += ey
                    sxx += ex * ex
                    syy += ey * ey
                    sxy += ex * ey
                    if mask.shape[0]:
                        mask[q * n_head + k, b] = True
            counts[q, k] = n
            lam = 0.0
            if n >= 3:
                mx, my = sx / n, sy / n
                a = sxx / n - mx * mx
                cc = syy / n - my * my
                bb = sxy / n - mx * my
                lam = 0.5 * (a + cc) - math.sqrt(0.25 * (a - cc) ** 2 + bb * bb)
            spread[q, k] = math.sqrt(lam) if lam > 0.0 else 0.0


def _kernel_array(a) -> np.ndarray:
    """``a`` as the kernels take it: C-contiguous float64 and writable (a read-only array, as
    ``broadcast_to`` gives, would be another signature for numba to compile)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


def _visibility(world: World, positions: np.ndarray, thetas: np.ndarray, camera: Camera, border_px: float,
                want_mask: bool):
    """(mask (Q*K, B) or empty, counts (Q, K), spread (Q, K)) for positions (Q, 2) and headings (Q, K)."""
    grid, outer = beacon_grid(world)
    phi = np.linspace(0, 2 * np.pi, _EDGE_SAMPLES, endpoint=False)
    Q, K = thetas.shape
    mask = np.zeros((Q * K, len(outer)) if want_mask else (0, 0), dtype=np.bool_)
    counts = np.empty((Q, K), dtype=np.int32)
    spread = np.empty((Q, K))
    _visibility_kernel(_kernel_array(positions), _kernel_array(thetas),
                       grid, outer, _view(world, camera, border_px), np.cos(phi), np.sin(phi), mask, counts, spread)
    return mask, counts, spread


def view_counts(centres, outer, positions, thetas, camera: Camera, ceiling: float, border_px: float = 1.0):
    """Beacons in full view and their spread at each position and heading, without a :class:`World`.

    The same test as :func:`coverage` (a spatial grid over the centres, each
    disk's rim sampled), for beacon sets that are not valid worlds yet (codes
    not assigned), such as a layout under construction.

    Parameters
    ----------
    centres : array_like (B, 2)
        Beacon centres on the ceiling [m].
    outer : array_like (B,)
        Outer disk radii [m].
    positions : array_like (Q, 2)
        Robot positions x, y [m].
    thetas : array_like (K,)
        Headings tried at every position [rad].
    camera : Camera
    ceiling : float
        Height of the beacons above the floor [m].
    border_px : float
        Margin the outer disk must keep from the image edge [pixels].

    Returns
    -------
    counts : ndarray (Q, K) of int32
        Beacons in full view.
    spread : ndarray (Q, K)
        RMS distance [m] of their centres from their best-fit line (0 below three).
    """
    centres = np.ascontiguousarray(np.asarray(centres, dtype=np.float64).reshape(-1, 2))
    outer = np.ascontiguousarray(np.asarray(outer, dtype=np.float64).reshape(-1))
    positions = np.ascontiguousarray(np.asarray(positions, dtype=np.float64).reshape(-1, 2))
    thetas = np.asarray(thetas, dtype=np.float64).reshape(-1)
    if len(outer) != len(centres):
        raise InputError(f"outer: expected {len(centres)} radii (one per centre), got {len(outer)}")
    if not (np.isfinite(centres).all() and np.isfinite(positions).all() and np.isfinite(thetas).all()):
        raise InputError("centres, positions, thetas: must be finite, got a NaN or infinity")
    counts = np.zeros((len(positions), len(thetas)), dtype=np.int32)
    spread = np.zeros((len(positions), len(thetas)))
    if len(centres) == 0 or len(positions) == 0:
        return counts, spread
    phi = np.linspace(0, 2 * np.pi, _EDGE_SAMPLES, endpoint=False)
    grid = build_grid(centres, 1.0)
    _visibility_kernel(_kernel_array(positions), _kernel_array(np.broadcast_to(thetas, (len(positions), len(thetas)))), grid,
                       outer, _view_at(float(ceiling), camera, border_px), np.cos(phi), np.sin(phi),
                       np.zeros((0, 0), dtype=np.bool_), counts, spread)
    return counts, spread


def _as_poses(poses) -> np.ndarray:
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    if poses.ndim != 2 or poses.shape[-1] != 3:
        raise InputError(f"poses: expected (P, 3) rows of x, y [m], theta [rad], got shape {poses.shape}")
    if not np.isfinite(poses).all():
        raise InputError("poses: every x, y, theta must be finite, got a NaN or infinity")
    return poses


def visible_mask(world: World, poses, camera: Camera | None = None, border_px: float = 1.0) -> np.ndarray:
    """Boolean (P, B): beacon b is completely inside the image at pose p.

    Only the beacons near each pose are examined (a spatial grid over the
    map), so the cost grows with the poses and the beacons in view, not with
    the size of the map; the result itself is P x B booleans.

    Parameters
    ----------
    world : World
    poses : array_like (P, 3) or (3,)
        Robot poses (x, y, theta) [m, m, rad].
    camera : Camera, optional
        Defaults to the world's camera.
    border_px : float
        Margin the outer disk must keep from the image edge [pixels].
    """
    camera = camera or Camera.from_params(world.camera)
    poses = _as_poses(poses)
    if not world.beacons:
        return np.zeros((len(poses), 0), dtype=bool)
    return _visibility(world, poses[:, :2], poses[:, 2:3], camera, border_px, True)[0]


def visible_beacons(world: World, pose, camera: Camera | None = None) -> list[int]:
    """Indices into ``world.beacons`` of the beacons fully in view at one pose (x, y, theta)."""
    return [int(i) for i in np.flatnonzero(visible_mask(world, pose, camera)[0])]


def spread_m(points) -> float:
    """RMS distance [m] of 2-D points from their best-fit line (0 when collinear or fewer than 3)."""
    p = np.asarray(points, dtype=float)
    if len(p) < 3:
        return 0.0
    sv = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    return float(sv[-1] / np.sqrt(len(p)))


def pose_axes(world: World, step: float = 0.25, headings: int = 8, margin: float = 0.25):
    """Axes of the grid of robot poses of :func:`pose_grid`: ``(xs, ys, thetas)`` [m, m, rad].

    Raises
    ------
    InputError
        For a step that is not a finite number > 0, fewer than one heading, a
        margin that is negative, not finite or leaves no floor, or a grid of
        more than ``MAX_POSES`` poses.
    """
    if isinstance(step, bool) or not isinstance(step, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(step) and step > 0):
        raise InputError(f"step: must be a finite number > 0 metres, got {step!r}")
    if isinstance(headings, bool) or not isinstance(headings, (int, np.integer)) or headings < 1:
        raise InputError(f"headings: must be an integer >= 1, got {headings!r}")
    if isinstance(margin, bool) or not isinstance(margin, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(margin) and margin >= 0):
        raise InputError(f"margin: must be a finite number >= 0 metres, got {margin!r}")
    half_x, half_y = world.room.length / 2 - margin, world.room.width / 2 - margin
    if half_x < 0 or half_y < 0:
        raise InputError(f"margin: {margin} m leaves no floor in a {world.room.length} x {world.room.width} m room")
    n_x = int(np.ceil(2 * half_x / step - 1e-9)) + 1 if half_x > 0 else 1
    n_y = int(np.ceil(2 * half_y / step - 1e-9)) + 1 if half_y > 0 else 1
    if n_x * n_y * headings > MAX_POSES:
        raise InputError(
            f"step {step:g} m and headings {headings}: {n_x} x {n_y} x {headings} = {n_x * n_y * headings} poses, "
            f"more than the {MAX_POSES} allowed; use a larger step or fewer headings"
        )
    xs = _axis(half_x, step)
    ys = _axis(half_y, step)
    thetas = -np.pi + 2 * np.pi * (np.arange(headings) + 1) / headings
    return xs, ys, thetas


def pose_grid(world: World, step: float = 0.25, headings: int = 8, margin: float = 0.25):
    """Grid of robot poses over the floor, ``margin`` [m] from the walls, ``headings`` evenly spaced.

    Returns ``(xs, ys, thetas, poses)`` with poses of shape (len(xs), len(ys), headings, 3);
    :func:`pose_axes` gives the axes alone (and says what is rejected).
    """
    xs, ys, thetas = pose_axes(world, step, headings, margin)
    X, Y, T = np.meshgrid(xs, ys, thetas, indexing="ij")
    return xs, ys, thetas, np.stack([X, Y, T], axis=-1)


def _axis(half: float, step: float) -> np.ndarray:
    """Symmetric samples from -half to +half, ends included, spacing at most ``step``."""
    n = int(np.ceil(2 * half / step - 1e-9)) + 1
    return np.linspace(-half, half, n) if half > 0 else np.zeros(1)


@dataclass(frozen=True, eq=False)
class Coverage:
    """Visible-beacon counts over a grid of poses.

    Attributes
    ----------
    xs, ys, thetas : ndarray
        The grid axes [m, m, rad].
    counts : ndarray of int (len(xs), len(ys), len(thetas))
        Beacons fully in view at each pose.
    good : ndarray of bool, same shape
        At least three in view, and not collinear (spread >= ``min_spread``).
    """

    xs: np.ndarray
    ys: np.ndarray
    thetas: np.ndarray
    counts: np.ndarray
    good: np.ndarray

    @property
    def min_visible(self) -> int:
        return int(self.counts.min())

    @property
    def median_visible(self) -> float:
        return float(np.median(self.counts))

    @property
    def fraction_good(self) -> float:
        """Fraction of poses with at least three non-collinear beacons in view."""
        return float(self.good.mean())

    def summary(self) -> dict:
        """JSON-ready summary: grid size, min / median visible, fraction of poses with >= 3."""
        return {
            "poses": int(self.counts.size),
            "min_visible": self.min_visible,
            "median_visible": self.median_visible,
            "fraction_at_least_3": self.fraction_good,
        }


def coverage(
    world: World,
    step: float = 0.25,
    headings: int = 8,
    margin: float = 0.25,
    camera: Camera | None = None,
    min_spread: float = 0.1,
) -> Coverage:
    """Count the beacons in view over a grid of poses and headings.

    Parameters
    ----------
    world : World
    step : float
        Grid spacing [m].
    headings : int
        Headings per position, evenly spaced over the full turn.
    margin : float
        Distance kept from the walls [m].
    camera : Camera, optional
        Defaults to the world's camera.
    min_spread : float
        Smallest RMS distance [m] from a line for three or more beacons to count
        as non-collinear.
    """
    xs, ys, thetas = pose_axes(world, step, headings, margin)
    shape = (len(xs), len(ys), len(thetas))
    counts = np.zeros(shape, dtype=np.int32)
    spread = np.zeros(shape)
    if world.beacons:
        camera = camera or Camera.from_params(world.camera)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        positions = np.column_stack([X.ravel(), Y.ravel()])
        per_call = max(1, 200_000 // len(thetas))  # positions per kernel call: bounded temporary memory
        for a in range(0, len(positions), per_call):
            chunk = positions[a : a + per_call]
            _, c, sp = _visibility(world, chunk, np.broadcast_to(thetas, (len(chunk), len(thetas))), camera, 1.0, False)
            counts.reshape(-1, len(thetas))[a : a + per_call] = c
            spread.reshape(-1, len(thetas))[a : a + per_call] = sp
    good = (counts >= 3) & (spread >= min_spread)
    return Coverage(xs, ys, thetas, counts, good)
