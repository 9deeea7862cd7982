"""Compiled kernels of the lens layer of ``detect`` (private; see :mod:`omniloc.vision.lens`).

They are imported only when a frame comes with lens distortion, so the pinhole
detector never compiles them.
"""

import math

import numpy as np

from .._jit import njit
from ..geometry.distortion import distort_jacobian_kernel, distort_point_kernel, undistort_point_kernel
from ..geometry.linalg import sym3_cofactors
from ._plane import _robust_plane, _sample_step

#: Least-squares sums per block: n, sx, sy, sxx, sxy, syy, sv, sxv, syv, svv
#: (x, y the undistorted normalized coordinates, v = 1 / depth).
LENS_STATS = 10


@njit
def _undistorted_map(width, height, pinhole, coeffs):
    """Undistorted normalized coordinates (x, y) of every pixel centre of an image of
    ``width`` x ``height`` pixels, (H, W) float64 each, for the intrinsics ``pinhole``
    (fx, fy, cx, cy) [pixels] and the lens ``coeffs`` (k1, k2, p1, p2, k3); NaN where the
    lens model cannot be inverted (see :mod:`omniloc.geometry.distortion`)."""
    fx, fy, cx, cy = pinhole
    k1, k2, p1, p2, k3 = coeffs
    xs = np.empty((height, width))
    ys = np.empty((height, width))
    for v in range(height):
        yd = (v - cy) / fy
        for u in range(width):
            xs[v, u], ys[v, u] = undistort_point_kernel((u - cx) / fx, yd, k1, k2, p1, p2, k3)
    return xs, ys


@njit
def _lens_block_sums(depth, xs, ys, row_step, block):
    """Per ``block`` x ``block`` block, the :data:`LENS_STATS` sums of v = a x + b y + c over the
    valid pixels (0 < depth < inf, invertible lens) of every ``row_step``-th row, in float64
    ((n_block_rows, n_block_cols, LENS_STATS)). ``depth`` float32; ``xs``, ``ys`` (H, W)
    float32, NaN where the lens cannot be inverted. Each row's run of a block is summed
    in scalars, then added to the block's sums."""
    h, w = depth.shape
    nby = (h + block - 1) // block
    nbx = (w + block - 1) // block
    sums = np.zeros((nby, nbx, LENS_STATS))
    for r in range(0, h, row_step):
        by = r // block
        drow = depth[r]
        xrow = xs[r]
        yrow = ys[r]
        for bx in range(nbx):
            n = sx = sy = sxx = sxy = syy = sv = sxv = syv = svv = 0.0
            for c in range(bx * block, min(w, bx * block + block)):
                z = drow[c]
                iv = np.float32(1.0) / z
                x = xrow[c]
                y = yrow[c]
                # a valid depth (0 < z < inf) and an invertible pixel (NaN compares false);
                # branch-free, so the loop vectorises
                ok = (iv > np.float32(0.0)) & (iv < np.float32(np.inf)) & (x == x)
                m = np.float32(1.0) if ok else np.float32(0.0)
                iv = iv if ok else np.float32(0.0)
                x = x if ok else np.float32(0.0)
                y = y if ok else np.float32(0.0)
                n += m
                sx += x
                sy += y
                sxx += x * x
                sxy += x * y
                syy += y * y
                sv += iv
                sxv += x * iv
                syv += y * iv
                svv += iv * iv
            if n > 0.0:
                s = sums[by, bx]
                s[0] += n
                s[1] += sx
                s[2] += sy
                s[3] += sxx
                s[4] += sxy
                s[5] += syy
                s[6] += sv
                s[7] += sxv
                s[8] += syv
                s[9] += svv
    return sums


#: Vertices of the polygon that stands for a beacon's outer edge in :func:`_lens_centres`.
_EDGE_VERTICES = 48


@njit(inner=True)
def _area_shift(x, y, r, k1, k2, p1, p2, k3):
    """How far the lens moves the centre of the area of a disk (undistorted normalized centre
    (x, y), radius r) off the image of its centre: (dx, dy) in distorted normalized units.
    The disk's edge is a polygon of :data:`_EDGE_VERTICES` vertices taken through the lens;
    the centre of its area by Green's theorem."""
    xd0, yd0 = distort_point_kernel(x, y, k1, k2, p1, p2, k3)
    step = 2.0 * math.pi / _EDGE_VERTICES
    px, py = distort_point_kernel(x + r, y, k1, k2, p1, p2, k3)
    area = cx = cy = 0.0
    for i in range(1, _EDGE_VERTICES + 1):
        qx, qy = distort_point_kernel(x + r * math.cos(i * step), y + r * math.sin(i * step), k1, k2, p1, p2, k3)
        # about the image of the centre, so the sums do not lose digits
        ax, ay, bx, by = px - xd0, py - yd0, qx - xd0, qy - yd0
        cross = ax * by - bx * ay
        area += cross
        cx += (ax + bx) * cross
        cy += (ay + by) * cross
        px, py = qx, qy
    if area == 0.0:
        return 0.0, 0.0
    return cx / (3.0 * area), cy / (3.0 * area)


