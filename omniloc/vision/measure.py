"""Measurement: bearing rays through K, the ceiling plane from the depth image, beacon points and ranges.

The ceiling is found as one robust plane over the whole depth image, not from
the pixels of each beacon: depth noise of a real camera is centimetres per
pixel at 4 m, so only a fit over many thousands of pixels gives millimetres.
A plane n . P = d has an inverse depth 1 / z = a xn + b yn + c that is affine
in the normalised image coordinates (xn, yn), with (a, b, c) = n / d; stereo
noise is uniform in inverse depth, so this is a linear least-squares problem.
Walls always lie in front of the ceiling along a ray (the room is a box), so
they have larger inverse depth than the ceiling plane predicts.

The fit grows from a start plane over 16 x 16 pixel blocks of the whole
image, keeping the blocks whose mean residual agrees with the plane (this
drops walls and the blocks that hold their edge) and refitting. The start is,
when given, the plane through the depth pixels of the detected beacons'
disks (``seeds``): the beacons lie on the ceiling, and walls are
perpendicular to it, far from that plane except along their edge; a block is
judged only once the plane is known well enough there, so even one small disk
grows into the whole ceiling. Without seeds the start is a robust fit (Tukey
weights) on a sparse grid of pixels from the smallest inverse depths; when a
wall fills a large part of the view, that start can settle on a compromise
between ceiling and walls, degrees off.

Each beacon's point is where its bearing ray meets the plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import _blocks, _centre, _plane
from ._arrays import depth_input
from ..errors import InputError

__all__ = [
    "CeilingPlane",
    "check_K",
    "normalised",
    "bearing",
    "fit_ceiling_plane",
    "flat_ceiling",
    "point_on_plane",
    "rays",
    "refine_centres",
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
        Spread of the inverse-depth residuals [1/m]: RMS over the seed disks
        when the fit started from them, else the robust spread over the sparse
        grid (0 when assumed).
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
    """``K`` as a finite float (3, 3) pinhole matrix; ValueError naming what is wrong.

    A float64 (3, 3) array is checked once per distinct value (``detect`` gets the
    same camera matrix every frame); the result is then a read-only copy.
    """
    if isinstance(K, np.ndarray) and K.dtype == np.float64 and K.shape == (3, 3):
        return _checked_K_bytes(K.tobytes())
    return _checked_K(K)


@lru_cache(maxsize=16)
def _checked_K_bytes(raw: bytes) -> np.ndarray:
    K = _checked_K(np.frombuffer(raw, dtype=np.float64).reshape(3, 3))
    K.setflags(write=False)
    return K


def _checked_K(K) -> np.ndarray:
    try:
        K = np.array(K, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"K: expected a 3 x 3 matrix of numbers, got {K!r}") from None
    if K.shape != (3, 3):
        raise InputError(f"K: expected a 3 x 3 matrix, got shape {K.shape}")
    if not np.all(np.isfinite(K)):
        raise InputError(f"K: expected finite values, got {K.tolist()}")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise InputError(f"K: focal lengths fx = K[0][0] and fy = K[1][1] must be > 0, got {K[0, 0]}, {K[1, 1]}")
    if K[0, 1] != 0 or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise InputError(f"K: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {K.tolist()}")
    return K


def normalised(u, v, K) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image coordinates (xn, yn) = K^-1 (u, v, 1) of pixels (u, v) [pixels]."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    return (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]


def bearing(u: float, v: float, K) -> tuple[float, float, float]:
    """Unit vector in the camera frame from the optical centre through pixel (u, v) [pixels]."""
    return rays([u], [v], K)[0][0]


def rays(us, vs, K, plane: CeilingPlane | None = None) -> list:
    """For each pixel (us[i], vs[i]) [pixels]: (bearing, point), the unit vector from the
    optical centre through it (camera frame) and where that ray meets ``plane`` [m]
    (None without a plane or when the ray does not meet it). One pass for a whole
    frame's beacons: :func:`bearing` and :func:`point_on_plane` are this for one pixel.
    """
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    a = b = c = 0.0
    if plane is not None:
        a, b, c = plane.coefficients
    out = []
    for u, v in zip(us, vs):
        xn = (u - cx) / fx
        yn = (v - cy) / fy
        norm = math.sqrt(xn * xn + yn * yn + 1.0)
        point = None
        if plane is not None:
            inv_z = a * xn + b * yn + c
            if inv_z > 0:
                z = 1.0 / inv_z
                point = (xn * z, yn * z, z)
        out.append(((xn / norm, yn / norm, 1.0 / norm), point))
    return out


_ZERO3 = np.zeros((3, 3))  # no plane uncertainty: the block test on the mean alone

#: A block takes part in the block fit once the plane's uncertainty there is at most this
#: many times the noise variance of the block's mean; 16 reaches the four neighbours of a
#: plane fitted to one block, so a fit started from one beacon's disk grows over the ceiling.
_BLOCK_TRUST = 16.0
#: Most refits of the block fit grown from the beacons' disks.
_SEEDED_ITERATIONS = 30
#: Side of the blocks of the block fit [pixels], the default of ``fit_ceiling_plane`` and what ``detect`` uses.
BLOCK_PX = 16
#: Fewest valid depth pixels on the seed disks for them to start the fit (the same default for both).
MIN_SEED_PIXELS = 20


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
    block_px: int = BLOCK_PX,
    min_inliers: int = 50,
    seeds=None,
    min_seed_pixels: int = MIN_SEED_PIXELS,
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
    seeds : array_like (N, 3) or None
        Disks known to lie on the ceiling, as rows (u, v, radius) [pixels]
        (the detected beacons). The least-squares plane through their valid
        depth pixels replaces the robust first fit as the start of the block
        fit, which then grows over the ceiling however much of the view walls
        fill. One beacon is enough. Ignored when the disks hold fewer than
        ``min_seed_pixels`` valid depth pixels or give no plane within 60
        degrees of facing the camera. None or empty: the robust first fit
        from the ``start_quantile`` of the inverse depths, which a wall
        filling a large part of the view can pull degrees off.
    min_seed_pixels : int
        Fewest valid depth pixels on the seed disks for them to start the fit.

    Returns
    -------
    CeilingPlane or None
        None when there are too few valid depth pixels or they fit no plane
        within 60 degrees of facing the camera.

    Raises
    ------
    ValueError
        For a depth image that is not 2-D, a bad ``K``, a step that is not a
        positive integer, or ``seeds`` that are not finite rows (u, v, radius > 0).
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise InputError(f"depth: expected an (H, W) array, got shape {depth.shape}")
    K = check_K(K)
    seeds = _check_seeds(seeds)
    for name, value in (("row_step", row_step), ("coarse_step", coarse_step), ("block_px", block_px),
                        ("min_seed_pixels", min_seed_pixels)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InputError(f"{name}: expected a positive integer, got {value!r}")
    return _fit_checked(depth, K, seeds, row_step, coarse_step, start_quantile, start_scale, block_px,
                        min_inliers, min_seed_pixels)


def _fit_checked(depth, K, seeds, row_step=1, coarse_step=24, start_quantile=0.15, start_scale=0.1,
                 block_px=BLOCK_PX, min_inliers=50, min_seed_pixels=MIN_SEED_PIXELS):
    """:func:`fit_ceiling_plane` for arguments already validated: ``depth`` a 2-D array,
    ``K`` from :func:`check_K`, ``seeds`` a finite (N, 3) float array (N may be 0)."""
    depth = depth_input(depth)
    h, w = depth.shape
    xs_col, xs_col32, ys_row = _pixel_coordinates(w, h, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    sums = block_sums(depth, xs_col32, ys_row, row_step, block_px)
    plane = None
    if seeds.shape[0]:
        # no robust pass over the sparse grid: the plane of thousands of pixels on
        # the beacons is the better start, and near a wall the grid's few ceiling
        # samples can let a robust fit tilt towards the wall's edge
        coef, scale, minv, ok = _plane._disk_seed_kernel(depth, xs_col, ys_row, seeds, int(min_seed_pixels))
        if ok:
            coef, n, ok = _plane._fit_plane_blocks(sums, coef, scale, 3.0, _SEEDED_ITERATIONS, minv, _BLOCK_TRUST, True)
            plane = _plane_of(coef, scale, n, ok, min_inliers)
    if plane is None:
        plane = _unseeded_fit(depth, xs_col, xs_col32, ys_row, sums, coarse_step, start_quantile, start_scale,
                              min_inliers)
    return plane


def _unseeded_fit(depth, xs_col, xs_col32, ys_row, sums, coarse_step=24, start_quantile=0.15, start_scale=0.1,
                  min_inliers=50):
    """The block fit from a robust plane through a sparse grid of the smallest inverse depths."""
    xn, yn, iz = _plane._depth_samples(depth, xs_col, ys_row, int(coarse_step))
    if iz.shape[0] < 3:
        return None
    coef, scale, ok = _plane._fit_plane_robust(xn, yn, iz, float(start_quantile), float(start_scale), 4, 30)
    if not ok:
        return None
    coef, n, ok = _plane._fit_plane_blocks(sums, coef, scale, 3.0, 3, _ZERO3, _BLOCK_TRUST, False)
    return _plane_of(coef, scale, n, ok, min_inliers)


def block_sums(depth, xs_col32, ys_row, row_step=1, block=BLOCK_PX):
    """Per-block least-squares sums of the valid pixels of ``depth`` (float32, C order) for the
    block fit: (n_block_rows, n_block_cols, BLOCK_STATS) float64 (see ``_blocks._block_sums_rows``)."""
    depth = depth_input(depth)
    h, w = depth.shape
    sums = np.empty(((h + block - 1) // block, (w + block - 1) // block, _blocks.BLOCK_STATS))
    _blocks._block_sums_rows(depth, xs_col32, ys_row, int(row_step), int(block), sums, 0, sums.shape[0])
    return sums


def _plane_of(coef, scale, n, ok, min_inliers=50) -> CeilingPlane | None:
    """The CeilingPlane of a block fit's inverse-depth plane ``coef`` (spread ``scale``,
    ``n`` pixels, ``ok``), or None when it failed, holds too few pixels or is a wall."""
    a, b, c = (float(v) for v in coef)
    if not ok or n < min_inliers or not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)) or c <= 0:
        return None
    # E[1 / (z + e)] = (1 + var(e / z)) / z to second order: undo that bias of
    # inverse depth, with var(e / z) = (scale / iz)**2 from the robust spread
    shrink = 1.0 / (1.0 + (scale / c) ** 2)
    norm = shrink * math.sqrt(a * a + b * b + c * c)
    if not norm > 0:
        return None
    normal = (shrink * a / norm, shrink * b / norm, shrink * c / norm)
    if normal[2] < 0.5:  # more than 60 degrees from the optical axis: a wall, not the ceiling
        return None
    return CeilingPlane(normal=normal, distance_m=1.0 / norm, n_inliers=int(n), residual_scale=float(scale))


def _check_seeds(seeds) -> np.ndarray:
    """``seeds`` as a finite float (N, 3) array of disks (u, v, radius > 0) [pixels]; (0, 3) for None."""
    if seeds is None:
        return np.empty((0, 3))
    arr = _finite_rows("seeds", seeds, 3, "(u, v, radius) [pixels]")
    if not np.all(arr[:, 2] > 0):
        raise InputError(f"seeds: expected radius > 0 [pixels], got {arr.tolist()}")
    return arr


def flat_ceiling(distance_m: float) -> CeilingPlane:
    """An assumed ceiling perpendicular to the optical axis at ``distance_m`` [m] (no depth image),
    within :data:`omniloc.validate.CEILING_DISTANCE_RANGE_M` (1e-3 to 1e4 m)."""
    from ..validate import check_ceiling_distance

    distance = check_ceiling_distance(distance_m)
    return CeilingPlane(normal=(0.0, 0.0, 1.0), distance_m=distance, measured=False)


def point_on_plane(u: float, v: float, K, plane: CeilingPlane) -> tuple[float, float, float] | None:
    """Where the ray through pixel (u, v) meets ``plane``: camera-frame point [m], or None if it does not."""
    return rays([u], [v], K, plane)[0][1]


def refine_centres(rgb, centres, radii) -> np.ndarray:
    """Sub-pixel beacon centres, as :func:`~omniloc.vision.detect` reports them with ``refine_centre=True``.

    Each centre moves from its blob centroid to the coverage-weighted centre of
    the beacon's outer disk: edge pixels weigh by how much of them the disk
    covers, told by their chroma between the ring's and the ceiling's. This is
    free of the pixel-grid quantisation of a thresholded blob.

    Parameters
    ----------
    rgb : ndarray (H, W, 3) uint8
        Colour image, RGB order. Not modified.
    centres : array_like (N, 2)
        The beacons' blob centroids (u, v) [pixels], e.g. ``BeaconBlobs.u``, ``.v``.
    radii : array_like (N, 2)
        Radius of each beacon's outer disk and of the disk inside it [pixels]
        (``BeaconBlobs.radii_px[:2]``, ``Detection.radii_px[:2]``).

    Returns
    -------
    ndarray (N, 2) float64
        The refined (u, v) [pixels]; a beacon whose edge gives no estimate (its
        ring too thin, its edge off the image or not brighter in chroma than the
        ceiling) keeps its centroid.

    Raises
    ------
    ValueError
        For an image that is not (H, W, 3) uint8, or ``centres`` / ``radii`` that are
        not finite (N, 2) arrays of the same length with radii > 0.
    """
    from .segmentation import check_rgb

    rgb = check_rgb(rgb)
    uv = _finite_rows("centres", centres, 2, "(u, v) [pixels]")
    r = _finite_rows("radii", radii, 2, "(outer, next) [pixels]")
    if uv.shape[0] != r.shape[0]:
        raise InputError(f"radii: expected one row per centre ({uv.shape[0]}), got {r.shape[0]}")
    if not np.all(r > 0):
        raise InputError(f"radii: expected radii > 0 [pixels], got {r.tolist()}")
    n = uv.shape[0]
    # the array types detect hands the kernel: float64 C-contiguous and writable
    u_c, v_c = uv[:, 0].copy(), uv[:, 1].copy()
    u_out, v_out = u_c.copy(), v_c.copy()
    if n:
        _centre._refine_centres(rgb, n, u_c, v_c, r, u_out, v_out)
    return np.stack([u_out, v_out], axis=1)


def _finite_rows(name: str, value, columns: int, row: str) -> np.ndarray:
    """``value`` as a finite float64 (N, ``columns``) C-contiguous array of rows ``row`` (said in
    the errors), (0, ``columns``) when empty; InputError naming ``name`` otherwise."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected rows {row} of numbers, got {value!r}") from None
    if arr.size == 0:
        return np.empty((0, columns))
    if arr.ndim != 2 or arr.shape[1] != columns:
        raise InputError(f"{name}: expected an (N, {columns}) array of rows {row}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: expected finite values, got {arr.tolist()}")
    return np.ascontiguousarray(arr)
