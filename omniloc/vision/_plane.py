"""Plane fits of the inverse depth: least squares, Tukey-robust, over seed disks, over blocks (private).

A plane n . P = d seen by a pinhole camera has an inverse depth that is affine
in the normalised image coordinates (xn, yn) = K^-1 (u, v, 1):
    1 / z = a * xn + b * yn + c,   (a, b, c) = n / d.
Stereo depth noise grows with z**2, so its inverse-depth noise is uniform:
ordinary least squares on 1 / z is the right estimator. The block fit takes
the per-block sums of ``_blocks``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit, prefetch
from ..geometry.linalg import sym3_cofactors
from ..geometry.numeric import median_inplace, select
from ._arrays import PREFETCH_ROWS
from ._blocks import BLOCK_STATS


@njit(inner=True)
def _zeros(n):
    """``np.zeros(n)`` in the kernels' one allocation form, ``np.empty`` and a loop (see ``_arrays``)."""
    a = np.empty(n)
    for i in range(n):
        a[i] = 0.0
    return a


@njit(inner=True)
def _zero_matrix():
    """A 3 x 3 float64 matrix of zeros (as :func:`_zeros`)."""
    a = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            a[i, j] = 0.0
    return a


@njit
def _depth_samples(depth, xs_col, ys_row, step):
    """Normalised coordinates and inverse depth of the valid pixels on a grid of ``step``."""
    h, w = depth.shape
    off = step // 2
    ny = (h - off + step - 1) // step
    nx = (w - off + step - 1) // step
    xn = np.empty(ny * nx)
    yn = np.empty(ny * nx)
    iz = np.empty(ny * nx)
    n = 0
    for y in range(off, h, step):
        yv = ys_row[y]
        for x in range(off, w, step):
            z = depth[y, x]
            if z > 0 and z < np.inf:
                xn[n] = xs_col[x]
                yn[n] = yv
                iz[n] = 1.0 / z
                n += 1
    return xn[:n], yn[:n], iz[:n]


@njit(inner=True)
def _normal_solve(s_xx, s_xy, s_x, s_yy, s_y, s_1, r_x, r_y, r_1):
    """Solve the 3 x 3 normal equations of iz = a xn + b yn + c from their sums
    (``geometry.linalg.sym3_cofactors``); (x (3,), ok), x zeros when singular."""
    det, c00, c01, c02, c11, c12, c22 = sym3_cofactors(s_xx, s_xy, s_x, s_yy, s_y, s_1)
    x = _zeros(3)
    if det == 0.0:
        return x, False
    x[0] = (c00 * r_x + c01 * r_y + c02 * r_1) / det
    x[1] = (c01 * r_x + c11 * r_y + c12 * r_1) / det
    x[2] = (c02 * r_x + c12 * r_y + c22 * r_1) / det
    return x, True


# Reassociation lets LLVM vectorise the sums of the plane fits; NaN and inf
# stay honoured (no "nnan" / "ninf"), so invalid depth is still recognised.
_ROW_FASTMATH = {"reassoc", "contract", "arcp", "nsz", "afn"}


@njit
def _fit_plane_robust(xn, yn, iz, start_quantile, start_scale, min_iterations, max_iterations):
    """Tukey-weighted least squares of iz = a xn + b yn + c; (coef (3,), scale, ok).

    Starts from the flat plane at the ``start_quantile`` of ``iz`` (walls lie
    in front of the ceiling, so the ceiling holds the smallest inverse depths)
    with a scale of ``start_scale`` times that value; see ``_tukey_plane``.
    When walls fill much of the view this start can settle on a compromise
    between ceiling and walls: ``_disk_plane`` gives a start on the ceiling.
    """
    n = iz.shape[0]
    if n < 3:
        return _zeros(3), 0.0, False
    start = _zeros(3)
    start[2] = select(iz.copy(), n, min(n - 1, int(start_quantile * n)))
    return _tukey_plane(xn, yn, iz, start, start_scale * start[2], min_iterations, max_iterations)


