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
(:func:`omniloc.render._kernels._pixel_colour`). The lens maps a pixel's
straight edges to curves; over one pixel they depart from the chords by the
lens's second derivative times a pixel squared, about 1e-4 pixel for k1 = 0.1.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import prange

from .._jit import njit
from ..geometry.distortion import distort_point_kernel, undistort_point_kernel
from ._kernels import (_FALSE, _GOLDEN, _NONE, CEILING, Disks, NoiseInput, _claim_row, _noise_row,
                       _noise_setup, _pixel_box, _pixel_colour, _quad_area, _splitmix64)

#: Undistorted normalized coordinates of the pixel centres (H, W, 2) and pixel corners (H + 1, W + 1, 2).
LensRays = namedtuple("LensRays", ["centres", "corners"])
#: One camera pose: R (3, 3) world-from-camera rotation, c (3,) optical centre [m], bbox (B, 4) beacon and
#: obox (N, 4) object image boxes (rows [v0, v1), columns [u0, u1)).
LensView = namedtuple("LensView", ["R", "c", "bbox", "obox"])
#: The scene: room box lo, hi (3,) [m]; templates (6, 3 W) face colours; beacon centres (B, 2) [m],
#: radii (B, R) [m], nrings (B,), ring_rgb (B, R, 3) uint8; ceiling_rgb (3,) float.
#: objects (N, O_COLUMNS): the ceiling clutter, one row per object (columns O_*).
LensScene = namedtuple("LensScene", ["lo", "hi", "templates", "centres", "radii", "nrings", "ring_rgb", "ceiling_rgb",
                                     "objects"])

# Columns of the object table: shape code, centre x, y [m], cos and sin of the length's direction,
# half length, half width or radius [m], lowest z, top z [m], colour r, g, b, emitter (1: a lamp).
(O_SHAPE, O_X, O_Y, O_COS, O_SIN, O_HL, O_HW, O_Z0, O_Z1, O_R, O_G, O_B, O_EMIT) = range(13)
O_COLUMNS = 13
SHAPE_RECT, SHAPE_DISK, SHAPE_CYLINDER, SHAPE_BOX = 0, 1, 2, 3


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
            x, y = undistort_point_kernel((u - 0.5 - cx) / fx, (v - 0.5 - cy) / fy, k1, k2, p1, p2, k3)
            corners[v, u, 0] = x
            corners[v, u, 1] = y
            if v < height and u < width:
                x, y = undistort_point_kernel((u - cx) / fx, (v - cy) / fy, k1, k2, p1, p2, k3)
                centres[v, u, 0] = x
                centres[v, u, 1] = y
    return LensRays(centres, corners)


#: What the image boxes need of the camera: K (3, 3) intrinsics, k (k1, k2, p1, p2, k3) distortion,
#: extent (r_max, x0, x1, y0, y1): the largest undistorted radius in the image (beyond it the lens
#: model may fold back) and the image's undistorted bounding box, size (width, height) [px].
LensCamera = namedtuple("LensCamera", ["K", "k", "extent", "size"])
#: The accumulator of :func:`_project_point`: pixel extent, then undistorted normalized extent.
(A_UMIN, A_UMAX, A_VMIN, A_VMAX, A_X0, A_X1, A_Y0, A_Y1) = range(8)
#: What :func:`_project_point` found: in view, beyond r_max, behind the camera.
SEEN, BEYOND, BEHIND = 0, 1, 2


@njit(inner=True)
def _extent_start():
    """An empty accumulator for :func:`_project_point` (A_* layout)."""
    acc = np.empty(8)
    for i in range(0, 8, 2):
        acc[i] = np.inf
        acc[i + 1] = -np.inf
    return acc


