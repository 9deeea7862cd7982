"""Numba kernels of the ray-cast renderer (private; see :mod:`omniloc.render.renderer`).

Geometry. The ray of pixel (u, v) has world direction ``d = M @ (u, v, 1)`` with
``M = R_world_camera @ inv(K)``; its third camera coordinate is 1, so the ray
parameter ``t`` of a hit point ``c + t d`` *is* the planar depth. The room is a
box ``lo <= p <= hi`` with the camera inside, so every ray leaves it through
exactly one face: the one with the smallest ``t``. Along an image row ``d`` is
affine in ``u`` and the exit face changes only where two faces' ``t`` are
equal, which is again a linear equation in ``u``. Each row is therefore cut at
those (at most 15) break points into runs of one face, filled with a colour
template and ``t = (bound - c_i) / d_i(u)``.

Beacons. Disks lie on the ceiling; a pixel whose centre ray hits the ceiling
takes the coverage-weighted colour of the disks its footprint overlaps. The
footprint of a pixel on the ceiling is exactly the quadrilateral of its four
corner rays. For an upright camera it is an axis-aligned rectangle in
camera-aligned ceiling coordinates and the disk/rectangle area has a closed
form (:func:`_disk_rect_area`); otherwise the exact disk/polygon area is used
(:func:`_disk_quad_area`). Only pixels within a footprint radius of a disk edge
pay for either.

Rows. Each output row is made in place: background runs, then the beacons
(solid interiors as plain fills, exact coverage only in the bands of columns a
disk edge crosses, see :func:`_upright_beacon_row`), then the noise while the
row is still in cache. The row loop indexes the output arrays directly
(``flat[v, i]``) and makes no views or temporaries. Noise. The realistic profile is applied to the clean row.
Normal deviates come from a fixed table (see noise.normal_table): each row
reads a contiguous window of it, placed by a counter-based hash (SplitMix64 of
``key + row * golden``, ``key`` drawn from the caller's Generator for every
frame). Contiguous windows keep the loops vectorised, which a per-pixel
random draw would not. Same key, same image.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from llvmlite import ir
from numba import prange, types
from numba.core import cgutils
from numba.extending import intrinsic

from .._jit import njit

# Faces: 2 * axis + (1 if the upper bound else 0) -> x-, x+, y-, y+, floor, ceiling.
CEILING = 5

# SplitMix64 constants.
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)

# Noise parameter vector layout (see renderer._noise_vector).
# N_WB_R, N_WB_G, N_WB_B: per-channel gains (white balance) folded into the column factors.
(N_GAIN, N_GX, N_GY, N_VIG, N_CX, N_CY, N_BLACK, N_SD0, N_SD1, N_DEPTH_K, N_INVALID, N_QUANTUM,
 N_WB_R, N_WB_G, N_WB_B) = range(15)
N_PARAMS = 15
#: The noise table holds round(TABLE_SCALE * N(0, 1)) as int16.
TABLE_SCALE = 4096.0

# Named inputs of the kernels. Python hands them to the entry kernels as plain tuples (``tuple(x)``),
# which numba's dispatcher types several times faster than named ones, and the entry kernels
# name them again (``RoomView(*room)``): the field order lives only in these definitions.
#: The beacons' disks: radii (B, R) [m], nrings (B,), ring_rgb (B, R, 3) uint8, largest disk first;
#: ceiling (3,) float, the colour around them.
Disks = namedtuple("Disks", ["radii", "nrings", "ring_rgb", "ceiling"])
#: The room in one frame: M (3, 3) = R_world_camera @ inv(K); T (4, 4) T_world_camera, whose last
#: column is the camera centre [m]; lo, hi (3,) the room box [m]; templates (6, 3 W) uint8 rows of
#: each face's colour.
RoomView = namedtuple("RoomView", ["M", "T", "lo", "hi", "templates"])
#: The beacons in one frame: bbox (B, 4) rows [v0, v1) and columns [u0, u1); centre_px (B, 2) projected
#: centres and scale (2,) ceiling metres per pixel (upright camera); G (B, 3, 3) pixel-to-ceiling
#: homographies relative to each beacon centre; upright: the camera's z axis is the world's.
BeaconView = namedtuple("BeaconView", ["bbox", "centre_px", "scale", "G", "upright"])
#: Noise: params (empty, or the N_PARAMS vector), key (uint64: places each row's window in the
#: table), table (int16 normal deviates times TABLE_SCALE, length > 5 W).
NoiseInput = namedtuple("NoiseInput", ["params", "key", "table"])


# --------------------------------------------------------------------------- coverage


@njit
def _quadrant_area(R, x, y):
    """Signed area of the disk |p| <= R over the rectangle spanned by (0, 0) and (x, y)."""
    sgn = 1.0
    if x < 0.0:
        x = -x
        sgn = -sgn
    if y < 0.0:
        y = -y
        sgn = -sgn
    if x > R:
        x = R
    if y > R:
        y = R
    R2 = R * R
    if x * x + y * y <= R2:
        return sgn * x * y
    # The line Y = y leaves the disk at X = xc < x; integrate sqrt(R^2 - X^2) from xc to x.
    xc = math.sqrt(max(R2 - y * y, 0.0))
    sq = math.sqrt(max(R2 - x * x, 0.0))
    s = (x * y - xc * sq) / R2  # sin(asin(x/R) - asin(xc/R))
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    return sgn * 0.5 * (y * xc + x * sq + R2 * math.asin(s))


@njit
def _chord(R, x, other):
    """(X, sqrt(R^2 - X^2), asin(X / R)) for X = min(|x|, R): the parts of _quadrant_area that depend on one coordinate.

    The last two are needed only if the corner (X, other) lies outside the disk; else they are 0
    (other > R: always computed).
    """
    X = min(abs(x), R)
    if X * X + other * other <= R * R:
        return X, 0.0, 0.0
    return X, math.sqrt(max(R * R - X * X, 0.0)), math.asin(min(X / R, 1.0))


@njit
def _quadrant_area_split(R, sgn, X, sqx, ax, Y, sqy, ay):
    """_quadrant_area(R, x, y) from _chord(R, x) = (X, sqx, ax), _chord(R, y) = (Y, sqy, ay) and sgn = sign(x y).

    Outside the disk the area is the rectangle up to the column X = sqy where the
    line y = Y leaves the disk, plus the disk between the columns sqy and X:
    1/2 (Y sqy + X sqx + R^2 (asin(X / R) - asin(sqy / R))), and asin(sqy / R) =
    pi / 2 - asin(Y / R). Splitting it so lets a row of pixels share each column's
    square root and arcsine.
    """
    if X * X + Y * Y <= R * R:
        return sgn * X * Y
    return sgn * 0.5 * (Y * sqy + X * sqx + R * R * (ax - (0.5 * math.pi - ay)))


@njit
def _disk_rect_area(R, x0, x1, y0, y1):
    """Area of the disk of radius R at the origin inside [x0, x1] x [y0, y1] (x0 <= x1, y0 <= y1)."""
    return (
        _quadrant_area(R, x1, y1)
        - _quadrant_area(R, x0, y1)
        - _quadrant_area(R, x1, y0)
        + _quadrant_area(R, x0, y0)
    )


@njit(inner=True)
def _disk_triangle_area(R, ax, ay, bx, by):
    """Signed area of the disk of radius R at the origin inside the triangle (origin, a, b)."""
    dx = bx - ax
    dy = by - ay
    A = dx * dx + dy * dy
    if A == 0.0:
        return 0.0
    B = ax * dx + ay * dy
    C = ax * ax + ay * ay - R * R
    disc = B * B - A * C
    s1 = 1.0
    s2 = 1.0
    if disc > 0.0:
        sq = math.sqrt(disc)
        s1 = (-B - sq) / A
        s2 = (-B + sq) / A
    if disc <= 0.0 or s1 >= 1.0 or s2 <= 0.0:  # the segment stays outside: a circular sector
        return 0.5 * R * R * math.atan2(ax * by - ay * bx, ax * bx + ay * by)
    if s1 < 0.0:
        s1 = 0.0
    if s2 > 1.0:
        s2 = 1.0
    p1x = ax + s1 * dx
    p1y = ay + s1 * dy
    p2x = ax + s2 * dx
    p2y = ay + s2 * dy
    area = 0.5 * (p1x * p2y - p1y * p2x)  # the part inside the disk: a triangle
    if s1 > 0.0:
        area += 0.5 * R * R * math.atan2(ax * p1y - ay * p1x, ax * p1x + ay * p1y)
    if s2 < 1.0:
        area += 0.5 * R * R * math.atan2(p2x * by - p2y * bx, p2x * bx + p2y * by)
    return area


@njit
def _disk_quad_area(R, x0, y0, x1, y1, x2, y2, x3, y3):
    """Area of the disk of radius R at the origin inside the simple quadrilateral p0 p1 p2 p3."""
    a = (
        _disk_triangle_area(R, x0, y0, x1, y1)
        + _disk_triangle_area(R, x1, y1, x2, y2)
        + _disk_triangle_area(R, x2, y2, x3, y3)
        + _disk_triangle_area(R, x3, y3, x0, y0)
    )
    return abs(a)


# --------------------------------------------------------------------------- noise


@njit(inner=True)
def _splitmix64(x):
    z = x
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


# --------------------------------------------------------------------------- row sets
#
# A frame's rows are cut into interleaved sets (rows k, k + n, ...) that threads claim one
# at a time from a shared counter, so every set holds its share of the beacon-heavy rows and
# a thread that starts late finds the rest done. ``sets`` = (work, n, wait, calls): ``work`` (2,)
# int64 holds the next set to claim and the number of sets done, ``n`` the number of sets
# (1: the whole frame in one), ``wait`` whether the thread waits for the sets other threads
# have claimed before it returns (the calling thread does), and ``calls`` the number of
# threads a threaded frame starts (a call that finds every set claimed returns at once).
# Every row kernel runs
#
#     v = _claim_row(sets, H, _NONE)
#     while v < H:
#         ... row v ...
#         v = _claim_row(sets, H, v)


def _work_pointer(context, builder, signature, args):
    aryty, idxty = signature.args
    ary = context.make_array(aryty)(context, builder, args[0])
    i = context.cast(builder, args[1], idxty, types.intp)
    return cgutils.get_item_pointer(context, builder, aryty, ary, [i])


@intrinsic
def _fetch_add(typingctx, array, index):
    """``_fetch_add(a, i)``: add 1 to the int64 ``a[i]`` atomically and return its value before."""
    if not (isinstance(array, types.Array) and array.ndim == 1 and array.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        ptr = _work_pointer(context, builder, signature, args)
        return builder.atomic_rmw("add", ptr, ir.Constant(ir.IntType(64), 1), "seq_cst")

    return types.int64(array, index), codegen


@intrinsic
def _load(typingctx, array, index):
    """``_load(a, i)``: the int64 ``a[i]``, read atomically (another thread may be changing it)."""
    if not (isinstance(array, types.Array) and array.ndim == 1 and array.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        return builder.load_atomic(_work_pointer(context, builder, signature, args), "seq_cst", 8)

    return types.int64(array, index), codegen


@njit
def _claim_row(sets, H, v):
    """The row this thread renders after row ``v`` (-1: its first) of a frame of ``H`` rows; H when none is left.

    The next row of v's set if it has one; else v's set is done, and the first row of the
    next unclaimed set. With none left to claim, a thread that waits (``sets[2]``) returns
    only once every set is done, so the frame is whole when the calling thread returns.
    """
    work, n, wait, _ = sets
    if v >= 0:
        v += n
        if v < H:
            return v
        _fetch_add(work, 1)
    k = _fetch_add(work, 0)
    while k < n:
        if k < H:
            return k
        _fetch_add(work, 1)  # a set past the last row is empty: done at once
        k = _fetch_add(work, 0)
    if wait:
        while _load(work, 1) < n:
            pass
    return H


# --------------------------------------------------------------------------- geometry
#
# Helpers called per pixel take scalars and tuples only.


@njit(inner=True)
def _exit_face(alo, ahi, d):
    """Face index (2 * axis + upper) through which the ray t * d leaves the box.

    ``alo``, ``ahi``: the box's lower and upper bounds minus the ray origin, per axis.
    """
    best = np.inf
    face = CEILING
    for i in range(3):
        if d[i] > 0.0:
            t = ahi[i] / d[i]
            if t < best:
                best = t
                face = 2 * i + 1
        elif d[i] < 0.0:
            t = alo[i] / d[i]
            if t < best:
                best = t
                face = 2 * i
    return face


@njit(inner=True)
def _row_breaks(alo, ahi, e, f, width, out):
    """Sorted u in (0, width - 1) where the exit face of the rays e + u f may change.

    Writes them to ``out`` (length >= 15) and returns their number.
    """
    n = 0
    for i in range(3):
        if f[i] != 0.0:  # d_i(u) = 0: the bound of axis i switches sides
            u = -e[i] / f[i]
            if 0.0 < u < width - 1:
                out[n] = u
                n += 1
        for j in range(i + 1, 3):
            for bi in range(2):
                ai = ahi[i] if bi else alo[i]
                for bj in range(2):
                    aj = ahi[j] if bj else alo[j]
                    den = ai * f[j] - aj * f[i]  # t_i = t_j  <=>  ai * d_j(u) = aj * d_i(u)
                    if den != 0.0:
                        u = -(ai * e[j] - aj * e[i]) / den
                        if 0.0 < u < width - 1:
                            out[n] = u
                            n += 1
    for a in range(1, n):  # insertion sort, n <= 15
        x = out[a]
        b = a - 1
        while b >= 0 and out[b] > x:
            out[b + 1] = out[b]
            b -= 1
        out[b + 1] = x
    return n


@njit(inner=True)
def _homog(g, u, v):
    """Ceiling point (x, y) [m] of pixel (u, v) under homography g (9-tuple, row-major)."""
    w = g[6] * u + g[7] * v + g[8]
    return (g[0] * u + g[1] * v + g[2]) / w, (g[3] * u + g[4] * v + g[5]) / w


@njit(inner=True)
def _quad_area(quad):
    """Area [m^2] of the simple quadrilateral ``quad`` = (x0, y0, ..., x3, y3) (shoelace formula)."""
    x0, y0, x1, y1, x2, y2, x3, y3 = quad
    return 0.5 * abs((x0 * y1 - x1 * y0) + (x1 * y2 - x2 * y1) + (x2 * y3 - x3 * y2) + (x3 * y0 - x0 * y3))


@njit(inner=True)
def _homog_footprint(g, u, v):
    """Pixel (u, v)'s ceiling footprint under homography g: its corners (8-tuple [m]) and its area [m^2]."""
    x0, y0 = _homog(g, u - 0.5, v - 0.5)
    x1, y1 = _homog(g, u + 0.5, v - 0.5)
    x2, y2 = _homog(g, u + 0.5, v + 0.5)
    x3, y3 = _homog(g, u - 0.5, v + 0.5)
    quad = (x0, y0, x1, y1, x2, y2, x3, y3)
    return quad, _quad_area(quad)