@njit(fastmath=_ROW_FASTMATH, inner=True)
def _tukey_plane(xn, yn, iz, start, start_scale, min_iterations, max_iterations):
    """Tukey-weighted least squares of iz = a xn + b yn + c from the plane ``start`` (3,)
    with the residual scale ``start_scale``; (coef (3,), scale, ok).

    At each iteration the scale shrinks to the robust spread (1.4826 median
    absolute residual) of the points within the Tukey cut, until the plane
    stops moving and the scale stops shrinking (between ``min_iterations`` and
    ``max_iterations``; exact, noise-free depth needs more, as the scale
    shrinks towards float rounding). The scale never falls below 1e-6 of the
    start's inverse depth at the optical axis.
    """
    n = iz.shape[0]
    coef = start.copy()
    if n < 3:
        return coef, 0.0, False
    floor = 1e-6 * abs(start[2]) + 1e-12
    scale = max(start_scale, floor)
    e = np.empty(n)
    ok = False
    for it in range(max_iterations):
        a, b, c = coef[0], coef[1], coef[2]
        cut = 4.685 * scale
        s_xx = s_xy = s_x = s_yy = s_y = s_1 = r_x = r_y = r_1 = 0.0
        kept = 0
        for i in range(n):
            x = xn[i]
            y = yn[i]
            v = iz[i]
            t = (v - (a * x + b * y + c)) / cut
            if t * t < 1.0:
                wt = (1.0 - t * t) * (1.0 - t * t)
                s_xx += wt * x * x
                s_xy += wt * x * y
                s_x += wt * x
                s_yy += wt * y * y
                s_y += wt * y
                s_1 += wt
                r_x += wt * x * v
                r_y += wt * y * v
                r_1 += wt * v
                kept += 1
        if kept < 3:
            return coef, scale, False
        sol, ok = _normal_solve(s_xx, s_xy, s_x, s_yy, s_y, s_1, r_x, r_y, r_1)
        if not ok:
            return coef, scale, False
        change = max(abs(sol[0] - a), abs(sol[1] - b), abs(sol[2] - c))
        for m in range(3):  # element by element: no slice-assignment shape check to compile
            coef[m] = sol[m]
        a, b, c = coef[0], coef[1], coef[2]
        k = 0
        for i in range(n):
            res = abs(iz[i] - (a * xn[i] + b * yn[i] + c))
            if res < cut:
                e[k] = res
                k += 1
        if k < 3:
            return coef, scale, False
        new_scale = max(1.4826 * median_inplace(e, k), floor)
        # converged: the plane no longer moves and the scale no longer shrinks
        converged = it >= min_iterations - 1 and change < 1e-3 * new_scale and new_scale > 0.9 * scale
        scale = new_scale
        if converged:
            break
    return coef, scale, ok


#: Disk pixels sampled for the robust start of the seed plane (on a grid): about this many.
SEED_SAMPLES = 128
#: Most Tukey iterations of that start: it needs only a cut that keeps gross errors out.
SEED_ITERATIONS = 4
#: The seed plane keeps the disk pixels within this many robust spreads of the robust plane
#: fitted to the samples (Tukey's cut: a pixel of Gaussian noise falls outside it about once
#: in 400 000).
SEED_CUT = 4.685


@njit(inline="always")
def _disk_samples(depth, xs_col, ys_row, disks, step):
    """Normalised coordinates and inverse depth of the valid depth pixels on a grid of ``step``
    pixels within the disks ``disks`` (N, 3), rows (u, v, radius) [pixels]: (xn, yn, iz) arrays."""
    h, w = depth.shape
    bound = 0
    for i in range(disks.shape[0]):
        side = (2 * int(math.ceil(disks[i, 2])) + 2) // step + 2
        bound += side * side
    xn = np.empty(bound)
    yn = np.empty(bound)
    iz = np.empty(bound)
    k = 0
    for i in range(disks.shape[0]):
        u0, v0, r = disks[i, 0], disks[i, 1], disks[i, 2]
        r2 = r * r
        for y in range(max(0, int(math.ceil(v0 - r))), min(h - 1, int(math.floor(v0 + r))) + 1, step):
            x0, x1 = _row_interval(u0, r2, (y - v0) * (y - v0), w)
            for x in range(x0, x1 + 1, step):
                z = np.float64(depth[y, x])
                if z > 0.0 and z < np.inf and k < bound:
                    xn[k] = xs_col[x]
                    yn[k] = ys_row[y]
                    iz[k] = 1.0 / z
                    k += 1
    return xn[:k], yn[:k], iz[:k]