@njit(inner=True)
def _project_point(R, cam, d, acc):
    """Project a world point through the lens: ``d`` = (dx, dy, dz) [m] from the optical centre, ``R`` (3, 3)
    the world-from-camera rotation.

    Widens ``acc`` (A_* layout) by the point's undistorted normalized coordinates and
    its pixel. Returns SEEN, BEYOND (outside r_max, where the lens model may fold back:
    only the normalized extent is widened) or BEHIND (behind the image plane: ``acc``
    is left as it is). ``cam``: LensCamera.
    """
    dx, dy, dz = d
    px = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz
    py = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz
    pz = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz
    if pz <= 1e-9 * (abs(px) + abs(py) + abs(pz)):
        return BEHIND
    xn = px / pz
    yn = py / pz
    acc[A_X0] = min(acc[A_X0], xn)
    acc[A_X1] = max(acc[A_X1], xn)
    acc[A_Y0] = min(acc[A_Y0], yn)
    acc[A_Y1] = max(acc[A_Y1], yn)
    r_max = cam.extent[0]
    if xn * xn + yn * yn > r_max * r_max:
        return BEYOND
    k1, k2, p1, p2, k3 = cam.k
    xd, yd = distort_point_kernel(xn, yn, k1, k2, p1, p2, k3)
    K = cam.K
    u = K[0, 0] * xd + K[0, 2]
    v = K[1, 1] * yd + K[1, 2]
    acc[A_UMIN] = min(acc[A_UMIN], u)
    acc[A_UMAX] = max(acc[A_UMAX], u)
    acc[A_VMIN] = min(acc[A_VMIN], v)
    acc[A_VMAX] = max(acc[A_VMAX], v)
    return SEEN


@njit(inner=True)
def _lens_box(out, acc, whole, behind, cam):
    """Write into ``out`` (4,) the image box of a point set projected by :func:`_project_point` into ``acc``.

    ``whole``: some point was BEYOND, ``behind``: some point was BEHIND (the projection
    stopped there). Out of view (its undistorted box misses the image's) leaves ``out``
    empty; ``whole`` or ``behind`` give the whole image (its pixels are then tested one
    by one); else its pixel extent with 2 px of margin, which covers the curvature of
    the set's edges through the lens.
    """
    _, ex0, ex1, ey0, ey1 = cam.extent
    width, height = cam.size
    if not behind and (acc[A_X1] < ex0 or acc[A_X0] > ex1 or acc[A_Y1] < ey0 or acc[A_Y0] > ey1):
        return
    if whole or behind:
        out[1] = height
        out[3] = width
        return
    _pixel_box(out, acc[A_VMIN], acc[A_VMAX], acc[A_UMIN], acc[A_UMAX], height, width)


@njit(inner=True)
def _points_box(out, R, cam, d):
    """Write into ``out`` (4,) the image box of the points ``d`` (N, 3) [m, from the optical centre]
    (:func:`_project_point`, then :func:`_lens_box`)."""
    acc = _extent_start()
    whole = False
    behind = False
    for j in range(d.shape[0]):
        seen = _project_point(R, cam, (d[j, 0], d[j, 1], d[j, 2]), acc)
        if seen == BEHIND:
            behind = True
            break
        whole = whole or seen == BEYOND
    _lens_box(out, acc, whole, behind, cam)


@njit(keep_gil=True)
def beacon_boxes(R, c, ceiling_z, centres, outer_radii, cam, polygon):
    """Image boxes (B, 4) int64: rows [v0, v1) and columns [u0, u1) holding every pixel that touches a beacon.

    The outline ``polygon`` (N, 2) (unit, circumscribing) of each beacon's outer
    disk, at ``outer_radii`` (B,) [m] around ``centres`` (B, 2) [m] on the ceiling
    at height ``ceiling_z`` [m], is projected through the lens (:func:`_points_box`)
    from the camera at ``c`` (3,) [m] with rotation ``R`` (3, 3); ``cam``: LensCamera
    (a named or a plain tuple in field order).
    """
    cam = LensCamera(*cam)
    B = centres.shape[0]
    bbox = np.zeros((B, 4), dtype=np.int64)
    d = np.empty((polygon.shape[0], 3))
    for b in range(B):
        for j in range(polygon.shape[0]):
            d[j, 0] = centres[b, 0] + outer_radii[b] * polygon[j, 0] - c[0]
            d[j, 1] = centres[b, 1] + outer_radii[b] * polygon[j, 1] - c[1]
            d[j, 2] = ceiling_z - c[2]
        _points_box(bbox[b], R, cam, d)
    return bbox