@njit(inner=True)
def _to_u8(x):
    return np.uint8(min(max(x + 0.5, 0.0), 255.0))


# --------------------------------------------------------------------------- the frame
#
# The per-row helpers write straight into the output arrays, with no row views
# (rgb[v]). They are plain compiled calls that LLVM inlines as it sees fit:
# numba's own IR inlining (inline="always") made the same machine code no
# faster and the first compile 3-8 times slower (20 s serial, 55 s threaded).


#: Where _background_row's scratch holds the faces of the runs (the break points come first).
_FACES = 16


@njit(inner=True)
def _run_stop(breaks, k, nb, W):
    """End column (exclusive) of run k of a row of W columns cut at the nb sorted ``breaks``."""
    if k == nb:
        return W
    stop = np.int64(math.ceil(breaks[k]))
    return stop if stop < W else W


@njit(inner=True)
def _background_row(flat, depth, v, W, ray, box, templates, scratch):
    """Fill row v of ``flat`` (H, 3 W) uint8 and ``depth`` (H, W) float32 with the walls, floor and ceiling.

    The rays of the row are ``e + u f`` with ``ray`` = (e, f) (world directions, third
    camera coordinate 1); ``box`` = (alo, ahi) the room's bounds minus the camera
    centre; ``templates`` (6, 3 W) the faces' colour rows; ``scratch`` (32,) float: the
    break points, then the face of each run. Returns the ceiling's columns [ceil0, ceil1).
    When the ceiling's depth is the same along the row (an upright camera), the
    whole row is first filled with the ceiling in two full-width loops and only
    the other faces' runs are written over it: the runs' short loops, not the
    pixels, are what a row costs. Unsigned loop indices spare numba's
    negative-index checks.
    """
    e, f = ray
    alo, ahi = box
    nb = _row_breaks(alo, ahi, e, f, W, scratch)
    ceil0 = W
    ceil1 = 0
    start = 0
    for k in range(nb + 1):  # the face of each run between the break points (-1: an empty run)
        stop = _run_stop(scratch, k, nb, W)
        face = -1
        if stop > start:
            m = 0.5 * (start + stop - 1)
            face = _exit_face(alo, ahi, (e[0] + m * f[0], e[1] + m * f[1], e[2] + m * f[2]))
            if face == CEILING:
                ceil0 = start if start < ceil0 else ceil0
                ceil1 = stop if stop > ceil1 else ceil1
            start = stop
        scratch[_FACES + k] = face
    prefill = ceil1 > ceil0 and f[2] == 0.0
    if prefill:
        z = np.float32(ahi[2] / e[2])
        for u in range(np.uint64(W)):
            depth[v, u] = z
        for i in range(np.uint64(3 * W)):
            flat[v, i] = templates[CEILING, i]
    start = 0
    for k in range(nb + 1):
        face = np.int64(scratch[_FACES + k])
        if face < 0:
            continue
        stop = _run_stop(scratch, k, nb, W)
        if not (prefill and face == CEILING):
            axis = face // 2
            a = ahi[axis] if face % 2 else alo[axis]
            ea = e[axis]
            fa = f[axis]
            if fa == 0.0:  # the face's distance is the same along the row
                z = np.float32(a / ea)
                for u in range(np.uint64(start), np.uint64(stop)):
                    depth[v, u] = z
            else:
                for u in range(np.uint64(start), np.uint64(stop)):
                    depth[v, u] = a / (ea + np.float64(u) * fa)
            for i in range(np.uint64(3 * start), np.uint64(3 * stop)):
                flat[v, i] = templates[face, i]
        start = stop
    return ceil0, ceil1