@njit(inline="always")
def _robust_plane(xn, yn, iz):
    """A robust plane iz = a xn + b yn + c through samples of the beacons' disks and the cut
    around it [1/m]: Tukey-weighted least squares (:func:`_tukey_plane`, at most
    :data:`SEED_ITERATIONS`) started flat at their median with the scale of their median
    absolute deviation. (coef (3,), cut, ok). The cut needs only to keep wrong depth returns
    (a speckle, another surface seen through a hole) out of the seed plane, which is the
    least-squares fit of the pixels within it."""
    n = iz.shape[0]
    start = _zeros(3)
    if n < 3:
        return start, np.inf, False
    e = iz.copy()
    start[2] = median_inplace(e, n)
    for i in range(n):
        e[i] = abs(iz[i] - start[2])
    coef, scale, ok = _tukey_plane(xn, yn, iz, start, 1.4826 * median_inplace(e, n), 2, SEED_ITERATIONS)
    return coef, SEED_CUT * scale, ok


@njit(inline="always")
def _sample_step(disks, reach):
    """Grid step [pixels] that samples about :data:`SEED_SAMPLES` pixels of the disks ``disks``
    (N, 3), rows (u, v, radius) [pixels], within ``reach`` of each radius."""
    area = 0.0
    for i in range(disks.shape[0]):
        area += math.pi * (reach * disks[i, 2]) ** 2
    return max(1, int(math.sqrt(area / SEED_SAMPLES)))


@njit(inline="always")
def _robust_start(depth, xs_col, ys_row, disks):
    """:func:`_robust_plane` over the disks' depth pixels on a grid of :func:`_sample_step`."""
    xn, yn, iz = _disk_samples(depth, xs_col, ys_row, disks, _sample_step(disks, 1.0))
    return _robust_plane(xn, yn, iz)


@njit(inline="always", fastmath=_ROW_FASTMATH)
def _disk_plane(depth, xs_col, ys_row, disks):
    """Least-squares plane iz = a xn + b yn + c over the valid depth pixels within the
    disks ``disks`` (N, 3), rows (u, v, radius) [pixels]: surfaces known to lie on the
    ceiling (the beacons). Only pixels within the cut of a robust plane through a sample
    of them take part (:func:`_robust_start`), so a few wrong depth returns inside a
    disk move nothing; with depth as the ceiling gives it no pixel is left out. A pixel in
    two disks counts twice (beacons do not overlap).

    Returns (coef (3,), sigma, se, minv (3, 3), n, ok): ``sigma`` is the RMS
    inverse-depth residual of the pixels used, ``se`` the largest standard error
    of the fitted plane at the four image corners [1/m], ``minv`` the inverse
    of the fit's normal matrix (its covariance is sigma**2 * minv), ``n`` the
    pixels used.
    """
    h, w = depth.shape
    start, cut, robust = _robust_start(depth, xs_col, ys_row, disks)
    if not robust:
        cut = np.inf
    a0, b0, c0 = start[0], start[1], start[2]
    s_xx = s_xy = s_x = s_yy = s_y = s_1 = r_x = r_y = r_1 = r_vv = 0.0
    n = 0
    for i in range(disks.shape[0]):
        u0, v0, r = disks[i, 0], disks[i, 1], disks[i, 2]
        r2 = r * r
        for y in range(max(0, int(math.ceil(v0 - r))), min(h - 1, int(math.floor(v0 + r))) + 1):
            x0, x1 = _row_interval(u0, r2, (y - v0) * (y - v0), w)
            yv = ys_row[y]
            # the disk's rows are short and scattered: ask for the one PREFETCH_ROWS below now
            for xp in range(x0, x1 + 1, 16):
                prefetch(depth, min(y + PREFETCH_ROWS, h - 1), xp)
            # row sums first: x and x^2 of the row's pixels, the rest per pixel
            rn = rx = rxx = rv = rxv = rvv = 0.0
            row_plane = b0 * yv + c0
            for x in range(x0, x1 + 1):
                z = np.float64(depth[y, x])
                xv = xs_col[x]
                ok = (z > 0.0) & (z < np.inf)
                v = 1.0 / z if ok else 0.0
                ok = ok & (abs(v - (a0 * xv + row_plane)) < cut)
                m = 1.0 if ok else 0.0  # branch-free, so the loop vectorises
                v = v if ok else 0.0
                rn += m
                rx += xv * m
                rxx += xv * xv * m
                rv += v
                rxv += xv * v
                rvv += v * v
            s_xx += rxx
            s_xy += rx * yv
            s_x += rx
            s_yy += rn * yv * yv
            s_y += rn * yv
            s_1 += rn
            r_x += rxv
            r_y += rv * yv
            r_1 += rv
            r_vv += rvv
            n += int(rn)
    if n < 3:
        return _zeros(3), 0.0, 0.0, _zero_matrix(), n, False
    coef, ok = _normal_solve(s_xx, s_xy, s_x, s_yy, s_y, s_1, r_x, r_y, r_1)
    if not ok:
        return coef, 0.0, 0.0, _zero_matrix(), n, False
    # residual sum of squares of a least-squares fit: sum v^2 - coef . rhs
    rss = r_vv - (coef[0] * r_x + coef[1] * r_y + coef[2] * r_1)
    sigma = math.sqrt(max(rss, 0.0) / max(n - 3, 1))
    # standard error of the plane at a corner p = (x, y, 1): sigma * sqrt(p^T M^-1 p)
    minv, ok = _inverse_normal(s_xx, s_xy, s_x, s_yy, s_y, s_1)
    if not ok:
        return coef, 0.0, 0.0, minv, n, False
    worst = 0.0
    for cx in (xs_col[0], xs_col[w - 1]):
        for cy in (ys_row[0], ys_row[h - 1]):
            worst = max(worst, _quadratic(minv, cx, cy))
    return coef, sigma, sigma * math.sqrt(worst), minv, n, True


