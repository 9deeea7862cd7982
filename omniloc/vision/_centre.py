"""Sub-pixel beacon centres: the coverage-weighted centroid of the outer disk (private).

The images are C-contiguous (H, W, 3) uint8 (see ``_arrays``).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ._plane import _normal_solve, _row_interval, _zeros


@njit(inline="always")
def _chroma(flat, y, x):
    """max - min of the channels of pixel (x, y) of ``flat`` (H, 3 W) uint8, as int64 (unsigned indices)."""
    i = np.uint64(3) * np.uint64(x)
    yy = np.uint64(y)
    r = np.int64(flat[yy, i])
    g = np.int64(flat[yy, i + np.uint64(1)])
    b = np.int64(flat[yy, i + np.uint64(2)])
    return max(r, max(g, b)) - min(r, min(g, b))


@njit(inline="always")
def _chroma_sums(flat, y, x0, x1):
    """(sum of chroma, sum of x * chroma) over columns x0..x1 of row y: exact integers."""
    sc = 0
    sxc = 0
    for x in range(x0, x1 + 1):
        c = _chroma(flat, y, x)
        sc += c
        sxc += x * c
    return sc, sxc


@njit(inline="always")
def _segment_moments(x0, x1, u0):
    """(n, sum of dx, sum of dx^2) over the columns x0..x1 with dx = x - u0, in closed form."""
    nf = np.float64(x1 - x0 + 1)
    dm = 0.5 * (x0 + x1) - u0  # mean offset of the segment
    return nf, nf * dm, nf * dm * dm + nf * (nf * nf - 1.0) / 12.0


@njit
def _refine_centres(rgb, n, u_c, v_c, radii, u_out, v_out):
    """:func:`_refine_centre` of each of the ``n`` beacons (centroids ``u_c``, ``v_c``, disk
    radii ``radii`` (n, R) largest first) into ``u_out``, ``v_out`` [pixels]."""
    for i in range(n):
        u_out[i], v_out[i], _ = _refine_centre(rgb, u_c[i], v_c[i], radii[i, 0], radii[i, 1])


@njit(inline="always")
def _refine_centre(rgb, u0, v0, r_out, r_next):
    """Coverage-weighted centre of a beacon's outer disk [pixels]; (u, v, ok).

    A pixel on the outer edge mixes the outer ring's colour with the neutral
    ceiling, and the chroma (max - min) of such a mix is linear in the fraction
    of the pixel the disk covers. So each pixel within 1.5 px of the edge
    circle (radius ``r_out`` around the blob centroid ``(u0, v0)``) weighs
    (chroma - ceiling chroma) / (ring chroma - ceiling chroma), clipped to
    [0, 1]; the ring chroma is a plane fitted over the ring's interior (so an
    illumination gradient does not bias it) and the ceiling chroma the mean
    just outside (:func:`_ring_and_ceiling`). Pixels well inside weigh 1 and are
    counted row by row in closed form. The weighted centroid is the centre of
    the disk's area, free of the pixel-grid quantisation of a thresholded blob.
    """
    h = rgb.shape[0]
    w = rgb.shape[1]
    flat = rgb.reshape(h, 3 * w)
    rho_in = r_out - 1.5
    rho_edge = r_out + 1.5
    rho_bg = r_out + 3.5
    ring_lo = r_next + 1.5
    if rho_in - ring_lo < 1.0:
        return u0, v0, False
    in2, edge2, bg2, lo2 = rho_in * rho_in, rho_edge * rho_edge, rho_bg * rho_bg, ring_lo * ring_lo
    ya = max(0, int(math.floor(v0 - rho_bg)))
    yb = min(h - 1, int(math.ceil(v0 + rho_bg)))
    plane, bgf, ok = _ring_and_ceiling(flat, u0, v0, ya, yb, (in2, edge2, bg2, lo2))
    if not ok:
        return u0, v0, False
    sw = swx = swy = 0.0
    for y in range(ya, yb + 1):
        dy = y - v0
        dy2 = dy * dy
        ea, eb = _row_interval(u0, edge2, dy2, w)
        if eb < ea:
            continue
        ia, ib = _row_interval(u0, in2, dy2, w)
        if ib >= ia:  # interior: weight 1, in closed form
            n = ib - ia + 1
            sw += n
            swx += 0.5 * (ia + ib) * n - u0 * n
            swy += dy * n
        else:
            ia, ib = eb + 1, eb
        for x0, x1 in ((ea, min(ia - 1, eb)), (max(ib + 1, ea), eb)):
            for x in range(x0, x1 + 1):
                dx = x - u0
                full = plane[0] * dx + plane[1] * dy + plane[2] - bgf
                if not full > 0.0:
                    return u0, v0, False
                wt = min(1.0, max(0.0, (np.float64(_chroma(flat, y, x)) - bgf) / full))
                sw += wt
                swx += wt * dx
                swy += wt * dy
    if not sw > 0.0:
        return u0, v0, False
    return u0 + swx / sw, v0 + swy / sw, True


@njit(inner=True)
def _ring_and_ceiling(flat, u0, v0, ya, yb, radii2):
    """The ring's chroma as a plane c0 + c1 dx + c2 dy (dx = x - u0, dy = y - v0) fitted over
    its interior, and the ceiling's mean chroma in the band just outside the edge, from
    rows ya..yb of ``flat`` (H, 3 W) around (u0, v0); ``radii2`` holds the squared radii
    (inner edge, outer edge, outer band, inside of the ring) [pixels^2]. Returns
    (plane (3,), ceiling chroma, ok); not ok when the ring or the band holds too few pixels.

    The plane's sums of positions are closed forms per row segment and its sums of chroma
    exact integers, so only the edge band costs float work per pixel."""
    in2, edge2, bg2, lo2 = radii2
    w = flat.shape[1] // 3
    s_xx = s_xy = s_x = s_yy = s_y = s_1 = r_x = r_y = r_1 = 0.0
    bg = 0
    n_bg = 0
    for y in range(ya, yb + 1):
        dy = y - v0
        dy2 = dy * dy
        oa, ob = _row_interval(u0, in2, dy2, w)
        ia, ib = _row_interval(u0, lo2, dy2, w)
        if ib < ia:
            ia, ib = ob + 1, ob  # no hole in this row: one segment
        for x0, x1 in ((oa, min(ia - 1, ob)), (max(ib + 1, oa), ob)):
            if x1 < x0:
                continue
            n, sdx, sdx2 = _segment_moments(x0, x1, u0)
            sc, sxc = _chroma_sums(flat, y, x0, x1)
            s_xx += sdx2
            s_xy += sdx * dy
            s_x += sdx
            s_yy += n * dy2
            s_y += n * dy
            s_1 += n
            r_x += np.float64(sxc) - u0 * np.float64(sc)
            r_y += dy * np.float64(sc)
            r_1 += np.float64(sc)
        ba, bb = _row_interval(u0, bg2, dy2, w)
        ea, eb = _row_interval(u0, edge2, dy2, w)
        if eb < ea:
            ea, eb = bb + 1, bb
        for x0, x1 in ((ba, min(ea - 1, bb)), (max(eb + 1, ba), bb)):
            if x1 >= x0:
                sc, _ = _chroma_sums(flat, y, x0, x1)
                bg += sc
                n_bg += x1 - x0 + 1
    if s_1 < 3.0 or n_bg == 0:
        return _zeros(3), 0.0, False
    plane, ok = _normal_solve(s_xx, s_xy, s_x, s_yy, s_y, s_1, r_x, r_y, r_1)
    if not ok:
        plane[0] = 0.0
        plane[1] = 0.0
        plane[2] = r_1 / s_1
    return plane, bg / n_bg, True