@njit(inner=True)
def _pixel_colour(disks, b, q, foot, known):
    """Coverage-weighted colour of a pixel near beacon b (pinhole and lens renderer).

    ``q`` = (qx, qy, h): the footprint centre relative to the beacon centre and the
    footprint radius [m]; ``foot`` = (upright, quad, area, x0, x1, y0, y1): an upright
    camera's footprint [x0, x1] x [y0, y1] [m], else the quadrilateral ``quad`` (8-tuple
    of corners relative to the beacon centre [m]) of area ``area`` [m^2] (0: a degenerate
    footprint, where the centre point decides).
    colour = sum over annuli of (coverage of disk k - coverage of disk k + 1) * colour;
    only disks whose edge passes within h of the centre need the exact area, and
    the caller may pass that of disk kk as ``known`` = (kk, cov_kk) (kk = -1: none).
    """
    qx, qy, h = q
    upright, quad, area, x0, x1, y0, y1 = foot
    kk, cov_kk = known
    radii = disks.radii
    ring_rgb = disks.ring_rgb
    nr = disks.nrings[b]
    ceil_r = disks.ceiling[0]
    ceil_g = disks.ceiling[1]
    ceil_b = disks.ceiling[2]
    r2 = qx * qx + qy * qy
    acc0 = 0.0
    acc1 = 0.0
    acc2 = 0.0
    cov_prev = 1.0
    for k in range(nr + 1):
        if k == nr:
            cov = 0.0
        else:
            Rk = radii[b, k]
            if r2 >= (Rk + h) * (Rk + h):
                cov = 0.0
            elif Rk > h and r2 <= (Rk - h) * (Rk - h):
                cov = 1.0
            elif k == kk:
                cov = cov_kk
            elif upright:
                cov = _disk_rect_area(Rk, x0, x1, y0, y1) / ((x1 - x0) * (y1 - y0))
                cov = min(max(cov, 0.0), 1.0)
            elif area > 0.0:
                cov = _disk_quad_area(Rk, quad[0], quad[1], quad[2], quad[3], quad[4], quad[5], quad[6], quad[7])
                cov = min(max(cov / area, 0.0), 1.0)
            else:
                cov = 1.0 if r2 <= Rk * Rk else 0.0
        wk = cov_prev - cov
        if wk != 0.0:
            if k == 0:
                acc0 += wk * ceil_r
                acc1 += wk * ceil_g
                acc2 += wk * ceil_b
            else:
                acc0 += wk * ring_rgb[b, k - 1, 0]
                acc1 += wk * ring_rgb[b, k - 1, 1]
                acc2 += wk * ring_rgb[b, k - 1, 2]
        cov_prev = cov
        if cov == 0.0:  # the smaller disks are not touched either
            break
    return _to_u8(acc0), _to_u8(acc1), _to_u8(acc2)


