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

Rows. Each row is made in small scratch buffers (background, then beacons,
then noise) that stay in L1 and is then copied out once. Noise. The realistic
profile is applied to the clean scratch row.
Normal deviates come from a fixed table (see noise.normal_table): each row
reads a contiguous window of it, placed by a counter-based hash (SplitMix64 of
``key + row * golden``, ``key`` drawn from the caller's Generator for every
frame). Contiguous windows keep the loops vectorised, which a per-pixel
random draw would not. Same key, same image.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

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
N_GAIN, N_GX, N_GY, N_VIG, N_CX, N_CY, N_BLACK, N_SD0, N_SD1, N_DEPTH_K, N_INVALID, N_QUANTUM = range(12)
N_PARAMS = 12
#: The noise table holds round(TABLE_SCALE * N(0, 1)) as int16.
TABLE_SCALE = 4096.0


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
def _disk_rect_area(R, x0, x1, y0, y1):
    """Area of the disk of radius R at the origin inside [x0, x1] x [y0, y1] (x0 <= x1, y0 <= y1)."""
    return (
        _quadrant_area(R, x1, y1)
        - _quadrant_area(R, x0, y1)
        - _quadrant_area(R, x1, y0)
        + _quadrant_area(R, x0, y0)
    )


@njit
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


@njit(inline="always")
def _splitmix64(x):
    z = x
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


# --------------------------------------------------------------------------- geometry
#
# Helpers called per row or per pixel take scalars and tuples only: passing an
# array to a compiled function costs an atomic reference-count update, which
# the two threads would fight over.


@njit(inline="always")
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


@njit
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


@njit(inline="always")
def _homog(g, u, v):
    """Ceiling point (x, y) [m] of pixel (u, v) under homography g (9-tuple, row-major)."""
    w = g[6] * u + g[7] * v + g[8]
    return (g[0] * u + g[1] * v + g[2]) / w, (g[3] * u + g[4] * v + g[5]) / w


@njit
def _quad_coverage(g, u, v, R):
    """Fraction of pixel (u, v)'s ceiling footprint (homography g) inside the disk of radius R."""
    x0, y0 = _homog(g, u - 0.5, v - 0.5)
    x1, y1 = _homog(g, u + 0.5, v - 0.5)
    x2, y2 = _homog(g, u + 0.5, v + 0.5)
    x3, y3 = _homog(g, u - 0.5, v + 0.5)
    area = 0.5 * abs((x0 * y1 - x1 * y0) + (x1 * y2 - x2 * y1) + (x2 * y3 - x3 * y2) + (x3 * y0 - x0 * y3))
    if area <= 0.0:
        return 0.0
    cov = _disk_quad_area(R, x0, y0, x1, y1, x2, y2, x3, y3) / area
    return min(max(cov, 0.0), 1.0)


@njit(inline="always")
def _to_u8(x):
    return np.uint8(min(max(x + 0.5, 0.0), 255.0))


# --------------------------------------------------------------------------- the frame
#
# The per-row helpers are inlined into _render_rows (numba IR inlining): a call
# that passes arrays costs an atomic reference-count update per array, which
# was a fifth of the frame's time.


#: Scratch rows are padded by one block, so a run's last block may run past the row's end.
ROW_PAD = 64


