"""Labelling: 8-connected runs of one class joined into blobs, with their statistics (private).

Runs (``_runs``) of consecutive rows that overlap or touch diagonally and have
the same class are joined with a union-find whose root is always the smallest
run index, so the labels come out in raster order of each blob's first pixel,
as OpenCV's SAUF algorithm numbers them.

Statistics rows (one per blob) hold ``[area, sum_x, sum_y, x_min, y_min,
x_max, y_max, class]`` as int64.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ._runs import _mask_runs, _sparse_runs

#: Columns of a statistics row.
AREA, SUM_X, SUM_Y, X_MIN, Y_MIN, X_MAX, Y_MAX, CLASS = range(8)
N_STATS = 8


@njit(inline="always")
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(inner=True)
def _label_runs(row, x0, x1, cls, n):
    """Join 8-connected runs of equal class; statistics of each blob in raster order.

    Returns (stats (N, 8) int64, run_label (n,) int32).
    """
    parent = np.empty(n, np.int32)
    for i in range(n):
        parent[i] = i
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


@njit(inline="always")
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