#: The flags of _pixel_colour's calls as typed values: literal True, False and -1 would give
#: each call site its own compiled specialization of _pixel_colour.
_TRUE = np.bool_(True)
_FALSE = np.bool_(False)
_NONE = np.int64(-1)

#: Margin [px] by which the edge bands of _beacons_row are widened, far above the rounding of their bounds.
_BAND_EPS = 1e-6


@njit(inner=True)
def _edge_band(flat, v, cols, b, k, band, disks, ychords):
    """Paint columns ``cols`` = [ua, ue) of row v, which disk k's edge crosses, upright camera (see _upright_beacon_row).

    ``band`` = (ub, qy, sx, hx, hy, h): the beacon's centre column, the row's offset
    from it [m], ceiling metres per column, the footprint's half sides and half-diagonal [m].

    Disk k's area over a pixel's footprint [x0, x1] x [y0, y1] is Q(x1, y1) - Q(x0, y1)
    - Q(x1, y0) + Q(x0, y0) (:func:`_disk_rect_area`). Neighbours share the corners
    x = (u +- 1/2 - ub) sx, and each Q splits into parts of x and of y
    (:func:`_quadrant_area_split`), so a pixel costs at most one square root and one arcsine.
    ``ychords``: :func:`_chord` of disk k at the footprint's rows y0 = qy - hy and
    y1 = qy + hy, shared by the row's two bands of the disk.
    """
    ua, ue = cols
    ub, qy, sx, hx, hy, h = band
    radii = disks.radii
    ring_rgb = disks.ring_rgb
    nr = disks.nrings[b]
    ceil_r = disks.ceiling[0]
    ceil_g = disks.ceiling[1]
    ceil_b = disks.ceiling[2]
    Rk = radii[b, k]
    # the colours outside and inside disk k, and the squared distances [m^2] from the beacon centre
    # within which disk k - 1 covers a pixel and beyond which disk k + 1 does not touch it
    if k == 0:
        out_r, out_g, out_b = ceil_r, ceil_g, ceil_b
        lim_in = 0.0
    else:
        out_r = np.float64(ring_rgb[b, k - 1, 0])
        out_g = np.float64(ring_rgb[b, k - 1, 1])
        out_b = np.float64(ring_rgb[b, k - 1, 2])
        R_in = radii[b, k - 1]
        lim_in = (R_in - h) * (R_in - h) if R_in > h else -1.0
    in_r = np.float64(ring_rgb[b, k, 0])
    in_g = np.float64(ring_rgb[b, k, 1])
    in_b = np.float64(ring_rgb[b, k, 2])
    R_out = radii[b, k + 1] if k + 1 < nr else 0.0
    lim_out = (R_out + h) * (R_out + h)
    y0 = qy - hy
    y1 = qy + hy
    Y0, sqy0, ay0, Y1, sqy1, ay1 = ychords
    Ymax = max(Y0, Y1)
    s0 = 1.0 if y0 >= 0.0 else -1.0
    s1 = 1.0 if y1 >= 0.0 else -1.0
    x0 = (ua - 0.5 - ub) * sx
    X, sqx, ax = _chord(Rk, x0, Ymax)
    sgn = 1.0 if x0 >= 0.0 else -1.0
    q01 = _quadrant_area_split(Rk, sgn * s1, X, sqx, ax, Y1, sqy1, ay1)
    q00 = _quadrant_area_split(Rk, sgn * s0, X, sqx, ax, Y0, sqy0, ay0)
    for u in range(ua, ue):
        x1 = (u + 0.5 - ub) * sx
        X, sqx, ax = _chord(Rk, x1, Ymax)
        sgn = 1.0 if x1 >= 0.0 else -1.0
        q11 = _quadrant_area_split(Rk, sgn * s1, X, sqx, ax, Y1, sqy1, ay1)
        q10 = _quadrant_area_split(Rk, sgn * s0, X, sqx, ax, Y0, sqy0, ay0)
        cov = min(max((q11 - q01 - q10 + q00) / ((x1 - x0) * (y1 - y0)), 0.0), 1.0)
        qx = (u - ub) * sx
        r2 = qx * qx + qy * qy
        if (k == 0 or r2 <= lim_in) and (k + 1 == nr or r2 >= lim_out):
            # only disk k's edge crosses the pixel: the same sum as _pixel_colour's, in the same order
            cr = _to_u8((1.0 - cov) * out_r + cov * in_r)
            cg = _to_u8((1.0 - cov) * out_g + cov * in_g)
            cb = _to_u8((1.0 - cov) * out_b + cov * in_b)
        else:
            cr, cg, cb = _pixel_colour(disks, b, (qx, qy, h), (_TRUE, (0.0,) * 8, 0.0, x0, x1, y0, y1), (k, cov))
        flat[v, 3 * u] = cr
        flat[v, 3 * u + 1] = cg
        flat[v, 3 * u + 2] = cb
        x0 = x1
        q01 = q11
        q00 = q10