@njit(inline="always")
def _background_row(crow, zrow, W, e, f, alo, ahi, templates, breaks):
    """Fill one row's scratch buffers with the walls, floor and ceiling.

    ``crow`` (3 W + ROW_PAD,) uint8 and ``zrow`` (W + ROW_PAD,) float32; the rays of
    the row are ``e + u f`` (world directions, third camera coordinate 1);
    ``templates`` (6, 3 W + ROW_PAD) the faces' colour rows. Returns the
    ceiling's columns [ceil0, ceil1).
    """
    nb = _row_breaks(alo, ahi, e, f, W, breaks)
    # Runs of one face between the break points, filled left to right in whole
    # blocks of 64 bytes / 16 depths: fixed-length inner loops vectorise without a
    # scalar tail. A block that spills past its run is overwritten by the next
    # run (or lands in the padding); unsigned indices avoid negative-index checks.
    ceil0 = W
    ceil1 = 0
    start = 0
    for k in range(nb + 1):
        stop = W if k == nb else min(int(math.ceil(breaks[k])), W)
        if stop <= start:
            continue
        m = 0.5 * (start + stop - 1)
        face = _exit_face(alo, ahi, (e[0] + m * f[0], e[1] + m * f[1], e[2] + m * f[2]))
        axis = face // 2
        a = ahi[axis] if face % 2 else alo[axis]
        ea = e[axis]
        fa = f[axis]
        if fa == 0.0:  # the face's distance is the same along the row (an upright camera's ceiling)
            z = np.float32(a / ea)
            for u0 in range(np.uint64(start), np.uint64(stop), np.uint64(16)):
                for u in range(u0, u0 + np.uint64(16)):
                    zrow[u] = z
        else:
            for u0 in range(np.uint64(start), np.uint64(stop), np.uint64(16)):
                for u in range(u0, u0 + np.uint64(16)):
                    zrow[u] = a / (ea + np.float64(u) * fa)
        for i0 in range(np.uint64(3 * start), np.uint64(3 * stop), np.uint64(64)):
            for i in range(i0, i0 + np.uint64(64)):
                crow[i] = templates[face, i]
        if face == CEILING:
            ceil0 = min(ceil0, start)
            ceil1 = max(ceil1, stop)
        start = stop
    return ceil0, ceil1


@njit(inline="always")
def _beacons_row(
    v, crow, ceil0, ceil1, upright, bbox, centre_px, scale, G, radii, nrings, ring_rgb, ceiling_rgb,
):
    """Paint the beacon disks onto the ceiling columns [ceil0, ceil1) of row v (scratch rgb ``crow``).

    A pixel takes the coverage-weighted colour of the disks its footprint overlaps;
    only pixels within a footprint radius of the outer disk are visited.
    """
    if ceil1 <= ceil0:
        return
    B = bbox.shape[0]
    sx = scale[0]
    sy = scale[1]
    hx = 0.5 * sx
    hy = 0.5 * sy
    h_up = math.sqrt(hx * hx + hy * hy)  # farthest footprint corner from its centre (upright)
    ceil_r = ceiling_rgb[0]
    ceil_g = ceiling_rgb[1]
    ceil_b = ceiling_rgb[2]
    for b in range(B):
        if v < bbox[b, 0] or v >= bbox[b, 1]:
            continue
        nr = nrings[b]
        R0 = radii[b, 0]
        u0 = max(bbox[b, 2], ceil0)
        u1 = min(bbox[b, 3], ceil1)
        g = (G[b, 0, 0], G[b, 0, 1], G[b, 0, 2], G[b, 1, 0], G[b, 1, 1], G[b, 1, 2],
             G[b, 2, 0], G[b, 2, 1], G[b, 2, 2])
        qy = (v - centre_px[b, 1]) * sy
        ub = centre_px[b, 0]
        if upright:  # only the chord of the outer disk (plus a footprint) can be touched
            lim = R0 + h_up
            if qy * qy >= lim * lim:
                continue
            half = math.sqrt(lim * lim - qy * qy) / sx
            u0 = max(u0, int(math.ceil(ub - half)))
            u1 = min(u1, int(math.floor(ub + half)) + 1)
        for u in range(u0, u1):
            if upright:
                qx = (u - ub) * sx
                h = h_up
            else:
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
            r2 = qx * qx + qy * qy
            lim = R0 + h
            if r2 >= lim * lim:
                continue
            # colour = sum over annuli of (coverage of disk k - coverage of disk k + 1) * colour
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
                    elif upright:
                        cov = _disk_rect_area(Rk, qx - hx, qx + hx, qy - hy, qy + hy) / (sx * sy)
                        cov = min(max(cov, 0.0), 1.0)
                    else:
                        cov = _quad_coverage(g, u, v, Rk)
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
            crow[3 * u] = _to_u8(acc0)
            crow[3 * u + 1] = _to_u8(acc1)
            crow[3 * u + 2] = _to_u8(acc2)