@njit
def _lens_centres(uv, radius_px, pinhole, coeffs):
    """Undistorted normalized centres (N, 2) of detected centres ``uv`` (N, 2) [pixels], the
    centres of the outer disks' areas in the image (radius ``radius_px`` (N,) [pixels]):
    the lens's shift of a disk's area centre (:func:`_area_shift`) removed, twice, as it
    depends on where the centre is; NaN beyond the range where the lens can be inverted.
    ``pinhole``: (fx, fy, cx, cy) [pixels]; ``coeffs``: (k1, k2, p1, p2, k3)."""
    fx, fy, cx, cy = pinhole
    k1, k2, p1, p2, k3 = coeffs
    n = uv.shape[0]
    out = np.empty((n, 2))
    for i in range(n):
        xm = (uv[i, 0] - cx) / fx
        ym = (uv[i, 1] - cy) / fy
        x, y = undistort_point_kernel(xm, ym, k1, k2, p1, p2, k3)
        for _ in range(2):
            if not (math.isfinite(x) and math.isfinite(y)):
                break
            a, b, c, d = distort_jacobian_kernel(x, y, k1, k2, p1, p2, k3)
            # the disk's radius in undistorted units: its image radius over the lens's local scale
            r = radius_px[i] / math.sqrt(fx * fy * abs(a * d - b * c))
            dx, dy = _area_shift(x, y, r, k1, k2, p1, p2, k3)
            x, y = undistort_point_kernel(xm - dx, ym - dy, k1, k2, p1, p2, k3)
        out[i, 0] = x
        out[i, 1] = y
    return out


@njit(inline="always")
def _lens_disk_samples(depth, xs, ys, disks, step):
    """(x, y, 1 / depth) arrays of the valid depth pixels on a grid of ``step`` pixels within 0.9
    of each disk's radius, ``disks`` rows (u, v, radius) [pixels] in the (distorted) image."""
    h, w = depth.shape
    bound = 0
    for i in range(disks.shape[0]):
        side = (2 * int(math.ceil(0.9 * disks[i, 2])) + 3) // step + 2
        bound += side * side
    xn = np.empty(bound)
    yn = np.empty(bound)
    iz = np.empty(bound)
    k = 0
    for i in range(disks.shape[0]):
        u0, v0, r = disks[i, 0], disks[i, 1], 0.9 * disks[i, 2]
        for row in range(max(0, int(math.floor(v0 - r))), min(h, int(math.ceil(v0 + r)) + 1), step):
            for col in range(max(0, int(math.floor(u0 - r))), min(w, int(math.ceil(u0 + r)) + 1), step):
                if (col - u0) ** 2 + (row - v0) ** 2 > r * r or k >= bound:
                    continue
                z = depth[row, col]
                x = xs[row, col]
                y = ys[row, col]
                if z > 0.0 and z < np.inf and math.isfinite(x) and math.isfinite(y):
                    xn[k] = x
                    yn[k] = y
                    iz[k] = 1.0 / z
                    k += 1
    return xn[:k], yn[:k], iz[:k]


@njit
def _lens_disk_sums(depth, xs, ys, disks):
    """The :data:`LENS_STATS` sums over the valid depth pixels within 0.9 of each disk's radius,
    ``disks`` rows (u, v, radius) [pixels] in the (distorted) image: the beacons, which lie on
    the ceiling. As for the pinhole seed (``_plane._robust_start``), only pixels within the cut
    of a robust plane through a grid sample of them count, so a few wrong depth returns move
    nothing. A pixel in two disks counts twice (beacons do not overlap)."""
    h, w = depth.shape
    xn, yn, iz = _lens_disk_samples(depth, xs, ys, disks, _sample_step(disks, 0.9))
    coef, cut, robust = _robust_plane(xn, yn, iz)
    if not robust:
        cut = np.inf
    a, b, c = coef[0], coef[1], coef[2]
    t = np.zeros(LENS_STATS)
    for i in range(disks.shape[0]):
        u0, v0, r = disks[i, 0], disks[i, 1], 0.9 * disks[i, 2]
        for row in range(max(0, int(math.floor(v0 - r))), min(h, int(math.ceil(v0 + r)) + 1)):
            for col in range(max(0, int(math.floor(u0 - r))), min(w, int(math.ceil(u0 + r)) + 1)):
                if (col - u0) ** 2 + (row - v0) ** 2 > r * r:
                    continue
                z = depth[row, col]
                x = xs[row, col]
                y = ys[row, col]
                if not (z > 0.0 and z < np.inf and math.isfinite(x) and math.isfinite(y)):
                    continue
                iv = 1.0 / z
                if not abs(iv - (a * x + b * y + c)) < cut:
                    continue
                t[0] += 1.0
                t[1] += x
                t[2] += y
                t[3] += x * x
                t[4] += x * y
                t[5] += y * y
                t[6] += iv
                t[7] += x * iv
                t[8] += y * iv
                t[9] += iv * iv
    return t