@njit(inner=True)
def _upright_beacon_row(flat, v, cols, b, band, disks):
    """Paint beacon b onto columns ``cols`` = [u0, u1) of row v, upright camera.

    ``band`` = (ub, qy, sx, hx, hy, h): the beacon's image centre column ub, the row's
    offset qy [m] from it, metres per column, the footprint's half sides and half-diagonal [m].

    The footprint is a rectangle of half-diagonal h [m]; along the row disk k is
    crossed where (R_k - h)^2 < qx^2 + qy^2 < (R_k + h)^2, i.e. in two short bands of
    columns (one across the chord near the disk's top and bottom). Between them the
    pixels are solid colour: fill those plainly, outer disk first, then paint the bands.
    """
    u0, u1 = cols
    ub, qy, sx, hx, hy, h = band
    radii = disks.radii
    ring_rgb = disks.ring_rgb
    nr = disks.nrings[b]
    qy2 = qy * qy
    for k in range(nr):  # solid interiors: |qx| <= sqrt((R_k - h)^2 - qy^2)
        Rk = radii[b, k]
        c2 = (Rk - h) * (Rk - h) - qy2
        if Rk <= h or c2 <= 0.0:
            break
        half = math.sqrt(c2) / sx
        cr = ring_rgb[b, k, 0]
        cg = ring_rgb[b, k, 1]
        cb = ring_rgb[b, k, 2]
        for u in range(max(u0, math.ceil(ub - half)), min(u1, math.floor(ub + half) + 1)):
            flat[v, 3 * u] = cr
            flat[v, 3 * u + 1] = cg
            flat[v, 3 * u + 2] = cb
    for k in range(nr):  # edge bands, widened by _BAND_EPS px against rounding
        Rk = radii[b, k]
        a2 = (Rk + h) * (Rk + h) - qy2
        if a2 <= 0.0:
            break
        outer = math.sqrt(a2) / sx + _BAND_EPS
        c2 = (Rk - h) * (Rk - h) - qy2
        ychords = _chord(Rk, qy - hy, Rk + 1.0) + _chord(Rk, qy + hy, Rk + 1.0)
        two = Rk > h and c2 > 0.0  # a band each side of the solid chord, else one across the whole chord
        inner = math.sqrt(c2) / sx - _BAND_EPS if two else 0.0
        for side in range(2 if two else 1):
            left = ub - outer if side == 0 else ub + inner
            right = (ub - inner if side == 0 else ub + outer) if two else ub + outer
            _edge_band(flat, v, (max(u0, math.ceil(left)), min(u1, math.floor(right) + 1)), b, k, band, disks, ychords)