@njit(inner=True)
def _ceiling_point(R, c, a, x, y):
    """Ceiling point (X, Y) [m] of the ray with undistorted normalized (x, y), and whether it hits in front."""
    d0 = R[0, 0] * x + R[0, 1] * y + R[0, 2]
    d1 = R[1, 0] * x + R[1, 1] * y + R[1, 2]
    d2 = R[2, 0] * x + R[2, 1] * y + R[2, 2]
    if not d2 > 0.0:
        return 0.0, 0.0, False
    t = a / d2
    return c[0] + t * d0, c[1] + t * d1, True


@njit(inner=True)
def _footprint(view, lens, a, u, v, bx, by):
    """Pixel (u, v)'s ceiling footprint relative to (bx, by): 8-tuple of corners, its area [m^2], ok."""
    corners = lens.corners
    x0, y0, h0 = _ceiling_point(view.R, view.c, a, corners[v, u, 0], corners[v, u, 1])
    x1, y1, h1 = _ceiling_point(view.R, view.c, a, corners[v, u + 1, 0], corners[v, u + 1, 1])
    x2, y2, h2 = _ceiling_point(view.R, view.c, a, corners[v + 1, u + 1, 0], corners[v + 1, u + 1, 1])
    x3, y3, h3 = _ceiling_point(view.R, view.c, a, corners[v + 1, u, 0], corners[v + 1, u, 1])
    ok = h0 and h1 and h2 and h3
    quad = (x0 - bx, y0 - by, x1 - bx, y1 - by, x2 - bx, y2 - by, x3 - bx, y3 - by)
    return quad, _quad_area(quad), ok


@njit(inner=True)
def _axis_exit(d, lo, hi):
    """(t, upper) of the ray t * d leaving lo <= t d <= hi on one axis (inf when d = 0)."""
    if d > 0.0:
        return hi / d, 1
    if d < 0.0:
        return lo / d, 0
    return np.inf, 0


@njit(inner=True)
def _background(flat, depth, v, view, scene, lens, faces):
    """Walls, floor and ceiling of row v, one ray per pixel centre; the exit face of each pixel into ``faces``.

    The exit face is the axis whose bound the ray reaches first (as _kernels._exit_face, written out per axis).
    """
    W = depth.shape[1]
    R = view.R
    c = view.c
    lo = scene.lo
    hi = scene.hi
    l0, l1, l2 = lo[0] - c[0], lo[1] - c[1], lo[2] - c[2]
    h0, h1, h2 = hi[0] - c[0], hi[1] - c[1], hi[2] - c[2]
    r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
    r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
    r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
    templates = scene.templates
    for u in range(W):
        x = lens.centres[v, u, 0]
        y = lens.centres[v, u, 1]
        tx, ux = _axis_exit(r00 * x + r01 * y + r02, l0, h0)
        ty, uy = _axis_exit(r10 * x + r11 * y + r12, l1, h1)
        tz, uz = _axis_exit(r20 * x + r21 * y + r22, l2, h2)
        t = tx
        face = ux
        if ty < t:
            t = ty
            face = 2 + uy
        if tz < t:
            t = tz
            face = 4 + uz
        depth[v, u] = t
        faces[u] = face
        flat[v, 3 * u] = templates[face, 3 * u]
        flat[v, 3 * u + 1] = templates[face, 3 * u + 1]
        flat[v, 3 * u + 2] = templates[face, 3 * u + 2]


