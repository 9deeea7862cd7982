"""Private numba kernels of the vision pipeline.

Everything here takes contiguous, typed arrays and plain numbers; the public
functions in ``segmentation``, ``blobs``, ``measure`` and ``detect`` validate
their input and call these.

Blobs are found on *runs*: maximal horizontal stretches of pixels of one class
in one row, listed in raster order (row, then first column). Runs of
consecutive rows that overlap or touch diagonally and have the same class are
joined with a union-find whose root is always the smallest run index, so the
final labels come out in raster order of each blob's first pixel, as OpenCV's
SAUF algorithm numbers them.

Statistics rows (one per blob) hold ``[area, sum_x, sum_y, x_min, y_min,
x_max, y_max, class]`` as int64.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit, prefetch
from ._colour import FIXED_ONE, _classify, _classify_pixel, _classify_span, _segment_image  # noqa: F401 (the classifier)

#: Columns of a statistics row.
AREA, SUM_X, SUM_Y, X_MIN, Y_MIN, X_MAX, Y_MAX, CLASS = range(8)
N_STATS = 8

#: How far ahead [rows] the depth passes ask for the image (see omniloc._jit.prefetch).
PREFETCH_ROWS = 4


# --------------------------------------------------------------------------- pixels


# --------------------------------------------------------------------------- runs


@njit
def _grow(a, n, need):
    """A copy of ``a[:n]`` in a larger array that holds at least ``need`` items."""
    b = np.empty(max(2 * a.shape[0], need), a.dtype)
    b[:n] = a[:n]
    return b


@njit
def _mask_row_runs(flat, words, y, width, row, x0, x1, n):
    """Append the runs of row ``y`` of a flat mask; returns the new run count."""
    n8 = words.shape[0] * 8
    start = y * width
    end = start + width
    i = start
    while i < end:
        if (i & 7) == 0 and i + 8 <= end and i + 8 <= n8 and words[i >> 3] == 0:
            i += 8
            continue
        if flat[i] != 0:
            j = i + 1
            while j < end and flat[j] != 0:
                j += 1
            row[n] = y
            x0[n] = i - start
            x1[n] = j - 1 - start
            n += 1
            i = j
        else:
            i += 1
    return n


@njit
def _mask_runs(flat, words, height, width):
    """Runs of non-zero bytes of a row-major (height, width) mask.

    ``flat`` is the mask as uint8 (height * width,); ``words`` is a uint64 view
    of its first ``8 * len(words)`` bytes, used to skip eight empty pixels at a
    time. Returns (row, x0, x1, cls, n), all runs of class 1.
    """
    row = np.empty(1024, np.int32)
    x0 = np.empty(1024, np.int32)
    x1 = np.empty(1024, np.int32)
    n = 0
    for y in range(height):
        # grow between rows only: reallocating inside the scan loop slows it down many times
        need = n + width // 2 + 1
        if need > row.shape[0]:
            row = _grow(row, n, need)
            x0 = _grow(x0, n, need)
            x1 = _grow(x1, n, need)
        n = _mask_row_runs(flat, words, y, width, row, x0, x1, n)
    cls = np.ones(n, np.uint8)
    return row, x0, x1, cls, n


@njit
def _seed_tiles(rgb, rule, step, tile, state, queue):
    """Queue each tile that holds a coloured pixel of the sparse grid (every ``step``-th
    row and column); returns the queue length."""
    h = rgb.shape[0]
    w = rgb.shape[1]
    nty, ntx = state.shape
    qn = 0
    off = step // 2
    # first grid column / row inside each tile (no divisions in the pixel loops)
    first_x = np.empty(ntx, np.int64)
    for tx in range(ntx):
        first_x[tx] = off + max(0, (tx * tile - off + step - 1) // step) * step
    for ty in range(nty):
        ys = ty * tile
        ye = min(ys + tile, h)
        y0 = off + max(0, (ys - off + step - 1) // step) * step
        for tx in range(ntx):
            xe = min(tx * tile + tile, w)
            found = False
            for y in range(y0, ye, step):
                for x in range(first_x[tx], xe, step):
                    if _classify_pixel(rgb[y, x, 0], rgb[y, x, 1], rgb[y, x, 2], rule) != 0:
                        found = True
                        break
                if found:
                    break
            if found:
                state[ty, tx] = 1
                queue[qn] = ty * ntx + tx
                qn += 1
    return qn


@njit(inline="always")
def _coloured(rgb, y, x, rule):
    return _classify_pixel(rgb[y, x, 0], rgb[y, x, 1], rgb[y, x, 2], rule) != 0



@njit
def _row_coloured(rgb, y, x0, x1, rule):
    """True when any pixel of row y, columns x0..x1 (inclusive), is coloured."""
    for x in range(x0, x1 + 1):
        if _coloured(rgb, y, x, rule):
            return True
    return False


@njit
def _column_coloured(rgb, x, y0, y1, rule):
    """True when any pixel of column x, rows y0..y1 (inclusive), is coloured."""
    for y in range(y0, y1 + 1):
        if _coloured(rgb, y, x, rule):
            return True
    return False

@njit
def _close_tiles(rgb, rule, tile, state, queue, qn):
    """Grow the queued tiles to every tile a coloured blob reaches: a tile whose
    edge row or column holds a coloured pixel queues the neighbour across that
    edge (and across a corner for a coloured corner pixel). Only edge pixels
    are classified here. Returns the number of tiles."""
    h = rgb.shape[0]
    w = rgb.shape[1]
    nty, ntx = state.shape
    qi = 0
    while qi < qn:
        t = queue[qi]
        qi += 1
        ty = t // ntx
        tx = t - ty * ntx
        ys = ty * tile
        xs = tx * tile
        ye = min(ys + tile, h) - 1
        xe = min(xs + tile, w) - 1
        # which edges of the tile hold colour (image borders never need a neighbour)
        top = ty > 0 and _row_coloured(rgb, ys, xs, xe, rule)
        bottom = ty < nty - 1 and _row_coloured(rgb, ye, xs, xe, rule)
        left = tx > 0 and _column_coloured(rgb, xs, ys, ye, rule)
        right = tx < ntx - 1 and _column_coloured(rgb, xe, ys, ye, rule)
        for dy in range(-1, 2):
            ny = ty + dy
            if ny < 0 or ny >= nty:
                continue
            for dx in range(-1, 2):
                nx = tx + dx
                if (dy == 0 and dx == 0) or nx < 0 or nx >= ntx or state[ny, nx] != 0:
                    continue
                if dy == 0:
                    need = left if dx < 0 else right
                elif dx == 0:
                    need = top if dy < 0 else bottom
                else:
                    need = _coloured(rgb, ys if dy < 0 else ye, xs if dx < 0 else xe, rule)
                if need:
                    state[ny, nx] = 1
                    queue[qn] = ny * ntx + nx
                    qn += 1
    return qn


#: A uint64 word of eight equal class bytes is class * _BYTES_ONE.
_BYTES_ONE = np.uint64(0x0101010101010101)


@njit(inline="always")
def _span_runs(classes, words, y, xs, xe, row, x0, x1, cls, n):
    """Append the runs of the classes ``classes[xs:xe]`` of row y; returns the new run count.

    ``words`` is ``classes`` seen as uint64: eight pixels of the class of the
    current run are passed over at once (most of a span is ceiling or the inside
    of a ring), the others one by one.
    """
    cur = np.uint8(0)
    start = 0
    x = xs
    while x < xe:
        if x % 8 == 0 and x + 8 <= xe and words[x // 8] == np.uint64(cur) * _BYTES_ONE:
            x += 8
            continue
        c = classes[x]
        if c != cur:
            if cur != 0:
                row[n] = y
                x0[n] = start
                x1[n] = x - 1
                cls[n] = cur
                n += 1
            cur = c
            start = x
        x += 1
    if cur != 0:
        row[n] = y
        x0[n] = start
        x1[n] = xe - 1
        cls[n] = cur
        n += 1
    return n


@njit(inline="always")
def _prefetch_spans(flat, y, span_s, span_e, n_spans):
    """Start loading the bytes of columns [span_s[k], span_e[k]) of row y of ``flat`` (H, 3 W)."""
    for k in range(n_spans):
        for i in range(3 * span_s[k], 3 * span_e[k], 64):
            prefetch(flat, y, i)
        prefetch(flat, y, 3 * span_e[k] - 1)


@njit
def _encode_tiles(rgb, rule, tile, state):
    """Classify the pixels of the marked tiles and run-length encode them in raster
    order: (row, x0, x1, cls, n). Consecutive marked tiles of a tile row form one
    span, classified a row at a time (vectorised) before its runs are read off."""
    h = rgb.shape[0]
    w = rgb.shape[1]
    flat = rgb.reshape(h, 3 * w)
    nty, ntx = state.shape
    row = np.empty(1024, np.int32)
    x0 = np.empty(1024, np.int32)
    x1 = np.empty(1024, np.int32)
    cls = np.empty(1024, np.uint8)
    span_s = np.empty(ntx, np.int64)
    span_e = np.empty(ntx, np.int64)
    classes = np.empty((w + 7) // 8 * 8, np.uint8)
    words = classes.view(np.uint64)
    n = 0
    for ty in range(nty):
        n_spans = 0
        tx = 0
        while tx < ntx:
            if state[ty, tx] != 0:
                t0 = tx
                while tx < ntx and state[ty, tx] != 0:
                    tx += 1
                span_s[n_spans] = t0 * tile
                span_e[n_spans] = min(tx * tile, w)
                n_spans += 1
            else:
                tx += 1
        if n_spans == 0:
            continue
        y_end = min(ty * tile + tile, h)
        for y in range(ty * tile, min(ty * tile + PREFETCH_ROWS, y_end)):
            _prefetch_spans(flat, y, span_s, span_e, n_spans)
        for y in range(ty * tile, y_end):
            if y + PREFETCH_ROWS < y_end:  # the span rows are scattered lines: ask for them ahead
                _prefetch_spans(flat, y + PREFETCH_ROWS, span_s, span_e, n_spans)
            need = n + w + 1
            if need > row.shape[0]:
                row = _grow(row, n, need)
                x0 = _grow(x0, n, need)
                x1 = _grow(x1, n, need)
                cls = _grow(cls, n, need)
            for k in range(n_spans):
                _classify_span(flat, y, span_s[k], span_e[k], rule, classes)
                n = _span_runs(classes, words, y, span_s[k], span_e[k], row, x0, x1, cls, n)
    return row, x0, x1, cls, n


@njit
def _sparse_runs(rgb, rule, step, tile):
    """Runs of coloured pixels, classifying only the tiles that hold them.

    1. Classify the pixels of a sparse grid (every ``step``-th row and column);
       each tile of ``tile`` x ``tile`` pixels that holds a coloured sample is
       marked.
    2. Grow the marked set across tile edges that coloured pixels touch, so
       every blob that contains a grid sample (or touches a marked tile) lies
       entirely in marked tiles.
    3. Classify the marked tiles and run-length encode them in raster order.

    No full-size mask is made. Returns (row, x0, x1, cls, n, n_tiles).
    """
    nty = (rgb.shape[0] + tile - 1) // tile
    ntx = (rgb.shape[1] + tile - 1) // tile
    state = np.zeros((nty, ntx), np.uint8)
    queue = np.empty(nty * ntx, np.int32)
    qn = _seed_tiles(rgb, rule, step, tile, state, queue)
    qn = _close_tiles(rgb, rule, tile, state, queue, qn)
    row, x0, x1, cls, n = _encode_tiles(rgb, rule, tile, state)
    return row, x0, x1, cls, n, qn


# --------------------------------------------------------------------------- labelling


@njit(inline="always")
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit
def _label_runs(row, x0, x1, cls, n):
    """Join 8-connected runs of equal class; statistics of each blob in raster order.

    Returns (stats (N, 8) int64, run_label (n,) int32).
    """
    parent = np.arange(n, dtype=np.int32)
    prev_start = 0
    prev_end = 0
    i = 0
    while i < n:
        y = row[i]
        j = i
        while j < n and row[j] == y:
            j += 1
        if prev_end > prev_start and row[prev_start] == y - 1:
            p = prev_start
            for q in range(i, j):
                while p < prev_end and x1[p] + 1 < x0[q]:
                    p += 1
                k = p
                while k < prev_end and x0[k] <= x1[q] + 1:
                    if cls[k] == cls[q]:
                        ra = _find(parent, k)
                        rb = _find(parent, q)
                        if ra < rb:
                            parent[rb] = ra
                        elif rb < ra:
                            parent[ra] = rb
                    k += 1
        prev_start = i
        prev_end = j
        i = j

    label = np.empty(n, np.int32)
    n_labels = 0
    for i in range(n):
        r = _find(parent, i)
        if r == i:
            label[i] = n_labels
            n_labels += 1
        else:
            label[i] = label[r]
    stats = np.empty((n_labels, N_STATS), np.int64)
    for k in range(n_labels):
        stats[k, AREA] = 0
        stats[k, SUM_X] = 0
        stats[k, SUM_Y] = 0
        stats[k, X_MIN] = 1 << 62
        stats[k, Y_MIN] = 1 << 62
        stats[k, X_MAX] = -1
        stats[k, Y_MAX] = -1
    for i in range(n):
        k = label[i]
        a = np.int64(x0[i])
        b = np.int64(x1[i])
        length = b - a + 1
        stats[k, AREA] += length
        stats[k, SUM_X] += (a + b) * length // 2
        stats[k, SUM_Y] += np.int64(row[i]) * length
        if a < stats[k, X_MIN]:
            stats[k, X_MIN] = a
        if b > stats[k, X_MAX]:
            stats[k, X_MAX] = b
        if row[i] < stats[k, Y_MIN]:
            stats[k, Y_MIN] = row[i]
        if row[i] > stats[k, Y_MAX]:
            stats[k, Y_MAX] = row[i]
        stats[k, CLASS] = cls[i]
    return stats, label


@njit
def _detect_blobs(rgb, rule, step, tile):
    """Fused segmentation, run-length encoding and labelling: (stats, n_tiles)."""
    row, x0, x1, cls, n, n_tiles = _sparse_runs(rgb, rule, step, tile)
    stats, _ = _label_runs(row, x0, x1, cls, n)
    return stats, n_tiles


@njit
def _mask_blobs(flat, words, height, width):
    """Statistics of the 8-connected blobs of a mask, in raster order."""
    row, x0, x1, cls, n = _mask_runs(flat, words, height, width)
    stats, _ = _label_runs(row, x0, x1, cls, n)
    return stats


# --------------------------------------------------------------------------- ceiling plane
#
# A plane n . P = d seen by a pinhole camera has an inverse depth that is affine
# in the normalised image coordinates (xn, yn) = K^-1 (u, v, 1):
#     1 / z = a * xn + b * yn + c,   (a, b, c) = n / d.
# Stereo depth noise grows with z**2, so its inverse-depth noise is uniform:
# ordinary least squares on 1 / z is the right estimator.


@njit
def _solve3(m, r):
    """Solve the symmetric 3 x 3 system m x = r; (x, ok)."""
    a00, a01, a02 = m[0, 0], m[0, 1], m[0, 2]
    a11, a12, a22 = m[1, 1], m[1, 2], m[2, 2]
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    x = np.zeros(3)
    scale = abs(a00 * a11 * a22) + 1e-300
    if not abs(det) > 1e-12 * scale:
        return x, False
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    x[0] = (c00 * r[0] + c01 * r[1] + c02 * r[2]) / det
    x[1] = (c01 * r[0] + c11 * r[1] + c12 * r[2]) / det
    x[2] = (c02 * r[0] + c12 * r[1] + c22 * r[2]) / det
    return x, True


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


@njit
def _normal_solve(s_xx, s_xy, s_x, s_yy, s_y, s_1, r_x, r_y, r_1):
    """Solve the 3 x 3 normal equations of iz = a xn + b yn + c from their sums."""
    m = np.empty((3, 3))
    m[0, 0], m[0, 1], m[0, 2] = s_xx, s_xy, s_x
    m[1, 0], m[1, 1], m[1, 2] = s_xy, s_yy, s_y
    m[2, 0], m[2, 1], m[2, 2] = s_x, s_y, s_1
    rhs = np.empty(3)
    rhs[0], rhs[1], rhs[2] = r_x, r_y, r_1
    return _solve3(m, rhs)


# Reassociation lets LLVM vectorise the sums of the plane fits; NaN and inf
# stay honoured (no "nnan" / "ninf"), so invalid depth is still recognised.
_ROW_FASTMATH = {"reassoc", "contract", "arcp", "nsz", "afn"}


@njit
def _median_inplace(e, n):
    """Median of ``e[:n]`` by quickselect, reordering ``e[:n]``."""
    if n == 0:
        return np.nan
    lo_k = (n - 1) // 2
    hi_k = n // 2
    lo_v = _select(e, n, lo_k)
    if hi_k == lo_k:
        return lo_v
    # after selecting lo_k, the smallest of e[lo_k + 1:n] is the next order statistic
    m = e[lo_k + 1]
    for i in range(lo_k + 2, n):
        if e[i] < m:
            m = e[i]
    return 0.5 * (lo_v + m)


@njit
def _select(e, n, kth):
    """The ``kth`` smallest of ``e[:n]`` (Hoare quickselect, middle pivot), partitioning e around it."""
    lo = 0
    hi = n - 1
    while lo < hi:
        pivot = e[(lo + hi) // 2]
        i = lo
        j = hi
        while i <= j:
            while e[i] < pivot:
                i += 1
            while e[j] > pivot:
                j -= 1
            if i <= j:
                e[i], e[j] = e[j], e[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            break
    return e[kth]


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
        return np.zeros(3), 0.0, False
    start = np.zeros(3)
    start[2] = _select(iz.copy(), n, min(n - 1, int(start_quantile * n)))
    return _tukey_plane(xn, yn, iz, start, start_scale * start[2], min_iterations, max_iterations)


@njit(fastmath=_ROW_FASTMATH)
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
        coef[:] = sol
        a, b, c = coef[0], coef[1], coef[2]
        k = 0
        for i in range(n):
            res = abs(iz[i] - (a * xn[i] + b * yn[i] + c))
            if res < cut:
                e[k] = res
                k += 1
        if k < 3:
            return coef, scale, False
        new_scale = max(1.4826 * _median_inplace(e, k), floor)
        # converged: the plane no longer moves and the scale no longer shrinks
        converged = it >= min_iterations - 1 and change < 1e-3 * new_scale and new_scale > 0.9 * scale
        scale = new_scale
        if converged:
            break
    return coef, scale, ok


@njit(inline="always", fastmath=_ROW_FASTMATH)
def _disk_plane(depth, xs_col, ys_row, disks):
    """Least-squares plane iz = a xn + b yn + c over the valid depth pixels within the
    disks ``disks`` (N, 3), rows (u, v, radius) [pixels]: surfaces known to lie on
    the ceiling (the beacons), so nothing needs to be rejected. A pixel in two
    disks counts twice (beacons do not overlap).

    Returns (coef (3,), sigma, se, minv (3, 3), n, ok): ``sigma`` is the RMS
    inverse-depth residual of the pixels, ``se`` the largest standard error
    of the fitted plane at the four image corners [1/m], ``minv`` the inverse
    of the fit's normal matrix (its covariance is sigma**2 * minv), ``n`` the
    pixels used.
    """
    h, w = depth.shape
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
            for x in range(x0, x1 + 1):
                z = np.float64(depth[y, x])
                ok = (z > 0.0) & (z < np.inf)
                m = 1.0 if ok else 0.0  # branch-free, so the loop vectorises
                v = 1.0 / z if ok else 0.0
                xv = xs_col[x]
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
    coef = np.zeros(3)
    if n < 3:
        return coef, 0.0, 0.0, np.zeros((3, 3)), n, False
    coef, ok = _normal_solve(s_xx, s_xy, s_x, s_yy, s_y, s_1, r_x, r_y, r_1)
    if not ok:
        return coef, 0.0, 0.0, np.zeros((3, 3)), n, False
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


@njit
def _inverse_normal(s_xx, s_xy, s_x, s_yy, s_y, s_1):
    """Inverse of the normal matrix [[s_xx, s_xy, s_x], [s_xy, s_yy, s_y], [s_x, s_y, s_1]]; (inv, ok)."""
    inv = np.zeros((3, 3))
    c00 = s_yy * s_1 - s_y * s_y
    c01 = s_x * s_y - s_xy * s_1
    c02 = s_xy * s_y - s_x * s_yy
    det = s_xx * c00 + s_xy * c01 + s_x * c02
    if not abs(det) > 1e-12 * (abs(s_xx * s_yy * s_1) + 1e-300):
        return inv, False
    c11 = s_xx * s_1 - s_x * s_x
    c12 = s_xy * s_x - s_xx * s_y
    c22 = s_xx * s_yy - s_xy * s_xy
    inv[0, 0], inv[0, 1], inv[0, 2] = c00 / det, c01 / det, c02 / det
    inv[1, 0], inv[1, 1], inv[1, 2] = c01 / det, c11 / det, c12 / det
    inv[2, 0], inv[2, 1], inv[2, 2] = c02 / det, c12 / det, c22 / det
    return inv, True


@njit(inline="always")
def _quadratic(m, x, y):
    """p^T m p for p = (x, y, 1) and a symmetric 3 x 3 ``m``."""
    return (m[0, 0] * x * x + m[1, 1] * y * y + m[2, 2]
            + 2.0 * (m[0, 1] * x * y + m[0, 2] * x + m[1, 2] * y))


# Block statistics: per block [n, sx, sy, sxx, sxy, syy, sv, sxv, syv].
BLOCK_STATS = 9


@njit(inline="always")
def _pixel_weight(z):
    """(1, 1 / z) for a valid float32 depth ``z`` (0 < z < inf), else (0, 0);
    branch-free, so the pixel loops vectorise.

    ``1 / z > 0`` holds exactly for 0 < z <= inf (z = -0 gives -inf, NaN compares
    false); z = inf gives 0 and z = +0 gives inf, which the second test drops.
    """
    one = np.float32(1.0)
    zero = np.float32(0.0)
    v = one / z
    ok = (v > zero) & (v < np.float32(np.inf))
    return (one if ok else zero), (v if ok else zero)


@njit
def _block_sums_rows(depth, xs_col, ys_row, row_step, block, sums, by0, by1):
    """Per ``block`` x ``block`` block of block rows by0 .. by1 - 1, the nine least-squares
    sums of iz = a xn + b yn + c over the valid pixels (0 < depth < inf) of every
    ``row_step``-th row, into ``sums[by0:by1]`` ((n_block_rows, n_block_cols, 9) float64;
    the other rows are left as they are).

    No plane is needed, so this pass can run before (or beside) the blob pass; the
    block fit (:func:`_fit_plane_blocks`) then tells ceiling blocks from walls by their
    mean. ``depth`` (H, W) float32 C order; ``xs_col`` (W,) float32 and ``ys_row``
    (H,) float64 are the normalised coordinates of the columns and rows. Each block
    row's rows are first summed column by column (:func:`_column_sums_row`), then each
    block's columns (:func:`_column_block`), in float32 (at most 256 pixels per sum)
    and about the block's centre, so that rounding does not swamp the block's own
    spread: a plane fitted to one block of noise-free depth is then right to ~1e-6
    in slope (with raw float32 sums it was off by ~1e-4).

    Strict floating point (no fastmath), so every kernel that calls it gets the
    same bits whether it was compiled in this process or loaded from numba's cache
    (with fastmath, the parallel detector pass summed differently when freshly
    compiled than when loaded: the Dask test on an empty cache caught it). The
    strict sums over each block's 16 columns cost about 0.04 ms a frame.
    """
    h, w = depth.shape
    cols = np.empty((5, w), np.float32)
    # each block column's middle x, and each column's x about it
    xcs = np.empty(sums.shape[1], np.float32)
    for bx in range(sums.shape[1]):
        xcs[bx] = xs_col[min(bx * block + block // 2, w - 1)]
    dxs = np.empty(w, np.float32)
    for x in range(w):
        dxs[x] = xs_col[x] - xcs[x // block]
    for by in range(by0, by1):
        yc = ys_row[min(by * block + block // 2, h - 1)]  # the block row's centre
        _column_sums_row(depth, xs_col, ys_row, row_step, block, by, yc, cols)
        for bx in range(sums.shape[1]):
            x0 = bx * block
            n = min(block, w - x0)
            if block == 16 and n == 16:  # a literal trip count: LLVM unrolls the 16 columns
                _column_block(dxs, cols[0], cols[1], cols[2], cols[3], cols[4], x0, 16, xcs[bx], yc, sums[by, bx])
            else:
                _column_block(dxs, cols[0], cols[1], cols[2], cols[3], cols[4], x0, n, xcs[bx], yc, sums[by, bx])


@njit(inline="always")
def _column_sums_row(depth, xs_col, ys_row, row_step, block, by, yc, cols):
    """The column sums of block row ``by`` into ``cols`` (5, W) float32: valid pixels m,
    inverse depths v, and y m, y v, y^2 m with y the normalised row coordinate minus
    ``yc`` (contiguous, vectorised loops without reductions)."""
    h, w = depth.shape
    one = np.float32(1.0)
    zero = np.float32(0.0)
    col_m = cols[0]
    col_v = cols[1]
    col_ym = cols[2]
    col_yv = cols[3]
    col_yym = cols[4]
    col_m[:] = zero
    col_v[:] = zero
    col_ym[:] = zero
    col_yv[:] = zero
    col_yym[:] = zero
    y_end = min(by * block + block, h)
    y = by * block + (row_step // 2 - by * block) % row_step
    # four rows per pass over the column sums (a quarter of the loads and stores
    # of them); rows past the block's end repeat its last row at weight 0
    while y < y_end:
        last = y + (y_end - 1 - y) // row_step * row_step
        y2 = min(y + row_step, last)
        y3 = min(y + 2 * row_step, last)
        y4 = min(y + 3 * row_step, last)
        w2 = one if y + row_step <= last else zero
        w3 = one if y + 2 * row_step <= last else zero
        w4 = one if y + 3 * row_step <= last else zero
        f1 = np.float32(ys_row[y] - yc)
        f2 = np.float32(ys_row[y2] - yc)
        f3 = np.float32(ys_row[y3] - yc)
        f4 = np.float32(ys_row[y4] - yc)
        # start loading the rows PREFETCH_ROWS ahead (one request per 64-byte line)
        for yp in (y, y2, y3, y4):
            ya = min(yp + PREFETCH_ROWS * row_step, h - 1)
            for xp in range(0, w, 16):
                prefetch(depth, ya, xp)
        for x in range(np.uint64(w)):
            m1, v1 = _pixel_weight(depth[y, x])
            m2, v2 = _pixel_weight(depth[y2, x])
            m3, v3 = _pixel_weight(depth[y3, x])
            m4, v4 = _pixel_weight(depth[y4, x])
            m2 *= w2
            v2 *= w2
            m3 *= w3
            v3 *= w3
            m4 *= w4
            v4 *= w4
            col_m[x] += (m1 + m2) + (m3 + m4)
            col_v[x] += (v1 + v2) + (v3 + v4)
            col_ym[x] += (f1 * m1 + f2 * m2) + (f3 * m3 + f4 * m4)
            col_yv[x] += (f1 * v1 + f2 * v2) + (f3 * v3 + f4 * v4)
            col_yym[x] += (f1 * f1 * m1 + f2 * f2 * m2) + (f3 * f3 * m3 + f4 * f4 * m4)
        y += 4 * row_step


@njit(inline="always")
def _column_block(dxs, col_m, col_v, col_ym, col_yv, col_yym, x0, n, xc, yc, out):
    """The nine sums of one block from its ``n`` column sums starting at column ``x0``
    into ``out`` (9,) float64. The sums are taken about the block's middle (xc, yc),
    in float32 (at most 16 x 16 pixels per sum): the column sums hold y - yc, ``dxs``
    the columns' x - xc. The sums about (0, 0) follow in float64:
    sum x m = sum dx m + xc sum m, etc."""
    t0 = t1 = t2 = t3 = t4 = t5 = t6 = t7 = t8 = np.float32(0.0)
    for j in range(n):
        x = x0 + j
        dx = dxs[x]
        m = col_m[x]
        v = col_v[x]
        ym = col_ym[x]
        t0 += m
        t1 += dx * m
        t2 += ym
        t3 += dx * dx * m
        t4 += dx * ym
        t5 += col_yym[x]
        t6 += v
        t7 += dx * v
        t8 += col_yv[x]
    a = np.float64(xc)
    n_, sx, sy, sv = np.float64(t0), np.float64(t1), np.float64(t2), np.float64(t6)
    out[0] = n_
    out[1] = sx + a * n_
    out[2] = sy + yc * n_
    out[3] = np.float64(t3) + a * (2.0 * sx + a * n_)
    out[4] = np.float64(t4) + a * sy + yc * sx + a * yc * n_
    out[5] = np.float64(t5) + yc * (2.0 * sy + yc * n_)
    out[6] = sv
    out[7] = np.float64(t7) + a * sv
    out[8] = np.float64(t8) + yc * sv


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
    nb = sums.shape[0] * sums.shape[1]
    flat = sums.reshape(nb, BLOCK_STATS)
    coef = coef.copy()
    minv = minv.copy()
    # each block's pixel count, mean position and mean inverse depth, once (the
    # iterations below are then plain loops over arrays); no pixels: never taken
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
    qs = np.empty(n_live)
    taken = np.zeros(n_live, np.bool_)
    used = 0
    ok = False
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
        t = np.zeros(BLOCK_STATS)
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
                i = live[j]
                for m in range(BLOCK_STATS):
                    t[m] += flat[i, m]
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
        coef[:] = sol
        if grow:
            minv, _ = _inverse_normal(t[3], t[4], t[1], t[5], t[2], t[0])
        used = int(t[0])
    return coef, used, ok


@njit(fastmath=_ROW_FASTMATH)
def _disk_plane_kernel(depth, xs_col, ys_row, disks):
    """:func:`_disk_plane` on its own (inlined there, so it takes this kernel's fastmath flags)."""
    return _disk_plane(depth, xs_col, ys_row, disks)


@njit(inline="always", fastmath=_ROW_FASTMATH)
def _disk_seed(depth, xs_col, ys_row, disks, min_pixels):
    """The start of the ceiling-plane fit from the seed disks (:func:`_disk_plane`):
    (coef (3,), pixel spread, inverse normal matrix, ok). Not ok when the disks hold
    fewer than ``min_pixels`` valid depth pixels or their plane is more than 60
    degrees from facing the camera (a wall's normal is near perpendicular to the
    optical axis)."""
    coef, sigma, _, minv, n, ok = _disk_plane(depth, xs_col, ys_row, disks)
    a, b, c = coef[0], coef[1], coef[2]
    if not (ok and n >= min_pixels and c > 0.0 and 3.0 * c * c >= a * a + b * b):
        return coef, 0.0, minv, False
    return coef, max(sigma, 1e-6 * c + 1e-12), minv, True


@njit(fastmath=_ROW_FASTMATH)
def _disk_seed_kernel(depth, xs_col, ys_row, disks, min_pixels):
    """:func:`_disk_seed` on its own. The block fit that grows it (:func:`_fit_plane_blocks`)
    is a separate call: strict code linked into a fastmath kernel gave other bits."""
    return _disk_seed(depth, xs_col, ys_row, disks, min_pixels)


# --------------------------------------------------------------------------- sub-pixel centre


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


@njit(inline="always")
def _row_interval(u0, t2, dy2, w):
    """Columns x in [0, w) with (x - u0)**2 <= t2 - dy2, as (first, last); last < first when none."""
    q2 = t2 - dy2
    if q2 < 0.0:
        return 0, -1
    q = math.sqrt(q2)
    return max(0, int(math.ceil(u0 - q))), min(w - 1, int(math.floor(u0 + q)))


@njit
def _refine_centres(rgb, n, u_c, v_c, radii, u_out, v_out):
    """:func:`_refine_centre` of each of the ``n`` beacons (centroids ``u_c``, ``v_c``, disk
    radii ``radii`` (n, R) largest first) into ``u_out``, ``v_out`` [pixels]."""
    for i in range(n):
        u_out[i], v_out[i], _ = _refine_centre(rgb, u_c[i], v_c[i], radii[i, 0], radii[i, 1])


@njit
def _refine_centre(rgb, u0, v0, r_out, r_next):
    """Coverage-weighted centre of a beacon's outer disk [pixels]; (u, v, ok).

    A pixel on the outer edge mixes the outer ring's colour with the neutral
    ceiling, and the chroma (max - min) of such a mix is linear in the fraction
    of the pixel the disk covers. So each pixel within 1.5 px of the edge
    circle (radius ``r_out`` around the blob centroid ``(u0, v0)``) weighs
    (chroma - ceiling chroma) / (ring chroma - ceiling chroma), clipped to
    [0, 1]; the ring chroma is a plane fitted over the ring's interior (so an
    illumination gradient does not bias it) and the ceiling chroma the mean
    just outside. Pixels well inside weigh 1 and are counted row by row in
    closed form. The weighted centroid is the centre of the disk's area, free
    of the pixel-grid quantisation of a thresholded blob.

    The plane's sums of positions are closed forms per row segment and its
    sums of chroma exact integers, so only the edge band costs float work per pixel.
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
    # ring chroma as a plane c0 + c1 dx + c2 dy over the ring interior, and the
    # ceiling's mean chroma in the band just outside the edge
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
        return u0, v0, False
    bgf = bg / n_bg
    plane, ok = _normal_solve(s_xx, s_xy, s_x, s_yy, s_y, s_1, r_x, r_y, r_1)
    if not ok:
        plane[0] = 0.0
        plane[1] = 0.0
        plane[2] = r_1 / s_1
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