@njit(inner=True)
def _beacons_row(flat, v, cols, beacons, disks):
    """Paint the beacon disks onto the ceiling columns ``cols`` = [ceil0, ceil1) of row v of ``flat`` (H, 3 W).

    A pixel takes the coverage-weighted colour of the disks its footprint overlaps
    (:func:`_pixel_colour`). Upright camera: the footprint is a rectangle of
    half-diagonal h, and along the row a disk of radius R is crossed where
    (R - h)^2 < r^2 < (R + h)^2, i.e. in two short bands of columns; the columns
    in between are solid colour and are filled plainly, outer disk first. A
    tilted camera tests every pixel of the beacon's bounding box.
    """
    ceil0, ceil1 = cols
    if ceil1 <= ceil0:
        return
    bbox = beacons.bbox
    centre_px = beacons.centre_px
    scale = beacons.scale
    G = beacons.G
    upright = beacons.upright
    radii = disks.radii
    B = bbox.shape[0]
    sx = scale[0]
    sy = scale[1]
    hx = 0.5 * sx
    hy = 0.5 * sy
    h_up = math.sqrt(hx * hx + hy * hy)  # farthest footprint corner from its centre (upright)
    for b in range(B):
        if v < bbox[b, 0] or v >= bbox[b, 1]:
            continue
        u0 = max(bbox[b, 2], ceil0)
        u1 = min(bbox[b, 3], ceil1)
        g = (G[b, 0, 0], G[b, 0, 1], G[b, 0, 2], G[b, 1, 0], G[b, 1, 1], G[b, 1, 2],
             G[b, 2, 0], G[b, 2, 1], G[b, 2, 2])
        if upright:
            _upright_beacon_row(flat, v, (u0, u1), b, (centre_px[b, 0], (v - centre_px[b, 1]) * sy, sx, hx, hy, h_up),
                                disks)
            continue
        for u in range(u0, u1):
            w = g[6] * u + g[7] * v + g[8]
            if w <= 0.0:
                continue
            qx = (g[0] * u + g[1] * v + g[2]) / w
            qy = (g[3] * u + g[4] * v + g[5]) / w
            # footprint radius from the homography's Jacobian, with room for its curvature
            jux = (g[0] - qx * g[6]) / w
            juy = (g[3] - qy * g[6]) / w
            jvx = (g[1] - qx * g[7]) / w
            jvy = (g[4] - qy * g[7]) / w
            h = 0.55 * (math.sqrt(jux * jux + juy * juy) + math.sqrt(jvx * jvx + jvy * jvy)) + 1e-12
            R0 = radii[b, 0]
            if qx * qx + qy * qy >= (R0 + h) * (R0 + h):
                continue
            quad, area = _homog_footprint(g, u, v)
            cr, cg, cb = _pixel_colour(disks, b, (qx, qy, h), (_FALSE, quad, area, 0.0, 0.0, 0.0, 0.0), (_NONE, 0.0))
            flat[v, 3 * u] = cr
            flat[v, 3 * u + 1] = cg
            flat[v, 3 * u + 2] = cb


@njit(fastmath={"contract"}, inner=True)
def _noise_row(flat, depth, v, W, table, off, col_x, dv, p):
    """Apply the camera model (noise.py) to clean row v: rgb bytes ``flat[v, :3 W]``, depths ``depth[v, :W]``.

    ``off``: start of the row's window in ``table`` (3 W colour deviates, then W depth
    deviates, then W dropout deviates); ``col_x``: the illumination's column factor
    X(du) of every byte (see noise.py); ``dv``: the row's offset from the principal
    point [px]; ``p``: the parameters (see _noise_setup). Multiply-adds may be fused
    (``contract``), which only changes the noise's last bits.
    """
    gain, gx, gy, vig, black, sd0, sd1, dk, inv_q, q, inv_thr = p
    ts = 1.0 / TABLE_SCALE  # table entries are deviates times TABLE_SCALE
    # the illumination is separable: gain * Y(dv) * X(du), one product per byte
    kv = np.float32(gain * (1.0 + gy * dv) * (1.0 - vig * dv * dv))
    # out = s + (sd0 + sd1 s) n + 1/2 with s = illumination * clean + black, written
    # with s' = s + 1/2 (the rounding offset) as s' + (sd0 - sd1 / 2 + sd1 s') n.
    b5 = np.float32(black + 0.5)
    c0 = np.float32((sd0 - 0.5 * sd1) * ts)
    c1 = np.float32(sd1 * ts)
    oc = off
    for j in range(np.uint64(3 * W)):
        s_ = (kv * col_x[j]) * np.float32(flat[v, j]) + b5
        s_ = s_ + (c0 + c1 * s_) * np.float32(table[oc + j])
        x = np.int32(s_)  # (negative s_ truncates to 0 as well)
        flat[v, j] = np.uint8(0 if x < 0 else (255 if x > 255 else x))
    # depth: z + dk z^2 n, quantised to q, dropped (0) where the dropout deviate is below inv_thr
    od = off + np.uint64(3 * W)
    oi = off + np.uint64(4 * W)
    fdk = np.float32(dk * ts)
    finv_q = np.float32(inv_q)
    fq = np.float32(q)
    half = np.float32(0.5)
    zero = np.float32(0.0)
    thr = np.int16(inv_thr)
    for u in range(np.uint64(W)):
        z = depth[v, u]
        z = z + fdk * z * np.float32(table[od + u]) * z
        zq = np.float32(np.int32(z * finv_q + half)) * fq
        depth[v, u] = zq if (table[oi + u] >= thr and zq > zero) else zero


