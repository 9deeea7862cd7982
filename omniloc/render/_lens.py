"""Numba kernels that render through lens distortion (private; see :mod:`omniloc.render.renderer`).

With distortion the rays of an image row are no longer affine in the column,
so the row-run scheme of :mod:`omniloc.render._kernels` does not apply; here
every pixel has its own ray. The undistorted normalized coordinates (x, y) of
every pixel centre and every pixel corner are computed once per camera
(:func:`lens_rays`, the exact inverse of the Brown-Conrady model of
:mod:`omniloc.geometry.distortion`). The world direction of a ray is
``d = R_world_camera @ (x, y, 1)``: its third camera coordinate is 1, so the
ray parameter of a hit point is the planar depth along the optical axis, as in
the undistorted renderer.

Per pixel: the centre ray decides the surface and the depth. On the ceiling
near a beacon, the pixel's footprint is the quadrilateral of its four corner
rays' ceiling points and the colour is the disks' exact coverage of it
(:func:`omniloc.render._kernels._disk_quad_area`). The lens maps a pixel's
straight edges to curves; over one pixel they depart from the chords by the
lens's second derivative times a pixel squared, about 1e-4 pixel for k1 = 0.1.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import prange

from .._jit import njit
from ..geometry._distortion_kernels import _distort_point, _undistort_point
from ._kernels import CEILING, _GOLDEN, _disk_quad_area, _exit_face, _noise_row, _noise_setup, _splitmix64, _to_u8

#: Undistorted normalized coordinates of the pixel centres (H, W, 2) and pixel corners (H + 1, W + 1, 2).
LensRays = namedtuple("LensRays", ["centres", "corners"])
#: One camera pose: R (3, 3) world-from-camera rotation, c (3,) optical centre [m], bbox (B, 4) beacon boxes.
LensView = namedtuple("LensView", ["R", "c", "bbox"])
#: The scene: room box lo, hi (3,) [m]; templates (6, 3 W) face colours; beacon centres (B, 2) [m],
#: radii (B, R) [m], nrings (B,), ring_rgb (B, R, 3) uint8; ceiling_rgb (3,) float.
LensScene = namedtuple("LensScene", ["lo", "hi", "templates", "centres", "radii", "nrings", "ring_rgb", "ceiling_rgb"])
#: Noise: params (empty or N_PARAMS), key (uint64), table (int16 deviates); see _kernels._noise_row.
NoiseInput = namedtuple("NoiseInput", ["params", "key", "table"])


@njit
def lens_rays(fx, fy, cx, cy, width, height, k):
    """LensRays of a camera: undistorted (x, y) of every pixel centre and corner; NaN where the lens folds.

    ``k``: the coefficients (k1, k2, p1, p2, k3). Pixel (u, v) has its centre at
    (u, v) and its corners at (u +- 1/2, v +- 1/2).
    """
    k1, k2, p1, p2, k3 = k
    centres = np.empty((height, width, 2))
    corners = np.empty((height + 1, width + 1, 2))
    for v in range(height + 1):
        for u in range(width + 1):
            x, y = _undistort_point((u - 0.5 - cx) / fx, (v - 0.5 - cy) / fy, k1, k2, p1, p2, k3)
            corners[v, u, 0] = x
            corners[v, u, 1] = y
            if v < height and u < width:
                x, y = _undistort_point((u - cx) / fx, (v - cy) / fy, k1, k2, p1, p2, k3)
                centres[v, u, 0] = x
                centres[v, u, 1] = y
    return LensRays(centres, corners)


@njit
def beacon_boxes(R, c, ceiling_z, centres, outer_radii, K, k, r_max, size, polygon):
    """Image boxes (B, 4) int64: rows [v0, v1) and columns [u0, u1) holding every pixel that touches a beacon.

    The outline ``polygon`` (N, 2) (unit, circumscribing) of each beacon's outer
    disk is projected through the lens. A beacon with an outline point behind
    the camera, or farther off axis than ``r_max`` (the largest undistorted
    radius in the image, beyond which the lens model may fold back), gets the
    whole image: its pixels are then tested one by one. ``size`` = (width, height).
    """
    k1, k2, p1, p2, k3 = k
    width, height = size
    B = centres.shape[0]
    bbox = np.zeros((B, 4), dtype=np.int64)
    a = ceiling_z - c[2]
    for b in range(B):
        umin = np.inf
        umax = -np.inf
        vmin = np.inf
        vmax = -np.inf
        whole = False
        for j in range(polygon.shape[0]):
            dx = centres[b, 0] + outer_radii[b] * polygon[j, 0] - c[0]
            dy = centres[b, 1] + outer_radii[b] * polygon[j, 1] - c[1]
            px = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * a
            py = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * a
            pz = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * a
            if pz <= 1e-9 * (abs(px) + abs(py) + abs(pz)):
                whole = True
                break
            xn = px / pz
            yn = py / pz
            if xn * xn + yn * yn > r_max * r_max:
                whole = True
                break
            xd, yd = _distort_point(xn, yn, k1, k2, p1, p2, k3)
            u = K[0, 0] * xd + K[0, 2]
            v = K[1, 1] * yd + K[1, 2]
            umin = min(umin, u)
            umax = max(umax, u)
            vmin = min(vmin, v)
            vmax = max(vmax, v)
        if whole:
            bbox[b, 1] = height
            bbox[b, 3] = width
            continue
        # the polygon circumscribes the disk; 2 px of margin cover its chords' curvature through the lens
        v0 = max(math.floor(vmin - 2.0), 0.0)
        v1 = min(math.ceil(vmax + 2.0) + 1.0, float(height))
        u0 = max(math.floor(umin - 2.0), 0.0)
        u1 = min(math.ceil(umax + 2.0) + 1.0, float(width))
        if v1 > v0 and u1 > u0:
            bbox[b, 0] = int(v0)
            bbox[b, 1] = int(v1)
            bbox[b, 2] = int(u0)
            bbox[b, 3] = int(u1)
    return bbox


@njit
def _ceiling_point(R, c, a, x, y):
    """Ceiling point (X, Y) [m] of the ray with undistorted normalized (x, y), and whether it hits in front."""
    d0 = R[0, 0] * x + R[0, 1] * y + R[0, 2]
    d1 = R[1, 0] * x + R[1, 1] * y + R[1, 2]
    d2 = R[2, 0] * x + R[2, 1] * y + R[2, 2]
    if not d2 > 0.0:
        return 0.0, 0.0, False
    t = a / d2
    return c[0] + t * d0, c[1] + t * d1, True


@njit
def _footprint(view, lens, a, u, v, bx, by):
    """Pixel (u, v)'s ceiling footprint relative to (bx, by): 8-tuple of corners, its area [m^2], ok."""
    corners = lens.corners
    x0, y0, h0 = _ceiling_point(view.R, view.c, a, corners[v, u, 0], corners[v, u, 1])
    x1, y1, h1 = _ceiling_point(view.R, view.c, a, corners[v, u + 1, 0], corners[v, u + 1, 1])
    x2, y2, h2 = _ceiling_point(view.R, view.c, a, corners[v + 1, u + 1, 0], corners[v + 1, u + 1, 1])
    x3, y3, h3 = _ceiling_point(view.R, view.c, a, corners[v + 1, u, 0], corners[v + 1, u, 1])
    ok = h0 and h1 and h2 and h3
    x0, y0, x1, y1, x2, y2, x3, y3 = x0 - bx, y0 - by, x1 - bx, y1 - by, x2 - bx, y2 - by, x3 - bx, y3 - by
    area = 0.5 * abs((x0 * y1 - x1 * y0) + (x1 * y2 - x2 * y1) + (x2 * y3 - x3 * y2) + (x3 * y0 - x0 * y3))
    return (x0, y0, x1, y1, x2, y2, x3, y3), area, ok