@njit(fastmath={"contract"})
def _noise_row(row, zrow, W, table, off, col_du, dv, p):
    """Apply the camera model (noise.py) to one clean row: rgb bytes ``row[:3 W]``, depths ``zrow[:W]``.

    ``off``: start of the row's window in ``table`` (3 W colour deviates, then W depth
    deviates, then W dropout deviates); ``col_du``: column offset of every byte from
    the principal point [px]; ``dv``: the row's offset [px]; ``p``: the parameters
    (see _render_rows). Multiply-adds may be fused (``contract``), which only
    changes the noise's last bits.
    """
    gain, gx, gy, vig, black, sd0, sd1, dk, inv_q, q, inv_thr = p
    ts = 1.0 / TABLE_SCALE  # table entries are deviates times TABLE_SCALE
    # Along the row the illumination (gain * (1 + gx du + gy dv) * (1 - vig (du^2 + dv^2)))
    # is a cubic in du: k0 + du (k1 + du (k2 + du k3)).
    r = 1.0 + gy * dv
    a = 1.0 - vig * dv * dv
    k0 = np.float32(gain * r * a)
    k1 = np.float32(gain * gx * a)
    k2 = np.float32(-gain * r * vig)
    k3 = np.float32(-gain * gx * vig)
    # out = s + (sd0 + sd1 s) n + 1/2 with s = illumination * clean + black, written
    # with s' = s + 1/2 (the rounding offset) as s' + (sd0 - sd1 / 2 + sd1 s') n.
    b5 = np.float32(black + 0.5)
    c0 = np.float32((sd0 - 0.5 * sd1) * ts)
    c1 = np.float32(sd1 * ts)
    oc = off
    for j in range(np.uint64(3 * W)):
        du = col_du[j]
        s_ = (k0 + du * (k1 + du * (k2 + du * k3))) * np.float32(row[j]) + b5
        s_ = s_ + (c0 + c1 * s_) * np.float32(table[oc + j])
        row[j] = np.uint8(min(max(np.int32(s_), 0), 255))  # (negative s_ truncates to 0 as well)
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
        z = zrow[u]
        z = z + fdk * z * np.float32(table[od + u]) * z
        zq = np.float32(np.int32(z * finv_q + half)) * fq
        zrow[u] = zq if (table[oi + u] >= thr and zq > zero) else zero


@njit(inline="always")
def _copy_row(dst, src, n):
    """dst[:n] = src[:n] for 1-d contiguous arrays (a loop LLVM turns into memcpy)."""
    for i in range(np.uint64(n)):
        dst[i] = src[i]


