"""The detector's compiled passes over a frame, two tasks side by side in each (private; see ``detect``).

First pass (:func:`_frame_parallel`): blobs and beacons from the colour image,
block sums from the depth image. Second pass (:func:`_measure_parallel`), after
the start plane from the beacons' disks: their sub-pixel centres beside the
block fit grown from that start.

The two tasks of a pass read different data and share nothing, so they go to
numba's threads: in the first pass the blob pass (branchy integer work on the
RGB bytes) and the depth pass (vectorised float work on the depth image), cut
into :data:`DEPTH_TASKS` pieces, also use different parts of a core. On the
calling thread alone the twins :func:`_frame_serial` and :func:`_measure_serial`
run the same tasks one after the other: the same strict code, so the same bits
(and no parallel launch, which numba's workqueue layer, where there is neither
TBB nor OpenMP, cannot take from two threads at once).

Everything these kernels call is strict floating point: fastmath code inside a
parallel kernel (and strict code linked into a fastmath one) gave other bits
when freshly compiled than when loaded from numba's cache, and a run must not
depend on that. The fastmath start plane (``_kernels._disk_seed_kernel``) is a
kernel of its own between the two passes.

A numba thread that has slept (TBB puts idle workers to sleep within a few
milliseconds) takes 0.1-0.2 ms to wake on this 2-core VM; the calling thread
meanwhile takes the tasks nobody has started, so a pass never costs much more
than on one thread.

A numba thread cannot hand back arrays of a size it finds out, so the beacons
go into buffers of :data:`MAX_BEACONS` rows; the caller finds out from the count
when a frame held more and then runs the blob pass again on its own thread.
"""

from __future__ import annotations

from numba import prange

from .._jit import njit
from ._enclosure import _drop_enclosed
from ._kernels import _block_sums_rows, _detect_blobs, _fit_plane_blocks, _refine_centre
from .grouping import _group

#: Rows of the beacon buffers of the parallel pass (a frame with more beacons takes the slow path).
MAX_BEACONS = 128


@njit
def _store_beacons(found, members, n_members, u, v, radii, n_pixels, classes, count):
    """``grouping._group``'s result ``found`` into the buffers (rows up to their length;
    ``count[0]``: how many beacons there were)."""
    n, m_, nm_, u_, v_, r_, np_, c_ = found
    count[0] = n
    k = min(n, u.shape[0])
    members[:k] = m_[:k]
    n_members[:k] = nm_[:k]
    u[:k] = u_[:k]
    v[:k] = v_[:k]
    radii[:k] = r_[:k]
    n_pixels[:k] = np_[:k]
    classes[:k] = c_[:k]


#: Tasks the depth image's block rows are cut into, so a thread that wakes late takes part of them.
DEPTH_TASKS = 6


def depth_tasks(n_block_rows: int) -> int:
    """How many tasks the first pass cuts ``n_block_rows`` block rows into (0: no depth image)."""
    return min(DEPTH_TASKS, n_block_rows)


@njit
def _frame_task(task, n_depth, rgb, rule, step, tile, allowed, min_px, tol_rel, tol_px, ratio_lo,
                ratio_hi, fill_lo, fill_hi, border, members, n_members, u, v, radii, n_pixels, classes, count,
                depth, xs_col32, ys_row, row_step, block, sums):
    """Task ``task`` of the first pass: 0 the blobs (``_kernels._detect_blobs``) and beacons
    (``grouping._group``, less those ``_enclosure._drop_enclosed`` drops) of ``rgb`` into the buffers (:func:`_store_beacons`); 1 .. n_depth a
    share of the block rows of ``_kernels._block_sums_rows`` into ``sums``."""
    if task == 0:
        stats, _ = _detect_blobs(rgb, rule, step, tile)
        found = _group(stats, rgb.shape[0], rgb.shape[1], allowed, min_px, tol_rel, tol_px, ratio_lo, ratio_hi,
                       fill_lo, fill_hi, border)
        found = _drop_enclosed(rgb, rule, stats, found)
        _store_beacons(found, members, n_members, u, v, radii, n_pixels, classes, count)
    else:
        n_rows = sums.shape[0]
        _block_sums_rows(depth, xs_col32, ys_row, row_step, block, sums, (task - 1) * n_rows // n_depth,
                         task * n_rows // n_depth)


@njit(parallel=True)
def _frame_parallel(n_depth, rgb, rule, step, tile, allowed, min_px, tol_rel, tol_px, ratio_lo,
                    ratio_hi, fill_lo, fill_hi, border, members, n_members, u, v, radii, n_pixels, classes, count,
                    depth, xs_col32, ys_row, row_step, block, sums):
    """The first pass (:func:`_frame_task`) on numba's threads: the beacons as one task, the
    block rows as ``n_depth`` tasks (:func:`depth_tasks`), which with numba's chunk size 1
    (``detect`` sets it) go one at a time to whichever thread is free.
    (``numba.set_parallel_chunksize`` inside the kernel would stop numba caching it.)"""
    for task in prange(1 + n_depth):
        _frame_task(task, n_depth, rgb, rule, step, tile, allowed, min_px, tol_rel, tol_px,
                    ratio_lo, ratio_hi, fill_lo, fill_hi, border, members, n_members, u, v, radii, n_pixels, classes,
                    count, depth, xs_col32, ys_row, row_step, block, sums)


@njit
def _frame_serial(n_depth, *args):
    """:func:`_frame_parallel` on the calling thread (the same strict code, so the same bits)."""
    for task in range(1 + n_depth):
        _frame_task(task, n_depth, *args)


@njit
def _measure_task(task, rgb, n, u_c, v_c, radii, refine, u_out, v_out, sums, coef, scale, iterations, minv, trust,
                  fit):
    """Task ``task`` of the second pass: 0 the sub-pixel centres of the ``n`` beacons
    (``_kernels._refine_centre``) into ``u_out``, ``v_out`` when ``refine`` (else they keep
    what the caller put there: the blob centroids); 1 (when ``sums`` is not empty) the block fit grown from the start plane
    ``coef`` (spread ``scale``, inverse normal matrix ``minv``; ``_kernels._fit_plane_blocks``)
    into ``fit`` (5,) = (a, b, c, pixels used, ok)."""
    if task == 0:
        if refine:
            for i in range(n):
                u_out[i], v_out[i], _ = _refine_centre(rgb, u_c[i], v_c[i], radii[i, 0], radii[i, 1])
    elif sums.shape[0] > 0:
        c, used, ok = _fit_plane_blocks(sums, coef, scale, 3.0, iterations, minv, trust, True)
        fit[0], fit[1], fit[2] = c[0], c[1], c[2]
        fit[3] = used
        fit[4] = 1.0 if ok else 0.0


@njit(parallel=True)
def _measure_parallel(rgb, n, u_c, v_c, radii, refine, u_out, v_out, sums, coef, scale, iterations, minv, trust,
                      fit):
    """The second pass (:func:`_measure_task`), its two tasks on numba's threads."""
    for task in prange(2):
        _measure_task(task, rgb, n, u_c, v_c, radii, refine, u_out, v_out, sums, coef, scale, iterations, minv,
                      trust, fit)


@njit
def _measure_serial(*args):
    """:func:`_measure_parallel` on the calling thread."""
    for task in range(2):
        _measure_task(task, *args)