@njit(inner=True)
def _beacons(flat, v, view, scene, lens, faces):
    """Paint the beacons onto the ceiling pixels of row v (``faces``: each pixel's exit face).

    A pixel's colour is the disks' exact coverage of its footprint, the quadrilateral of
    its four corner rays' ceiling points (:func:`omniloc.render._kernels._pixel_colour`).
    """
    disks = Disks(scene.radii, scene.nrings, scene.ring_rgb, scene.ceiling_rgb)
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
            # cheap rejection from one corner: a pixel footprint's corners lie within a few times
            # the distance of any one of them from its centre point
            cx0, cy0, ok0 = _ceiling_point(view.R, view.c, a, lens.corners[v, u, 0], lens.corners[v, u, 1])
            if ok0:
                reach = R0 + 3.0 * math.hypot(cx0 - px, cy0 - py)
                if qx * qx + qy * qy >= reach * reach:
                    continue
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
            cr, cg, cb = _pixel_colour(disks, b, (qx, qy, h), (_FALSE, quad, area, 0.0, 0.0, 0.0, 0.0), (_NONE, 0.0))
            flat[v, 3 * u] = cr
            flat[v, 3 * u + 1] = cg
            flat[v, 3 * u + 2] = cb


@njit(inner=True)
def _slab(o, d, lo, hi, t0, t1):
    """Clip the ray interval [t0, t1] to lo <= o + t d <= hi (one axis)."""
    if d == 0.0:
        if o < lo or o > hi:
            return 1.0, 0.0
        return t0, t1
    a = (lo - o) / d
    b = (hi - o) / d
    if a > b:
        a, b = b, a
    return max(t0, a), min(t1, b)


@njit(inner=True)
def _hit_object(ob, c, d):
    """Ray parameter t > 0 of the first hit of the ray c + t d with object row ``ob``; inf when it misses."""
    ox = c[0] - ob[O_X]
    oy = c[1] - ob[O_Y]
    cs = ob[O_COS]
    sn = ob[O_SIN]
    px = cs * ox + sn * oy  # ray in the object's frame: x along its length
    py = -sn * ox + cs * oy
    dx = cs * d[0] + sn * d[1]
    dy = -sn * d[0] + cs * d[1]
    shape = int(ob[O_SHAPE])
    hl = ob[O_HL]
    hw = ob[O_HW]
    if shape == SHAPE_RECT or shape == SHAPE_DISK:
        if not d[2] > 0.0:
            return np.inf
        t = (ob[O_Z0] - c[2]) / d[2]
        x = px + t * dx
        y = py + t * dy
        inside = (abs(x) <= hl and abs(y) <= hw) if shape == SHAPE_RECT else (x * x + y * y <= hw * hw)
        return t if (t > 0.0 and inside) else np.inf
    if shape == SHAPE_BOX:
        t0, t1 = _slab(px, dx, -hl, hl, 0.0, np.inf)
        t0, t1 = _slab(py, dy, -hw, hw, t0, t1)
        t0, t1 = _slab(c[2], d[2], ob[O_Z0], ob[O_Z1], t0, t1)
        return t0 if (t0 <= t1 and t0 > 0.0) else np.inf
    # a cylinder along x of radius hw about (y, z) = (0, zc), between the caps x = +-hl
    zc = 0.5 * (ob[O_Z0] + ob[O_Z1])
    oz = c[2] - zc
    best = np.inf
    a = dy * dy + d[2] * d[2]
    if a > 0.0:
        b = py * dy + oz * d[2]
        q = py * py + oz * oz - hw * hw
        disc = b * b - a * q
        if disc >= 0.0:
            sq = math.sqrt(disc)
            for t in ((-b - sq) / a, (-b + sq) / a):
                if t > 0.0 and abs(px + t * dx) <= hl and t < best:
                    best = t
    if dx != 0.0:
        for cap in (-hl, hl):
            t = (cap - px) / dx
            if 0.0 < t < best:
                y = py + t * dy
                z = oz + t * d[2]
                if y * y + z * z <= hw * hw:
                    best = t
    return best


