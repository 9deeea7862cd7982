"""Sparse colour runs: the run-length encoding of the coloured pixels, classifying only the
tiles that hold them (private; the labelling of the runs is ``_labels``).

A *run* is a maximal horizontal stretch of pixels of one class in one row;
runs are listed in raster order (row, then first column), as arrays
(row, x0, x1, cls), all int32 (so that one ``_grow`` serves them all), and their
count n. The images are C-contiguous (H, W, 3)
uint8, the masks flat uint8 (see ``_arrays``).
"""

from __future__ import annotations

import numpy as np

from .._jit import njit, prefetch
from ._arrays import PREFETCH_ROWS
from ._colour import _classify_pixel, _classify_span


@njit(inner=True)
def _grow(a, n, need):
    """A copy of ``a[:n]`` in a larger array that holds at least ``need`` items."""
    b = np.empty(max(2 * a.shape[0], need), a.dtype)
    for i in range(n):  # a loop, not b[:n] = a[:n]: no slice-assignment checks to compile
        b[i] = a[i]
    return b


@njit(inner=True)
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


@njit(inner=True)
def _mask_runs(flat, words, height, width):
    """Runs of non-zero bytes of a row-major (height, width) mask.

    ``flat`` is the mask as uint8 (height * width,); ``words`` is a uint64 view
    of its first ``8 * len(words)`` bytes, used to skip eight empty pixels at a
    time. Returns (row, x0, x1, cls, n), all runs of class 1.
    """
    row = np.empty(1024, np.int32)
    x0 = np.empty(1024, np.int32)
    x1 = np.empty(1024, np.int32)
    n = np.int64(0)  # int64 from the start (see ``_arrays``): _grow is compiled once
    for y in range(height):
        # grow between rows only: reallocating inside the scan loop slows it down many times
        need = n + width // 2 + 1
        if need > row.shape[0]:
            row = _grow(row, n, need)
            x0 = _grow(x0, n, need)
            x1 = _grow(x1, n, need)
        n = _mask_row_runs(flat, words, y, width, row, x0, x1, n)
    cls = np.empty(n, np.int32)
    for i in range(n):
        cls[i] = 1
    return row, x0, x1, cls, n


@njit(inner=True)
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


@njit(inner=True)
def _line_coloured(rgb, y, x, dy, dx, n, rule):
    """True when any of the ``n`` pixels (y + k dy, x + k dx), k = 0 .. n - 1, is coloured:
    a row (dy = 0, dx = 1), a column (1, 0) or one pixel (n = 1). One kernel for every
    edge of a tile, so the classifier is compiled into it once."""
    for k in range(n):
        yy = y + k * dy
        xx = x + k * dx
        if _classify_pixel(rgb[yy, xx, 0], rgb[yy, xx, 1], rgb[yy, xx, 2], rule) != 0:
            return True
    return False


@njit(inner=True)
def _close_tiles(rgb, rule, tile, state, queue, qn):
    """Grow the queued tiles to every tile a coloured blob reaches: a tile whose
    edge row or column holds a coloured pixel queues the neighbour across that
    edge (and across a corner for a coloured corner pixel). Only edge pixels
    are classified here. Returns the number of tiles."""
    h = rgb.shape[0]
    w = rgb.shape[1]
    nty, ntx = state.shape
    zero = np.int64(0)  # steps and counts typed int64, not as literals: _line_coloured is compiled once
    one = np.int64(1)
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
        top = ty > 0 and _line_coloured(rgb, ys, xs, zero, one, xe - xs + 1, rule)
        bottom = ty < nty - 1 and _line_coloured(rgb, ye, xs, zero, one, xe - xs + 1, rule)
        left = tx > 0 and _line_coloured(rgb, ys, xs, one, zero, ye - ys + 1, rule)
        right = tx < ntx - 1 and _line_coloured(rgb, ys, xe, one, zero, ye - ys + 1, rule)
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
                    need = _line_coloured(rgb, ys if dy < 0 else ye, xs if dx < 0 else xe, zero, zero, one, rule)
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
                n = _add_run(row, x0, x1, cls, n, y, start, x - 1, cur)
            cur = c
            start = x
        x += 1
    if cur != 0:
        n = _add_run(row, x0, x1, cls, n, y, start, xe - 1, cur)
    return n


@njit(inline="always")
def _add_run(row, x0, x1, cls, n, y, start, stop, c):
    """Write run ``n`` (row y, columns start..stop inclusive, class c); returns n + 1."""
    row[n] = y
    x0[n] = start
    x1[n] = stop
    cls[n] = c
    return n + 1


@njit(inline="always")
def _prefetch_spans(flat, y, span_s, span_e, n_spans):
    """Start loading the bytes of columns [span_s[k], span_e[k]) of row y of ``flat`` (H, 3 W)."""
    for k in range(n_spans):
        for i in range(3 * span_s[k], 3 * span_e[k], 64):
            prefetch(flat, y, i)
        prefetch(flat, y, 3 * span_e[k] - 1)


@njit(inner=True)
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
    cls = np.empty(1024, np.int32)
    span_s = np.empty(ntx, np.int64)
    span_e = np.empty(ntx, np.int64)
    classes = np.empty((w + 7) // 8 * 8, np.uint8)
    words = classes.view(np.uint64)
    n = np.int64(0)  # int64 from the start (see ``_arrays``): _grow is compiled once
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


@njit(inline="always")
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
    state = np.empty((nty, ntx), np.uint8)
    for ty in range(nty):
        for tx in range(ntx):
            state[ty, tx] = 0
    queue = np.empty(nty * ntx, np.int32)
    qn = _seed_tiles(rgb, rule, step, tile, state, queue)
    qn = _close_tiles(rgb, rule, tile, state, queue, qn)
    row, x0, x1, cls, n = _encode_tiles(rgb, rule, tile, state)
    return row, x0, x1, cls, n, qn
