"""Measurement: bearing rays through K, the ceiling plane from the depth image, beacon points and ranges.

The ceiling is found as one robust plane over the whole depth image, not from
the pixels of each beacon: depth noise of a real camera is centimetres per
pixel at 4 m, so only a fit over many thousands of pixels gives millimetres.
A plane n . P = d has an inverse depth 1 / z = a xn + b yn + c that is affine
in the normalised image coordinates (xn, yn), with (a, b, c) = n / d; stereo
noise is uniform in inverse depth, so this is a linear least-squares problem.
Walls always lie in front of the ceiling along a ray (the room is a box), so
they have larger inverse depth than the ceiling plane predicts; the fit starts
from the smallest inverse depths and rejects the rest with Tukey weights, then
refits over the inliers of a denser grid of pixels.

Each beacon's point is where its bearing ray meets the plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import _kernels as k

__all__ = [
    "CeilingPlane",
    "check_K",
    "normalised",
    "bearing",
    "fit_ceiling_plane",
    "flat_ceiling",
    "point_on_plane",
]


@dataclass(frozen=True)
class CeilingPlane:
    """The ceiling plane in the camera frame: ``normal . P = distance_m``.

    Attributes
    ----------
    normal : tuple of float
        Unit normal, camera frame, pointing from the camera towards the ceiling.
    distance_m : float
        Distance from the optical centre to the plane [m].
    n_inliers : int
        Depth pixels the final fit used (0 when the plane is assumed, not measured).
    residual_scale : float
        Robust spread of the inverse-depth residuals [1/m] (0 when assumed).
    measured : bool
        True when fitted to a depth image, False for an assumed flat ceiling.
    """

    normal: tuple[float, float, float]
    distance_m: float
    n_inliers: int = 0
    residual_scale: float = 0.0
    measured: bool = True

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """(a, b, c) of the inverse depth 1 / z = a xn + b yn + c [1/m]."""
        return tuple(v / self.distance_m for v in self.normal)


def check_K(K) -> np.ndarray:
    """``K`` as a finite float (3, 3) pinhole matrix; ValueError naming what is wrong."""
    try:
        K = np.array(K, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"K: expected a 3 x 3 matrix of numbers, got {K!r}") from None
    if K.shape != (3, 3):
        raise ValueError(f"K: expected a 3 x 3 matrix, got shape {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ValueError(f"K: expected finite values, got {K.tolist()}")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(f"K: focal lengths fx = K[0][0] and fy = K[1][1] must be > 0, got {K[0, 0]}, {K[1, 1]}")
    if K[0, 1] != 0 or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise ValueError(f"K: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {K.tolist()}")
    return K


def normalised(u, v, K) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image coordinates (xn, yn) = K^-1 (u, v, 1) of pixels (u, v) [pixels]."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    return (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]


def bearing(u: float, v: float, K) -> tuple[float, float, float]:
    """Unit vector in the camera frame from the optical centre through pixel (u, v) [pixels]."""
    xn = (u - float(K[0, 2])) / float(K[0, 0])
    yn = (v - float(K[1, 2])) / float(K[1, 1])
    norm = math.sqrt(xn * xn + yn * yn + 1.0)
    return (xn / norm, yn / norm, 1.0 / norm)


@lru_cache(maxsize=8)
def _pixel_coordinates(width: int, height: int, fx: float, fy: float, cx: float, cy: float):
    """Normalised coordinates of the columns (float64, float32) and rows (float64), read-only."""
    xs = (np.arange(width) - cx) / fx
    ys = (np.arange(height) - cy) / fy
    xs32 = xs.astype(np.float32)
    for a in (xs, xs32, ys):
        a.setflags(write=False)
    return xs, xs32, ys


def fit_ceiling_plane(
    depth,
    K,
    row_step: int = 1,
    coarse_step: int = 24,
    start_quantile: float = 0.15,
    start_scale: float = 0.1,
    block_px: int = 16,
    min_inliers: int = 50,
) -> CeilingPlane | None:
    """Fit the ceiling plane to a depth image, robust to walls, holes and noise.

    Parameters
    ----------
    depth : ndarray (H, W) float32
        Planar depth along the optical axis [m]; 0, negative or non-finite
        values are invalid and ignored.
    K : array_like (3, 3)
        Intrinsics [pixels].
    row_step : int
        The final least-squares fit uses every pixel of every ``row_step``-th
        row (1: every pixel).
    coarse_step : int
        Pixel spacing (rows and columns) of the robust first fit.
    start_quantile : float
        Quantile of the inverse depths that starts the robust fit, in [0, 1].
    start_scale : float
        Initial residual scale, as a fraction of that inverse depth; assumes
        the camera looks at the ceiling within roughly 10-15 degrees.
    block_px : int
        Side of the blocks whose mean residual decides what is ceiling [pixels].
    min_inliers : int
        Fewest inlier pixels for a plane to be reported.

    Returns
    -------
    CeilingPlane or None
        None when there are too few valid depth pixels or they fit no plane
        within 60 degrees of facing the camera.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth: expected an (H, W) array, got shape {depth.shape}")
    K = check_K(K)
    for name, value in (("row_step", row_step), ("coarse_step", coarse_step), ("block_px", block_px)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name}: expected a positive integer, got {value!r}")
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    h, w = depth.shape
    xs_col, xs_col32, ys_row = _pixel_coordinates(w, h, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    xn, yn, iz = k._depth_samples(depth, xs_col, ys_row, int(coarse_step))
    if iz.shape[0] < 3:
        return None
    coef, scale, ok = k._fit_plane_robust(xn, yn, iz, float(start_quantile), float(start_scale), 4, 30)
    if not ok:
        return None
    # dense pass: per-block sums of the pixels that are not gross outliers,
    # then a fit over the blocks that agree with the plane (this drops walls)
    block = int(block_px)
    sums = np.empty(((h + block - 1) // block, (w + block - 1) // block, k.BLOCK_STATS))
    k._plane_block_sums(depth, xs_col32, ys_row, int(row_step), block, coef, 6.0 * scale, sums)
    coef, n, ok = k._fit_plane_blocks(sums, coef, scale, 3.0, 3)
    if not ok or n < min_inliers or not np.all(np.isfinite(coef)) or coef[2] <= 0:
        return None
    # E[1 / (z + e)] = (1 + var(e / z)) / z to second order: undo that bias of
    # inverse depth, with var(e / z) = (scale / iz)**2 from the robust spread
    rel_var = (scale / coef[2]) ** 2
    coef = coef / (1.0 + rel_var)
    norm = float(np.linalg.norm(coef))
    if not norm > 0:
        return None
    normal = tuple(float(c) / norm for c in coef)
    if normal[2] < 0.5:  # more than 60 degrees from the optical axis: a wall, not the ceiling
        return None
    return CeilingPlane(normal=normal, distance_m=1.0 / norm, n_inliers=int(n), residual_scale=float(scale))


def flat_ceiling(distance_m: float) -> CeilingPlane:
    """An assumed ceiling perpendicular to the optical axis at ``distance_m`` [m] (no depth image)."""
    if isinstance(distance_m, bool) or not isinstance(distance_m, (int, float)) or not (
        math.isfinite(distance_m) and distance_m > 0
    ):
        raise ValueError(f"ceiling_distance_m: expected a positive distance in metres, got {distance_m!r}")
    return CeilingPlane(normal=(0.0, 0.0, 1.0), distance_m=float(distance_m), measured=False)


def point_on_plane(u: float, v: float, K, plane: CeilingPlane) -> tuple[float, float, float] | None:
    """Where the ray through pixel (u, v) meets ``plane``: camera-frame point [m], or None if it does not."""
    xn = (u - float(K[0, 2])) / float(K[0, 0])
    yn = (v - float(K[1, 2])) / float(K[1, 1])
    a, b, c = plane.coefficients
    inv_z = a * xn + b * yn + c
    if not inv_z > 0:
        return None
    z = 1.0 / inv_z
    return (xn * z, yn * z, z)