@njit(inner=True)
def _objects(flat, depth, v, view, scene, lens, faces, emit):
    """Draw the objects over row v: where a pixel's centre ray hits one before the room, its colour and depth.

    ``faces[u]`` becomes -1 there (no beacon is drawn over it); ``emit[u]`` is 1
    where the nearest hit is a lamp (drawn at full white after the sensor model).
    """
    obox = view.obox
    objects = scene.objects
    for u in range(depth.shape[1]):
        emit[u] = 0
    for k in range(objects.shape[0]):
        if v < obox[k, 0] or v >= obox[k, 1]:
            continue
        for u in range(obox[k, 2], obox[k, 3]):
            x = lens.centres[v, u, 0]
            y = lens.centres[v, u, 1]
            R = view.R
            d = (R[0, 0] * x + R[0, 1] * y + R[0, 2], R[1, 0] * x + R[1, 1] * y + R[1, 2],
                 R[2, 0] * x + R[2, 1] * y + R[2, 2])
            t = _hit_object(objects[k], view.c, d)
            # on-ceiling objects (drop 0) win the tie with the ceiling
            if t <= depth[v, u] * (1.0 + 1e-6):  # (depth is float32)
                depth[v, u] = t
                faces[u] = -1
                emit[u] = 1 if objects[k, O_EMIT] > 0.0 else 0
                flat[v, 3 * u] = np.uint8(objects[k, O_R])
                flat[v, 3 * u + 1] = np.uint8(objects[k, O_G])
                flat[v, 3 * u + 2] = np.uint8(objects[k, O_B])


@njit(keep_gil=True)
def object_boxes(R, c, objects, cam):
    """Image boxes (N, 4) of the objects (see :func:`beacon_boxes`) from the 8 corners of their bounding boxes."""
    cam = LensCamera(*cam)
    N = objects.shape[0]
    box = np.zeros((N, 4), dtype=np.int64)
    d = np.empty((8, 3))
    for n in range(N):
        ob = objects[n]
        for j in range(8):
            lx = ob[O_HL] if j & 1 else -ob[O_HL]
            ly = ob[O_HW] if j & 2 else -ob[O_HW]
            d[j, 0] = ob[O_X] + ob[O_COS] * lx - ob[O_SIN] * ly - c[0]
            d[j, 1] = ob[O_Y] + ob[O_SIN] * lx + ob[O_COS] * ly - c[1]
            d[j, 2] = (ob[O_Z1] if j & 4 else ob[O_Z0]) - c[2]
        _points_box(box[n], R, cam, d)
    return box


@njit
def render_rows(sets, rgb, depth, view, scene, lens, noise):
    """Fill rgb (H, W, 3) uint8 and depth (H, W) float32 through the lens, the rows
    :func:`omniloc.render._kernels._claim_row` gives out (``sets`` = (work, n, wait, calls), see there).

    ``view`` LensView, ``scene`` LensScene, ``lens`` LensRays, ``noise`` _kernels.NoiseInput,
    each a named or a plain tuple in field order (see _kernels); the same camera model
    and random windows as the undistorted renderer.
    """
    view = LensView(*view)
    scene = LensScene(*scene)
    lens = LensRays(*lens)
    noise = NoiseInput(*noise)
    H, W = depth.shape
    flat = rgb.reshape(H, W * 3)
    faces = np.empty(W, np.int64)
    emit = np.zeros(W, np.int64)
    noisy, p, col_x, ncy = _noise_setup(noise.params, W)
    span = np.uint64(noise.table.shape[0] - 5 * W if noise.table.shape[0] > 5 * W else 1)
    v = _claim_row(sets, H, _NONE)
    while v < H:
        _background(flat, depth, v, view, scene, lens, faces)
        if scene.objects.shape[0] > 0:
            _objects(flat, depth, v, view, scene, lens, faces, emit)
        if view.bbox.shape[0] > 0:
            _beacons(flat, v, view, scene, lens, faces)
        if noisy:
            off = _splitmix64(noise.key + np.uint64(v) * _GOLDEN) % span
            _noise_row(flat, depth, v, W, noise.table, off, col_x, v - ncy, p)
        for u in range(W):  # lamps saturate the sensor whatever the exposure
            if emit[u]:
                flat[v, 3 * u] = 255
                flat[v, 3 * u + 1] = 255
                flat[v, 3 * u + 2] = 255
        v = _claim_row(sets, H, v)


@njit(parallel=True)
def render_parallel(sets, rgb, depth, view, scene, lens, noise):
    """:func:`render_rows` on numba's threads, one call per thread (see ``_kernels._render_parallel``)."""
    for _ in prange(sets[3]):
        render_rows(sets, rgb, depth, view, scene, lens, noise)