@njit(inner=True)
def _inverse_normal(s_xx, s_xy, s_x, s_yy, s_y, s_1):
    """Inverse of the normal matrix [[s_xx, s_xy, s_x], [s_xy, s_yy, s_y], [s_x, s_y, s_1]]
    (``geometry.linalg.sym3_cofactors``); (inv (3, 3), ok), inv zeros when singular."""
    det, c00, c01, c02, c11, c12, c22 = sym3_cofactors(s_xx, s_xy, s_x, s_yy, s_y, s_1)
    if det == 0.0:
        return _zero_matrix(), False
    inv = np.empty((3, 3))
    inv[0, 0], inv[0, 1], inv[0, 2] = c00 / det, c01 / det, c02 / det
    inv[1, 0], inv[1, 1], inv[1, 2] = c01 / det, c11 / det, c12 / det
    inv[2, 0], inv[2, 1], inv[2, 2] = c02 / det, c12 / det, c22 / det
    return inv, True


@njit(inline="always")
def _quadratic(m, x, y):
    """p^T m p for p = (x, y, 1) and a symmetric 3 x 3 ``m``."""
    return (m[0, 0] * x * x + m[1, 1] * y * y + m[2, 2]
            + 2.0 * (m[0, 1] * x * y + m[0, 2] * x + m[1, 2] * y))


@njit(inline="always")
def _row_interval(u0, t2, dy2, w):
    """Columns x in [0, w) with (x - u0)**2 <= t2 - dy2, as (first, last); last < first when none."""
    q2 = t2 - dy2
    if q2 < 0.0:
        return 0, -1
    q = math.sqrt(q2)
    return max(0, int(math.ceil(u0 - q))), min(w - 1, int(math.floor(u0 + q)))


@njit(inline="always")
def _live_blocks(flat):
    """The blocks of ``flat`` (nb, BLOCK_STATS) that hold pixels: (live (n,) their rows of
    ``flat``, then (nb,) arrays whose first n items are each one's pixel count, mean xn, mean
    yn, mean inverse depth and 1 / count), so that the iterations of :func:`_fit_plane_blocks`
    are plain loops over arrays."""
    nb = flat.shape[0]
    cnt = np.empty(nb)
    mx = np.empty(nb)
    my = np.empty(nb)
    mv = np.empty(nb)
    inv_n = np.empty(nb)
    n_live = 0
    live = np.empty(nb, np.int64)
    for i in range(nb):
        n = flat[i, 0]
        if n >= 1.0:
            live[n_live] = i
            r = 1.0 / n
            cnt[n_live] = n
            mx[n_live] = flat[i, 1] * r
            my[n_live] = flat[i, 2] * r
            mv[n_live] = flat[i, 6] * r
            inv_n[n_live] = r
            n_live += 1
    return live[:n_live], cnt, mx, my, mv, inv_n