@njit
def _beacon_pixel(scene, b, qx, qy, h, quad, area):
    """Colour of a ceiling pixel near beacon b: (qx, qy) its centre ray's point, ``quad`` its footprint (relative [m]).

    colour = sum over annuli of (coverage of disk k - coverage of disk k + 1) * colour,
    where a disk whose edge is farther than the footprint's radius ``h`` [m] from
    (qx, qy) covers 0 or 1 and any other its exact area over the footprint
    (``area`` [m^2]; 0: a degenerate footprint, where the centre point decides).
    """
    r2 = qx * qx + qy * qy
    radii = scene.radii
    acc0 = 0.0
    acc1 = 0.0
    acc2 = 0.0
    cov_prev = 1.0
    nr = scene.nrings[b]
    for k in range(nr + 1):
        if k == nr:
            cov = 0.0
        else:
            Rk = radii[b, k]
            if r2 >= (Rk + h) * (Rk + h):
                cov = 0.0
            elif Rk > h and r2 <= (Rk - h) * (Rk - h):
                cov = 1.0
            elif area > 0.0:
                cov = _disk_quad_area(Rk, quad[0], quad[1], quad[2], quad[3], quad[4], quad[5], quad[6], quad[7])
                cov = min(max(cov / area, 0.0), 1.0)
            else:
                cov = 1.0 if r2 <= Rk * Rk else 0.0
        wk = cov_prev - cov
        if wk != 0.0:
            if k == 0:
                acc0 += wk * scene.ceiling_rgb[0]
                acc1 += wk * scene.ceiling_rgb[1]
                acc2 += wk * scene.ceiling_rgb[2]
            else:
                acc0 += wk * scene.ring_rgb[b, k - 1, 0]
                acc1 += wk * scene.ring_rgb[b, k - 1, 1]
                acc2 += wk * scene.ring_rgb[b, k - 1, 2]
        cov_prev = cov
        if cov == 0.0:
            break
    return _to_u8(acc0), _to_u8(acc1), _to_u8(acc2)