@njit
def _solve_sums(t):
    """Least-squares plane (a, b, c) of the sums ``t`` (LENS_STATS,), its inverse normal matrix,
    the per-pixel residual spread [1/m], and ok (False when singular,
    ``geometry.linalg.sym3_cofactors``, or fewer than 3 pixels)."""
    det, c00, c01, c02, c11, c12, c22 = sym3_cofactors(t[3], t[4], t[1], t[5], t[2], t[0])
    if t[0] < 3.0 or det == 0.0:
        return np.zeros(3), np.zeros((3, 3)), 0.0, False
    minv = np.empty((3, 3))
    minv[0, 0], minv[0, 1], minv[0, 2] = c00 / det, c01 / det, c02 / det
    minv[1, 0], minv[1, 1], minv[1, 2] = c01 / det, c11 / det, c12 / det
    minv[2, 0], minv[2, 1], minv[2, 2] = c02 / det, c12 / det, c22 / det
    sol = np.empty(3)
    for r in range(3):
        sol[r] = minv[r, 0] * t[7] + minv[r, 1] * t[8] + minv[r, 2] * t[6]
    a, b, c = sol[0], sol[1], sol[2]
    # the residual sum of squares, sum (v - a x - b y - c)^2, from the sums
    rss = (t[9] - 2.0 * (a * t[7] + b * t[8] + c * t[6]) + a * a * t[3] + b * b * t[5] + c * c * t[0]
           + 2.0 * (a * b * t[4] + a * c * t[1] + b * c * t[2]))
    return sol, minv, math.sqrt(max(rss, 0.0) / max(t[0] - 3.0, 1.0)), True


@njit
def _lens_plane_fit(sums, coef, sigma, minv, k_sigma, floor, trust, iterations):
    """Least squares over the blocks whose mean inverse-depth residual from the plane is
    within ``k_sigma`` of its standard deviation, grown from a start plane.

    A block's mean residual has the standard deviation ``sigma * sqrt(1 / n + q)``
    (``sigma`` the per-pixel spread [1/m], ``n`` its pixels, ``q = p^T minv p``
    the start plane's uncertainty at the block's mean position p = (x, y, 1));
    ``floor`` [1/m] is added for float32 depth rounding. A wall, or the part of
    a block that holds one, moves the mean far more than that. Only blocks
    where ``q n`` is at most ``trust`` (or, if none, the best-known blocks)
    are judged, so a start from the beacons' disks grows over the ceiling and
    never judges a far block, or a wall, by a long extrapolation; each refit's
    own inverse normal matrix and spread then replace ``minv`` and ``sigma``
    (``sigma`` never below its start). With ``minv`` zeros every block is
    judged from the first iteration. Stops when the blocks taken do not change.
    Returns (coef (3,), per-pixel residual spread [1/m], pixels used, ok).
    """
    nb = sums.shape[0] * sums.shape[1]
    flat = sums.reshape(nb, LENS_STATS)
    coef = coef.copy()
    live = np.empty(nb, np.int64)
    n_live = 0
    for i in range(nb):
        if flat[i, 0] >= 1.0:
            live[n_live] = i
            n_live += 1
    qs = np.empty(n_live)
    taken = np.zeros(n_live, np.bool_)
    spread = sigma
    used = 0
    ok = False
    for it in range(iterations):
        a, b, c = coef[0], coef[1], coef[2]
        reach = np.inf
        for j in range(n_live):
            s = flat[live[j]]
            px, py = s[1] / s[0], s[2] / s[0]
            q = 0.0
            for r in range(3):
                pr = px if r == 0 else (py if r == 1 else 1.0)
                for col in range(3):
                    pc = px if col == 0 else (py if col == 1 else 1.0)
                    q += pr * minv[r, col] * pc
            qs[j] = max(q, 0.0)
            reach = min(reach, qs[j] * s[0])
        reach = max(reach, trust)
        t = np.zeros(LENS_STATS)
        changed = False
        for j in range(n_live):
            s = flat[live[j]]
            n = s[0]
            take = False
            if qs[j] * n <= reach:
                res = (s[6] - a * s[1] - b * s[2] - c * n) / n
                take = abs(res) < k_sigma * spread * math.sqrt(1.0 / n + qs[j]) + floor
            if take:
                for m in range(LENS_STATS):
                    t[m] += s[m]
            if take != taken[j]:
                changed = True
                taken[j] = take
        if t[0] < 3.0:
            return coef, spread, 0, False
        if it > 0 and not changed:
            break
        sol, fit_minv, fit_spread, ok = _solve_sums(t)
        if not ok:
            return coef, spread, 0, False
        for m in range(3):  # element by element: no slice-assignment shape check to compile
            coef[m] = sol[m]
        if minv[2, 2] != 0.0:
            minv = fit_minv
        spread = max(fit_spread, sigma)
        used = int(t[0])
    return coef, spread, used, ok
