"""Detection through a distorting lens: the layer of :func:`~omniloc.vision.detect` after the pinhole detector.

The pinhole detector finds, decodes and centres the beacons in the image as it
is (colours and shapes do not care which lens drew them), so a detection's
``u, v`` and ``radii_px`` stay in the distorted image. What needs the lens is
geometry, and this layer redoes it:

* the bearing: each centre's undistorted normalized coordinates (x, y) =
  undistort(K^-1 (u, v, 1)), by the iterative inverse of
  :mod:`omniloc.geometry.distortion`. The detected centre is the centre of
  the outer disk's area in the image, which a lens moves off the image of the
  disk's centre (a second-order amount, 0.05-0.4 px near the corners of the
  lenses in the tests); that shift is predicted by taking the disk's edge
  through the lens and removed first (``_lens_kernels._lens_centres``);
* the ceiling plane: the inverse depth of a plane is affine in the
  undistorted coordinates, 1 / z = a x + b y + c, not in the distorted ones the
  pinhole fit assumes (one x per column, one y per row, which a lens breaks).
  So the plane is fitted again to every pixel of every ``depth_row_step``-th
  row, each back-projected with its own undistorted (x, y) from a map made
  once per camera, over 16 x 16 pixel blocks whose mean residual tells
  ceiling from walls (``_lens_kernels._lens_plane_fit``), grown from the
  plane through the beacons' disks as the pinhole fit is (or, when they hold
  too little depth, started from the pinhole fit);
* the point: where the undistorted bearing meets that plane (without depth,
  the assumed flat ceiling at ``ceiling_distance_m``, which is the same in
  either coordinates).

The kernels compile on the first frame with distortion; a pinhole camera
(no distortion, or all zeros) never reaches them.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .detection import Detection
from .measure import MIN_SEED_PIXELS, CeilingPlane, _plane_of, check_K
from ..errors import InputError
from ..geometry.distortion import check_coefficients, is_zero

__all__ = ["check_distortion", "undistorted_coordinates", "lens_ceiling_plane", "undistort_detections"]

#: Side of the blocks of the lens plane fit [pixels] (the pinhole block fit's too).
LENS_BLOCK_PX = 16
#: A block is ceiling while its mean residual is within this many standard deviations.
_K_SIGMA = 3.0
#: Most refits of the lens plane fit from a start plane, and from the beacons' disks.
_ITERATIONS = 12
_SEEDED_ITERATIONS = 30
#: A block is judged once the plane's variance there is at most this many times the
#: noise variance of its mean (the pinhole fit's rule, see ``measure``).
_TRUST = 16.0
#: Fewest depth pixels for a lens plane to be reported.
_MIN_INLIERS = 50


def check_distortion(distortion) -> tuple[float, float, float, float, float] | None:
    """The lens coefficients ``distortion`` checked, or None for a pinhole camera.

    Parameters
    ----------
    distortion : sequence of 5 numbers or None
        ``(k1, k2, p1, p2, k3)`` [dimensionless], OpenCV's Brown-Conrady order.
        None or all zeros: no distortion.

    Raises
    ------
    omniloc.geometry.distortion.DistortionError
        Not five finite numbers.
    """
    if distortion is None:
        return None
    coeffs = check_coefficients(distortion, "distortion")
    return None if is_zero(coeffs) else coeffs


def undistorted_coordinates(width: int, height: int, K, distortion) -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalized coordinates of every pixel centre, made once per camera.

    Parameters
    ----------
    width, height : int
        Image size [pixels].
    K : array_like (3, 3)
        Intrinsics [pixels].
    distortion : sequence of 5 numbers
        ``(k1, k2, p1, p2, k3)``.

    Returns
    -------
    xs, ys : ndarray (height, width) float64, read-only
        X / Z and Y / Z of the ray through each pixel centre [dimensionless];
        NaN at pixels beyond the range where the lens model can be inverted.
    """
    K = check_K(K)
    coeffs = check_coefficients(distortion, "distortion")
    return _coordinates(int(width), int(height), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                        coeffs)


@lru_cache(maxsize=4)
def _coordinates(width, height, fx, fy, cx, cy, coeffs):
    from ._lens_kernels import _undistorted_map

    xs, ys = _undistorted_map(width, height, (fx, fy, cx, cy), tuple(float(c) for c in coeffs))
    for a in (xs, ys):
        a.setflags(write=False)
    return xs, ys


@lru_cache(maxsize=4)
def _coordinates32_of(width, height, fx, fy, cx, cy, coeffs):
    xs, ys = (a.astype(np.float32) for a in _coordinates(width, height, fx, fy, cx, cy, coeffs))
    for a in (xs, ys):
        a.setflags(write=False)
    return xs, ys


def _coordinates32(width, height, K, coeffs):
    """:func:`undistorted_coordinates` in float32, for the block sums (K and coeffs checked)."""
    return _coordinates32_of(width, height, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                             tuple(coeffs))