@njit(inner=True)
def _noise_setup(noise, W):
    """(noisy, p, col_x, ncy) for :func:`_noise_row` from the noise vector (empty: exact) and the image width.

    p: the parameter tuple of _noise_row; col_x (3 W,) float32: the illumination's
    column factor of every byte; ncy: the principal point's row [px].
    """
    noisy = noise.shape[0] == N_PARAMS
    # gain, gx, gy, vignetting, black, sd0, sd1, depth coefficient, 1 / quantum, quantum, dropout threshold
    p = (0.0,) * 11
    ncy = 0.0
    col_x = np.empty(3 * W if noisy else 0, dtype=np.float32)
    if noisy:
        q = noise[N_QUANTUM] if noise[N_QUANTUM] > 0.0 else 2.0**-20  # no quantum: round to ~1 um
        p = (noise[N_GAIN], noise[N_GX], noise[N_GY], noise[N_VIG], noise[N_BLACK], noise[N_SD0], noise[N_SD1],
             noise[N_DEPTH_K], 1.0 / q, q, noise[N_INVALID])
        ncy = noise[N_CY]
        # the illumination's column factor X(du) = (1 + gx du) (1 - vig du^2) times each channel's
        # white-balance gain, for each byte of a row
        for u in range(W):
            du = u - noise[N_CX]
            x = (1.0 + noise[N_GX] * du) * (1.0 - noise[N_VIG] * du * du)
            col_x[3 * u] = np.float32(x * noise[N_WB_R])
            col_x[3 * u + 1] = np.float32(x * noise[N_WB_G])
            col_x[3 * u + 2] = np.float32(x * noise[N_WB_B])
    return noisy, p, col_x, ncy


@njit
def _render_rows(sets, rgb, depth, room, beacons, disks, noise):
    """Fill rgb (H, W, 3) uint8 and depth (H, W) float32, the rows :func:`_claim_row` gives out.

    ``sets`` = (work, n, wait, calls), see "row sets".
    ``room`` RoomView, ``beacons`` BeaconView, ``disks`` Disks, ``noise`` NoiseInput,
    each as a named or a plain tuple in field order (all arrays contiguous).
    Everything that allocates runs before the first claim, so a claimed set is always done.

    The GIL. The row kernels release it (so a second Python thread, such as the
    simulation's detector, runs beside them), and a thread that releases it must wait
    to take it back until the other thread lets go. The per-frame kernels that take
    microseconds (:func:`_camera_pose`, :func:`_beacon_setup`, the lens's boxes) keep
    it: one hand-over per frame, not three.
    """
    room = RoomView(*room)
    beacons = BeaconView(*beacons)
    disks = Disks(*disks)
    noise = NoiseInput(*noise)
    H, W = depth.shape
    flat = rgb.reshape(H, W * 3)
    M = room.M
    c = (room.T[0, 3], room.T[1, 3], room.T[2, 3])
    lo = room.lo
    hi = room.hi
    f = (M[0, 0], M[1, 0], M[2, 0])
    box = ((lo[0] - c[0], lo[1] - c[1], lo[2] - c[2]), (hi[0] - c[0], hi[1] - c[1], hi[2] - c[2]))
    B = beacons.bbox.shape[0]
    scratch = np.empty(2 * _FACES)
    table = noise.table
    noisy, p, col_x, ncy = _noise_setup(noise.params, W)
    span = np.uint64(table.shape[0] - 5 * W if table.shape[0] > 5 * W else 1)
    v = _claim_row(sets, H, _NONE)
    while v < H:
        e = (M[0, 1] * v + M[0, 2], M[1, 1] * v + M[1, 2], M[2, 1] * v + M[2, 2])
        cols = _background_row(flat, depth, v, W, (e, f), box, room.templates, scratch)
        if B > 0:
            _beacons_row(flat, v, cols, beacons, disks)
        if noisy:
            # this row's window into the table of normal deviates
            off = _splitmix64(noise.key + np.uint64(v) * _GOLDEN) % span
            _noise_row(flat, depth, v, W, table, off, col_x, v - ncy, p)
        v = _claim_row(sets, H, v)


@njit(parallel=True)
def _render_parallel(sets, rgb, depth, room, beacons, disks, noise):
    """:func:`_render_rows` on numba's threads: each claims row sets until none is left.

    ``sets`` = (work, n, False, calls), typed as the serial call's (work, 1, True, 1), so
    the threads run the one compiled :func:`_render_rows`; this wrapper adds only the
    thread launch to compile. ``calls`` (one per thread) calls share the n sets.
    """
    for _ in prange(sets[3]):
        _render_rows(sets, rgb, depth, room, beacons, disks, noise)