@njit
def _fit_plane_blocks(sums, coef, sigma, k_sigma, iterations, minv, trust, grow):
    """Least squares over the blocks whose mean inverse-depth residual from the plane is
    below ``k_sigma`` standard deviations: a wall, or the part of a block that
    holds one, moves the mean of many pixels far more than their noise does,
    even where single pixels cannot tell it from the ceiling.

    The standard deviation of a block's mean residual is
    ``sigma * sqrt(1 / n + p^T minv p)``: its ``n`` pixels' noise and the
    uncertainty of the plane at the block's mean position p = (xn, yn, 1),
    where ``minv`` is the inverse normal matrix of the pixels the plane was
    fitted to (zeros: a plane fitted to far more pixels than a block holds).
    Only blocks where that uncertainty is at most ``trust`` times the noise
    variance of the block's mean (or, if there are none, the blocks where it
    is smallest) take part; the rest wait until a refit over
    the accepted blocks knows the plane there well enough. So a fit started
    from a small patch (a beacon's disk) grows over the ceiling step by step
    and never judges a far block, or a wall, by a long extrapolation.
    With ``grow`` each refit's own inverse normal matrix replaces ``minv``;
    without, ``minv`` stays as given (zeros: the mean test alone).
    Stops early when an iteration takes the same blocks as the one before.
    Returns (coef (3,), pixels used, ok).
    """
    flat = sums.reshape(sums.shape[0] * sums.shape[1], BLOCK_STATS)
    coef = coef.copy()
    minv = minv.copy()
    live, cnt, mx, my, mv, inv_n = _live_blocks(flat)  # no pixels: never taken
    n_live = live.shape[0]
    qs = np.empty(n_live)
    taken = np.empty(n_live, np.bool_)
    for j in range(n_live):
        taken[j] = False
    used = 0
    ok = False
    t = np.empty(BLOCK_STATS)
    for it in range(iterations):
        a, b, c = coef[0], coef[1], coef[2]
        slack = 2e-6 * abs(c)
        # plane uncertainty at each block; at least the best-known block takes part
        reach = np.inf
        for j in range(n_live):
            q = max(_quadratic(minv, mx[j], my[j]), 0.0)
            qs[j] = q
            reach = min(reach, q * cnt[j])
        reach = max(reach, trust)
        for m in range(BLOCK_STATS):
            t[m] = 0.0
        changed = False
        for j in range(n_live):
            q = qs[j]
            # the plane not known well enough here yet: not now
            take = False
            if q * cnt[j] <= reach:
                mean_res = mv[j] - (a * mx[j] + b * my[j] + c)
                # the small absolute term covers float32 rounding when there is no noise
                take = abs(mean_res) < k_sigma * sigma * math.sqrt(inv_n[j] + q) + slack
            if take:
                for m in range(BLOCK_STATS):
                    t[m] += flat[live[j], m]
            if take != taken[j]:
                changed = True
                taken[j] = take
        if t[0] < 3.0:
            return coef, 0, False
        if it > 0 and not changed:
            break  # the same blocks as last time: coef is their fit already
        sol, ok = _normal_solve(t[3], t[4], t[1], t[5], t[2], t[0], t[7], t[8], t[6])
        if not ok:
            return coef, 0, False
        for m in range(3):
            coef[m] = sol[m]
        if grow:
            minv, _ = _inverse_normal(t[3], t[4], t[1], t[5], t[2], t[0])
        used = int(t[0])
    return coef, used, ok


@njit(fastmath=_ROW_FASTMATH)
def _disk_plane_kernel(depth, xs_col, ys_row, disks):
    """:func:`_disk_plane` on its own (inlined there, so it takes this kernel's fastmath flags)."""
    return _disk_plane(depth, xs_col, ys_row, disks)


@njit(fastmath=_ROW_FASTMATH)
def _disk_seed_kernel(depth, xs_col, ys_row, disks, min_pixels):
    """The start of the ceiling-plane fit from the seed disks (:func:`_disk_plane`):
    (coef (3,), pixel spread, inverse normal matrix, ok). Not ok when the disks hold
    fewer than ``min_pixels`` valid depth pixels or their plane is more than 60
    degrees from facing the camera (a wall's normal is near perpendicular to the
    optical axis). The block fit that grows it (:func:`_fit_plane_blocks`) is a
    separate call: strict code linked into a fastmath kernel gave other bits."""
    coef, sigma, _, minv, n, ok = _disk_plane(depth, xs_col, ys_row, disks)
    a, b, c = coef[0], coef[1], coef[2]
    if not (ok and n >= min_pixels and c > 0.0 and 3.0 * c * c >= a * a + b * b):
        return coef, 0.0, minv, False
    return coef, max(sigma, 1e-6 * c + 1e-12), minv, True