def lens_ceiling_plane(depth, K, distortion, start: CeilingPlane | None, row_step: int = 1,
                       seeds=None) -> CeilingPlane | None:
    """The ceiling plane fitted to ``depth`` back-projected through the lens.

    Parameters
    ----------
    depth : ndarray (H, W) float
        Planar depth along the optical axis [m]; 0 or non-finite where invalid.
    K : array_like (3, 3)
        Intrinsics [pixels].
    distortion : sequence of 5 numbers
        ``(k1, k2, p1, p2, k3)``.
    start : CeilingPlane or None
        The plane to start from when the seeds give none, e.g. the pinhole
        fit of the same depth image.
    row_step : int
        Use every pixel of every ``row_step``-th row.
    seeds : array_like (N, 3) or None
        Disks known to lie on the ceiling, rows (u, v, radius) [pixels] in the
        distorted image (the detected beacons): the plane through their depth
        pixels starts the fit, which grows from there over the ceiling, however
        much of the view walls fill (as the pinhole fit does).

    Returns
    -------
    CeilingPlane or None
        None when neither the seeds nor ``start`` lead to a plane that enough
        blocks agree on within 60 degrees of facing the camera.
    """
    from ._lens_kernels import _lens_block_sums, _lens_disk_sums, _lens_plane_fit, _solve_sums

    K = check_K(K)
    distortion = check_coefficients(distortion, "distortion")
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    if depth.ndim != 2:
        raise InputError(f"depth: expected an (H, W) array in metres, got shape {depth.shape}")
    h, w = depth.shape
    xs, ys = _coordinates32(w, h, K, distortion)
    sums = _lens_block_sums(depth, xs, ys, int(row_step), LENS_BLOCK_PX)
    plane = None
    if seeds is not None and len(seeds):
        t = _lens_disk_sums(depth, xs, ys, np.ascontiguousarray(seeds, dtype=float))
        coef, minv, sigma, ok = _solve_sums(t)
        if ok and t[0] >= MIN_SEED_PIXELS and _plane(coef, sigma, _MIN_INLIERS, True) is not None:
            floor = 2e-6 * abs(coef[2])  # float32 depth rounding, as the pinhole fit allows
            plane = _plane(*_lens_plane_fit(sums, coef, sigma, minv, _K_SIGMA, floor, _TRUST, _SEEDED_ITERATIONS))
    if plane is None and start is not None:
        coef = np.array(start.coefficients)
        fit = _lens_plane_fit(sums, coef, start.residual_scale, np.zeros((3, 3)), _K_SIGMA, 2e-6 * abs(coef[2]),
                              _TRUST, _ITERATIONS)
        plane = _plane(*fit)
    return plane


def _plane(coef, spread, n, ok) -> CeilingPlane | None:
    """The CeilingPlane of a lens fit's inverse-depth coefficients ``coef`` (the pinhole fit's
    rule, :func:`measure._plane_of`, with this module's inlier floor)."""
    return _plane_of(coef, spread, n, ok, _MIN_INLIERS)


def undistort_detections(detections: list[Detection], depth, K, distortion, plane: CeilingPlane | None,
                         row_step: int = 1) -> list[Detection]:
    """Pinhole detections of a frame taken through a lens, with their geometry undistorted.

    Parameters
    ----------
    detections : list of Detection
        What the pinhole detector found in the distorted image.
    depth : ndarray (H, W) float or None
        The frame's planar depth [m], or None.
    K : array_like (3, 3)
        Intrinsics [pixels].
    distortion : sequence of 5 numbers
        ``(k1, k2, p1, p2, k3)``.
    plane : CeilingPlane or None
        The pinhole detector's ceiling. With ``depth`` the plane is fitted
        again through the lens, from the beacons' disks, else from ``plane``
        when it was measured; when that fails too, ``plane`` is kept (an
        assumed flat ceiling, or the pinhole fit).
    row_step : int
        The lens plane fit uses every ``row_step``-th row of ``depth``.

    Returns
    -------
    list of Detection
        The same beacons in the same order, ``code``, ``u``, ``v``,
        ``radii_px`` and ``n_pixels`` unchanged, ``bearing``,
        ``point_camera``, ``range_m`` and ``normal_camera`` undistorted. A
        beacon whose centre lies beyond the range where the lens model can be
        inverted is left out (it has no bearing).
    """
    coeffs = check_coefficients(distortion, "distortion")
    K = check_K(K)
    if depth is not None and detections:
        start = plane if plane is not None and plane.measured else None
        seeds = [(d.u, d.v, d.radii_px[0]) for d in detections]
        plane = lens_ceiling_plane(depth, K, coeffs, start, row_step, seeds) or plane
    from ._lens_kernels import _lens_centres

    # a detection's (u, v) is the centre of its outer disk's area in the image; through a lens
    # that area is not symmetric about the image of the disk's centre, so the shift, a few
    # hundredths of a pixel near the corners of a k1 = 0.1 lens, is taken out before undistorting
    uv = np.array([(d.u, d.v) for d in detections], dtype=float).reshape(-1, 2)
    radius = np.array([d.radii_px[0] for d in detections], dtype=float)
    xy = _lens_centres(uv, radius, (float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])),
                       tuple(float(c) for c in coeffs))
    a = b = c = 0.0
    if plane is not None:
        a, b, c = plane.coefficients
    normal = plane.normal if plane is not None and plane.measured else None
    out = []
    for d, (x, y) in zip(detections, xy.tolist()):
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        norm = math.sqrt(x * x + y * y + 1.0)
        point = None
        if plane is not None and a * x + b * y + c > 0:
            z = 1.0 / (a * x + b * y + c)
            point = (x * z, y * z, z)
        out.append(Detection(
            code=d.code, u=d.u, v=d.v, radii_px=d.radii_px, bearing=(x / norm, y / norm, 1.0 / norm),
            point_camera=point,
            range_m=None if point is None else math.sqrt(point[0] ** 2 + point[1] ** 2 + point[2] ** 2),
            normal_camera=normal, n_pixels=d.n_pixels))
    return out
