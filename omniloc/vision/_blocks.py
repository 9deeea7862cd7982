"""Per-block least-squares sums of a depth image for the ceiling-plane block fit (private; see ``_plane``).

Every pixel loop here is strict floating point, float32 within a block, and
branch-free so that it vectorises.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit, prefetch
from ._arrays import PREFETCH_ROWS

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
    block fit (``_plane._fit_plane_blocks``) then tells ceiling blocks from walls by their
    mean. ``depth`` (H, W) float32 C order; ``xs_col`` (W,) float32 and ``ys_row``
    (H,) float64 are the normalised coordinates of the columns and rows. Each block
    row's rows are first summed column by column (:func:`_column_sums_row`), then each
    block's columns (:func:`_column_block`), in float32 (at most 256 pixels per sum)
    and about the block's centre, so that rounding does not swamp the block's own
    spread: a plane fitted to one block of noise-free depth is then right to ~1e-6
    in slope (raw float32 sums are off by ~1e-4).

    Strict floating point (no fastmath): the sums are the same bits whether this
    kernel was compiled in this process or loaded from numba's cache (fastmath
    code may be reassociated differently by each compile).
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
                _column_block(dxs, cols, x0, 16, xcs[bx], yc, sums[by, bx])
            else:
                _column_block(dxs, cols, x0, n, xcs[bx], yc, sums[by, bx])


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
def _column_block(dxs, cols, x0, n, xc, yc, out):
    """The nine sums of one block from its ``n`` column sums ``cols`` (5, W) (those of
    :func:`_column_sums_row`) starting at column ``x0`` into ``out`` (9,) float64. The sums
    are taken about the block's middle (xc, yc), in float32 (at most 16 x 16 pixels per
    sum): the column sums hold y - yc, ``dxs`` the columns' x - xc. The sums about (0, 0)
    follow in float64: sum x m = sum dx m + xc sum m, etc."""
    col_m = cols[0]
    col_v = cols[1]
    col_ym = cols[2]
    col_yv = cols[3]
    col_yym = cols[4]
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