@njit
def _noise_image(rgb, depth, noise, key, table):
    """Apply the camera model (:func:`_noise_row`) to a whole clean frame in place, with the same row windows."""
    H, W = depth.shape
    flat = rgb.reshape(H, W * 3)
    noisy, p, col_x, ncy = _noise_setup(noise, W)
    if not noisy:
        return
    span = np.uint64(table.shape[0] - 5 * W if table.shape[0] > 5 * W else 1)
    for v in range(H):
        off = _splitmix64(key + np.uint64(v) * _GOLDEN) % span
        _noise_row(flat, depth, v, W, table, off, col_x, v - ncy, p)


@njit(inner=True)
def _pixel_box(out, vmin, vmax, umin, umax, height, width):
    """Write into ``out`` (4,) the rows [v0, v1) and columns [u0, u1) within 2 px of the extent
    [vmin, vmax] x [umin, umax] [px], clipped to the image; ``out`` is left as it is when that is empty."""
    v0 = max(np.floor(vmin - 2.0), 0.0)
    v1 = min(np.ceil(vmax + 2.0) + 1.0, np.float64(height))
    u0 = max(np.floor(umin - 2.0), 0.0)
    u1 = min(np.ceil(umax + 2.0) + 1.0, np.float64(width))
    if v1 > v0 and u1 > u0:
        out[0] = np.int64(v0)
        out[1] = np.int64(v1)
        out[2] = np.int64(u0)
        out[3] = np.int64(u1)

@njit(keep_gil=True)
def _beacon_setup(out, M, T, cam, ceiling_z, centres, outer_radii, polygon):
    """Per-beacon image bounding boxes and ceiling parametrisations for one camera pose.

    Writes into ``out`` = (bbox, centre_px, G), zeros from the caller: ``bbox`` (B, 4) int64
    rows [v0, v1) and columns [u0, u1) that hold every pixel touching the beacon (empty
    when it is out of view), ``centre_px`` (B, 2) its projected centre (upright camera)
    and ``G`` (B, 3, 3) the homography from pixel (u, v, 1) to ceiling coordinates
    relative to the beacon centre [m].
    ``M`` (3, 3) = R_world_camera @ inv(K), ``T`` (4, 4) T_world_camera (the camera's rotation R and
    optical centre c [m]), ``cam`` = (K (3, 3), (width, height) [px]); the beacons' ``centres`` (B, 2) [m] and
    ``outer_radii`` (B,) [m] on the ceiling at ``ceiling_z`` [m]; ``polygon`` (N, 2) is a unit polygon
    circumscribing the unit circle.
    """
    K, (width, height) = cam
    bbox, centre_px, G = out
    R = T  # its upper left 3 x 3
    c = (T[0, 3], T[1, 3], T[2, 3])
    B = centres.shape[0]
    a = ceiling_z - c[2]
    for b in range(B):
        bx = centres[b, 0]
        by = centres[b, 1]
        for j in range(3):
            G[b, 0, j] = (c[0] - bx) * M[2, j] + a * M[0, j]
            G[b, 1, j] = (c[1] - by) * M[2, j] + a * M[1, j]
            G[b, 2, j] = M[2, j]
        # camera-frame centre and outline: p = R^T (x - c)
        umin = np.inf
        umax = -np.inf
        vmin = np.inf
        vmax = -np.inf
        behind = False
        for k in range(-1, polygon.shape[0]):
            if k < 0:
                wx, wy = bx, by
            else:
                wx = bx + outer_radii[b] * polygon[k, 0]
                wy = by + outer_radii[b] * polygon[k, 1]
            dx = wx - c[0]
            dy = wy - c[1]
            px = R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * a
            py = R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * a
            pz = R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * a
            if pz <= 1e-9 * (abs(px) + abs(py) + abs(pz)):
                behind = True
                break
            u = (K[0, 0] * px + K[0, 1] * py) / pz + K[0, 2]
            v = (K[1, 0] * px + K[1, 1] * py) / pz + K[1, 2]
            if k < 0:
                centre_px[b, 0] = u
                centre_px[b, 1] = v
            else:
                umin = min(umin, u)
                umax = max(umax, u)
                vmin = min(vmin, v)
                vmax = max(vmax, v)
        if behind:  # part of the beacon is behind the image plane: test every pixel
            bbox[b, 0] = 0
            bbox[b, 1] = height
            bbox[b, 2] = 0
            bbox[b, 3] = width
            continue
        # a pixel touches the disk's image only if its centre is within 1/sqrt(2) px of it
        _pixel_box(bbox[b], vmin, vmax, umin, umax, height, width)


@njit(keep_gil=True)
def _camera_pose(pose, T_robot_camera, Kinv, T, M):
    """Write T_world_camera into ``T`` (4, 4) for a robot pose (x, y, theta) and M = R_world_camera @ inv(K)
    into ``M`` (3, 3); both zeros from the caller."""
    ct = math.cos(pose[2])
    st = math.sin(pose[2])
    T_wr = (ct, -st, 0.0, pose[0], st, ct, 0.0, pose[1], 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    for i in range(4):
        for j in range(4):
            for k in range(4):
                T[i, j] += T_wr[4 * i + k] * T_robot_camera[k, j]
    for i in range(3):
        for j in range(3):
            for k in range(3):
                M[i, j] += T[i, k] * Kinv[k, j]
