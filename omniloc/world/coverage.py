"""Which beacons the camera sees completely, and how well a world covers its room.

A beacon counts as *visible* when its whole outer disk projects inside the
image with a margin of ``border_px`` pixels: that is what the detector needs to
decode it. A set of visible beacons is *non-collinear* when their positions are
spread at least ``min_spread`` metres (RMS) away from their best-fit line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.camera import Camera
from .model import World

__all__ = ["visible_mask", "visible_beacons", "Coverage", "coverage", "pose_grid", "spread_m"]

_EDGE_SAMPLES = 24


def visible_mask(world: World, poses, camera: Camera | None = None, border_px: float = 1.0) -> np.ndarray:
    """Boolean (P, B): beacon b is completely inside the image at pose p.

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
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    if poses.shape[-1] != 3:
        raise ValueError(f"poses: expected (P, 3), got shape {poses.shape}")
    if not world.beacons:
        return np.zeros((len(poses), 0), dtype=bool)
    phi = np.linspace(0, 2 * np.pi, _EDGE_SAMPLES, endpoint=False)
    centres = np.array([[b.x, b.y] for b in world.beacons])
    radii = np.array([b.outer_radius for b in world.beacons])
    edge = centres[:, None, :] + radii[:, None, None] * np.stack([np.cos(phi), np.sin(phi)], -1)
    edge_w = np.concatenate([edge, np.full(edge.shape[:2] + (1,), world.room.height)], axis=-1)  # (B,S,3)

    R_rc, t_rc = camera.T_robot_camera[:3, :3], camera.T_robot_camera[:3, 3]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    # world -> robot for every pose: p_r = R_wr^T (p_w - t_wr)
    d = edge_w[None] - np.concatenate([poses[:, :2], np.zeros((len(poses), 1))], axis=1)[:, None, None, :]
    pr = np.stack([c[:, None, None] * d[..., 0] + s[:, None, None] * d[..., 1],
                   -s[:, None, None] * d[..., 0] + c[:, None, None] * d[..., 1],
                   d[..., 2]], axis=-1)
    pc = (pr - t_rc) @ R_rc  # robot -> camera: R_rc^T (p_r - t)
    z = pc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = camera.K[0, 0] * pc[..., 0] / z + camera.K[0, 2]
        v = camera.K[1, 1] * pc[..., 1] / z + camera.K[1, 2]
    inside = (
        (z > 0)
        & (u >= border_px - 0.5) & (u <= camera.width - 0.5 - border_px)
        & (v >= border_px - 0.5) & (v <= camera.height - 0.5 - border_px)
    )
    return inside.all(axis=-1)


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


def pose_grid(world: World, step: float = 0.25, headings: int = 8, margin: float = 0.25):
    """Grid of robot poses over the floor, ``margin`` [m] from the walls, ``headings`` evenly spaced.

    Returns ``(xs, ys, thetas, poses)`` with poses of shape (len(xs), len(ys), headings, 3).
    """
    if step <= 0:
        raise ValueError(f"step: must be > 0 metres, got {step}")
    if headings < 1:
        raise ValueError(f"headings: must be >= 1, got {headings}")
    half_x, half_y = world.room.length / 2 - margin, world.room.width / 2 - margin
    if half_x < 0 or half_y < 0:
        raise ValueError(f"margin: {margin} m leaves no floor in a {world.room.length} x {world.room.width} m room")
    xs = _axis(half_x, step)
    ys = _axis(half_y, step)
    thetas = -np.pi + 2 * np.pi * (np.arange(headings) + 1) / headings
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
    xs, ys, thetas, poses = pose_grid(world, step, headings, margin)
    flat = poses.reshape(-1, 3)
    mask = visible_mask(world, flat, camera)
    counts = mask.sum(axis=1)
    centres = np.array([[b.x, b.y] for b in world.beacons]).reshape(-1, 2)
    good = np.array([n >= 3 and spread_m(centres[m]) >= min_spread for n, m in zip(counts, mask)])
    shape = poses.shape[:3]
    return Coverage(xs, ys, thetas, counts.reshape(shape), good.reshape(shape))
