"""The detector's two compiled passes over a frame, two tasks each (private; see ``detect``).

First pass (:func:`_frame_parallel`): blobs and beacons from the colour image,
block sums from the depth image. Second pass (:func:`_measure_parallel`): the
beacons' sub-pixel centres from the colour image, the ceiling plane from the
depth image (started from the beacons' disks, grown over the block sums).

In each pass the two tasks read different images and share nothing, so they go
to two numba threads: the colour tasks are branchy integer work on the RGB
bytes, the depth tasks vectorised float work, so they also use different parts
of a core. On the calling thread alone the same kernels run under
``numba.set_num_threads(1)`` (see ``detect``): one compiled copy of the fastmath
depth code, so both ways give the same bits. (A second, serial kernel inlining
the same code summed differently in the last bits.)

A numba thread that has slept (TBB puts idle workers to sleep within a few
milliseconds) takes 0.1-0.2 ms to wake on this 2-core VM; the calling thread
then does both tasks itself, so the pair costs what the serial pass costs. The
second pass follows the first at once, while the worker is still awake.

A numba thread cannot hand back arrays of a size it finds out, so the beacons
go into buffers of :data:`MAX_BEACONS` rows; the caller finds out from the count
when a frame held more and then runs the blob pass again on its own thread.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .._jit import njit
from ._kernels import _ROW_FASTMATH, _block_sums, _detect_blobs, _refine_centre, _seeded_fit
from .grouping import _group

#: Rows of the beacon buffers of the parallel pass (a frame with more beacons takes the slow path).
MAX_BEACONS = 128


@njit
def _beacon_task(rgb, min_chroma, sat_q, hue_q, step, tile, allowed, min_px, tol_rel, tol_px, ratio_lo, ratio_hi,
                 fill_lo, fill_hi, border, members, n_members, u, v, radii, n_pixels, classes, count):
    """Blobs (``_kernels._detect_blobs``) and beacons (``grouping._group``) of ``rgb`` into the
    buffers (rows up to their length; ``count[0]``: how many beacons there were)."""
    stats, _ = _detect_blobs(rgb, min_chroma, sat_q, hue_q, step, tile)
    n, m_, nm_, u_, v_, r_, np_, c_ = _group(stats, rgb.shape[0], rgb.shape[1], allowed, min_px, tol_rel, tol_px,
                                             ratio_lo, ratio_hi, fill_lo, fill_hi, border)
    count[0] = n
    k = min(n, u.shape[0])
    members[:k] = m_[:k]
    n_members[:k] = nm_[:k]
    u[:k] = u_[:k]
    v[:k] = v_[:k]
    radii[:k] = r_[:k]
    n_pixels[:k] = np_[:k]
    classes[:k] = c_[:k]


@njit(parallel=True, fastmath=_ROW_FASTMATH)  # the flags of the inlined _block_sums
def _frame_parallel(rgb, min_chroma, sat_q, hue_q, step, tile, allowed, min_px, tol_rel, tol_px, ratio_lo, ratio_hi,
                    fill_lo, fill_hi, border, members, n_members, u, v, radii, n_pixels, classes, count,
                    depth, xs_col32, ys_row, row_step, block, sums):
    """:func:`_beacon_task` and, when ``depth`` is not empty, ``_kernels._block_sums`` into ``sums``, on two threads."""
    for task in prange(2):
        if task == 0:
            _beacon_task(rgb, min_chroma, sat_q, hue_q, step, tile, allowed, min_px, tol_rel, tol_px, ratio_lo,
                         ratio_hi, fill_lo, fill_hi, border, members, n_members, u, v, radii, n_pixels, classes, count)
        elif depth.shape[0] > 0:
            _block_sums(depth, xs_col32, ys_row, row_step, block, sums)


@njit(parallel=True, fastmath=_ROW_FASTMATH)  # the flags of the inlined _seeded_fit
def _measure_parallel(rgb, n, u_c, v_c, radii, refine, u_out, v_out,
                      depth, xs_col, ys_row, min_seed_pixels, sums, iterations, trust, fit):
    """The second pass, two tasks: the sub-pixel centres of the ``n`` beacons
    (``_kernels._refine_centre`` when ``refine``, else the blob centroids) into
    ``u_out``, ``v_out``; and, when ``depth`` is not empty, the ceiling plane grown
    from the beacons' disks over the block sums (``_kernels._seeded_fit``) into ``fit``
    (6,) = (a, b, c, pixel spread, pixels used, ok)."""
    for task in prange(2):
        if task == 0:
            for i in range(n):
                u_out[i], v_out[i] = u_c[i], v_c[i]
                if refine:
                    u_out[i], v_out[i], _ = _refine_centre(rgb, u_c[i], v_c[i], radii[i, 0], radii[i, 1])
        elif depth.shape[0] > 0:
            seeds = np.empty((n, 3))
            for i in range(n):
                seeds[i, 0], seeds[i, 1], seeds[i, 2] = u_c[i], v_c[i], radii[i, 0]
            coef, scale, used, ok = _seeded_fit(depth, xs_col, ys_row, seeds, min_seed_pixels, sums,
                                                iterations, trust)
            fit[0], fit[1], fit[2], fit[3] = coef[0], coef[1], coef[2], scale
            fit[4] = used
            fit[5] = 1.0 if ok else 0.0