@njit
def _render_rows(
    first, step, rgb, depth, M, c, lo, hi, templates, upright,
    bbox, centre_px, scale, G, radii, nrings, ring_rgb, ceiling_rgb,
    noise, key, table,
):
    """Fill rows first, first + step, ... of rgb (H, W, 3) uint8 and depth (H, W) float32.

    Parameters (all contiguous): M (3, 3) = R_world_camera @ inv(K); c (3,) camera
    centre [m]; lo, hi (3,) room box [m]; templates (6, 3 W) uint8 rows of each
    face's colour padded by ROW_PAD; upright: the camera's z axis is the world's; bbox (B, 4) rows
    [v0, v1) and columns [u0, u1) of each beacon; centre_px (B, 2) projected
    centres and scale (2,) ceiling metres per pixel (upright camera); G (B, 3, 3)
    pixel-to-ceiling homographies relative to each beacon centre; radii (B, R)
    [m], nrings (B,), ring_rgb (B, R, 3) uint8 the disks, largest first;
    ceiling_rgb (3,) float; noise: empty or the N_PARAMS vector; key: uint64
    hash key that places each row's window in ``table``, int16 normal deviates
    times TABLE_SCALE (length > 5 W).

    Called directly this is the serial renderer (first = 0, step = 1);
    :func:`_render_parallel` deals interleaved row sets out to threads.
    """
    H, W = depth.shape
    flat = rgb.reshape(H, W * 3)
    f = (M[0, 0], M[1, 0], M[2, 0])
    alo = (lo[0] - c[0], lo[1] - c[1], lo[2] - c[2])
    ahi = (hi[0] - c[0], hi[1] - c[1], hi[2] - c[2])
    B = bbox.shape[0]
    breaks = np.empty(16)
    crow = np.empty(3 * W + ROW_PAD, dtype=np.uint8)  # the row being made (stays in L1)
    zrow = np.empty(W + ROW_PAD, dtype=np.float32)
    noisy = noise.shape[0] == N_PARAMS
    par = np.zeros(N_PARAMS)
    if noisy:
        par[:] = noise
    q = par[N_QUANTUM] if par[N_QUANTUM] > 0.0 else 2.0**-20  # no quantum: round to ~1 um
    # gain, gx, gy, vignetting, black, sd0, sd1, depth coefficient, 1 / quantum, quantum, dropout threshold
    p = (par[N_GAIN], par[N_GX], par[N_GY], par[N_VIG], par[N_BLACK], par[N_SD0], par[N_SD1],
         par[N_DEPTH_K], 1.0 / q, q, par[N_INVALID])
    ncy = par[N_CY]
    # column offset from the principal point of every byte of a row
    col_du = np.empty(3 * W if noisy else 0, dtype=np.float32)
    for j in range(col_du.shape[0]):
        col_du[j] = np.float32(j // 3 - par[N_CX])
    span = np.uint64(max(table.shape[0] - 5 * W, 1))
    for v in range(first, H, step):
        e = (M[0, 1] * v + M[0, 2], M[1, 1] * v + M[1, 2], M[2, 1] * v + M[2, 2])
        ceil0, ceil1 = _background_row(crow, zrow, W, e, f, alo, ahi, templates, breaks)
        if B > 0:
            _beacons_row(v, crow, ceil0, ceil1, upright, bbox, centre_px, scale, G, radii, nrings, ring_rgb, ceiling_rgb)
        if noisy:
            # this row's window into the table of normal deviates
            off = _splitmix64(key + np.uint64(v) * _GOLDEN) % span
            _noise_row(crow, zrow, W, table, off, col_du, v - ncy, p)
        # the finished row: each output byte is written once
        _copy_row(flat[v], crow, 3 * W)
        _copy_row(depth[v], zrow, W)


@njit(parallel=True)
def _render_parallel(
    rgb, depth, M, c, lo, hi, templates, upright,
    bbox, centre_px, scale, G, radii, nrings, ring_rgb, ceiling_rgb,
    noise, key, table, nchunks,
):
    """:func:`_render_rows` on all rows, in ``nchunks`` interleaved row sets (rows k, k + nchunks, ...)

    so the threads share the beacon-heavy rows evenly.
    """
    for ch in prange(nchunks):
        _render_rows(
            ch, nchunks, rgb, depth, M, c, lo, hi, templates, upright,
            bbox, centre_px, scale, G, radii, nrings, ring_rgb, ceiling_rgb, noise, key, table,
        )


@njit
def _beacon_setup(M, R, c, K, ceiling_z, centres, outer_radii, width, height, upright, polygon):
    """Per-beacon image bounding boxes and ceiling parametrisations for one camera pose.

    Returns ``bbox`` (B, 4) int64 rows [v0, v1) and columns [u0, u1) that hold every
    pixel touching the beacon (empty when it is out of view), ``centre_px`` (B, 2)
    its projected centre (upright camera) and ``G`` (B, 3, 3) the homography from
    pixel (u, v, 1) to ceiling coordinates relative to the beacon centre [m].
    ``polygon`` (N, 2) is a unit polygon circumscribing the unit circle.
    """
    B = centres.shape[0]
    bbox = np.zeros((B, 4), dtype=np.int64)
    centre_px = np.zeros((B, 2))
    G = np.zeros((B, 3, 3))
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
        v0 = max(math.floor(vmin - 2.0), 0.0)
        v1 = min(math.ceil(vmax + 2.0) + 1.0, float(height))
        u0 = max(math.floor(umin - 2.0), 0.0)
        u1 = min(math.ceil(umax + 2.0) + 1.0, float(width))
        if v1 > v0 and u1 > u0:
            bbox[b, 0] = int(v0)
            bbox[b, 1] = int(v1)
            bbox[b, 2] = int(u0)
            bbox[b, 3] = int(u1)
    return bbox, centre_px, G


@njit
def _camera_pose(pose, T_robot_camera, Kinv):
    """T_world_camera (4, 4) for a robot pose (x, y, theta) and M = R_world_camera @ inv(K)."""
    ct = math.cos(pose[2])
    st = math.sin(pose[2])
    T_wr = np.array([[ct, -st, 0.0, pose[0]], [st, ct, 0.0, pose[1]], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    T = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            for k in range(4):
                T[i, j] += T_wr[i, k] * T_robot_camera[k, j]
    M = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                M[i, j] += T[i, k] * Kinv[k, j]
    return T, M