@njit
def _background(flat, depth, v, view, scene, lens, faces):
    """Walls, floor and ceiling of row v, one ray per pixel centre; the exit face of each pixel into ``faces``."""
    W = depth.shape[1]
    R = view.R
    c = view.c
    alo = (scene.lo[0] - c[0], scene.lo[1] - c[1], scene.lo[2] - c[2])
    ahi = (scene.hi[0] - c[0], scene.hi[1] - c[1], scene.hi[2] - c[2])
    for u in range(W):
        x = lens.centres[v, u, 0]
        y = lens.centres[v, u, 1]
        d = (R[0, 0] * x + R[0, 1] * y + R[0, 2], R[1, 0] * x + R[1, 1] * y + R[1, 2], R[2, 0] * x + R[2, 1] * y + R[2, 2])
        face = _exit_face(alo, ahi, d)
        axis = face // 2
        bound = ahi[axis] if face % 2 else alo[axis]
        depth[v, u] = bound / d[axis]
        faces[u] = face
        flat[v, 3 * u] = scene.templates[face, 3 * u]
        flat[v, 3 * u + 1] = scene.templates[face, 3 * u + 1]
        flat[v, 3 * u + 2] = scene.templates[face, 3 * u + 2]


@njit
def _beacons(flat, v, view, scene, lens, faces):
    """Paint the beacons onto the ceiling pixels of row v (``faces``: each pixel's exit face)."""
    bbox = view.bbox
    a = scene.hi[2] - view.c[2]
    for b in range(bbox.shape[0]):
        if v < bbox[b, 0] or v >= bbox[b, 1]:
            continue
        bx = scene.centres[b, 0]
        by = scene.centres[b, 1]
        R0 = scene.radii[b, 0]
        for u in range(bbox[b, 2], bbox[b, 3]):
            if faces[u] != CEILING:
                continue
            px, py, ok = _ceiling_point(view.R, view.c, a, lens.centres[v, u, 0], lens.centres[v, u, 1])
            if not ok:
                continue
            qx = px - bx
            qy = py - by
            quad, area, ok = _footprint(view, lens, a, u, v, bx, by)
            if not ok:  # a corner ray misses the ceiling: the centre ray's point decides
                quad = (qx, qy, qx, qy, qx, qy, qx, qy)
                area = 0.0
            h2 = 0.0  # the footprint's radius about the centre ray's point
            for j in range(4):
                ex = quad[2 * j] - qx
                ey = quad[2 * j + 1] - qy
                h2 = max(h2, ex * ex + ey * ey)
            h = math.sqrt(h2) * (1.0 + 1e-9) + 1e-12
            if qx * qx + qy * qy >= (R0 + h) * (R0 + h):
                continue
            cr, cg, cb = _beacon_pixel(scene, b, qx, qy, h, quad, area)
            flat[v, 3 * u] = cr
            flat[v, 3 * u + 1] = cg
            flat[v, 3 * u + 2] = cb


@njit
def render_rows(first, step, rgb, depth, view, scene, lens, noise):
    """Fill rows first, first + step, ... of rgb (H, W, 3) uint8 and depth (H, W) float32 through the lens.

    ``view`` LensView, ``scene`` LensScene, ``lens`` LensRays, ``noise`` NoiseInput
    (the same camera model and random windows as the undistorted renderer).
    """
    H, W = depth.shape
    flat = rgb.reshape(H, W * 3)
    faces = np.empty(W, np.int64)
    noisy, p, col_x, ncy = _noise_setup(noise.params, W)
    span = np.uint64(max(noise.table.shape[0] - 5 * W, 1))
    for v in range(first, H, step):
        _background(flat, depth, v, view, scene, lens, faces)
        if view.bbox.shape[0] > 0:
            _beacons(flat, v, view, scene, lens, faces)
        if noisy:
            off = _splitmix64(noise.key + np.uint64(v) * _GOLDEN) % span
            _noise_row(flat, depth, v, W, noise.table, off, col_x, v - ncy, p)


@njit(parallel=True)
def render_parallel(rgb, depth, view, scene, lens, noise, nchunks):
    """:func:`render_rows` on all rows in ``nchunks`` interleaved row sets, on numba's threads."""
    for ch in prange(nchunks):
        render_rows(ch, nchunks, rgb, depth, view, scene, lens, noise)
