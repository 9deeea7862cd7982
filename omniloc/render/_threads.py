"""Rendering a frame's rows on several Python threads (private; see :mod:`omniloc.render.renderer`).

The row kernels are compiled with ``nogil=True``, so a Python thread that runs
one releases the interpreter lock for the whole call, and two threads render two
row sets at once. One compiled row kernel serves both the serial and the
threaded renderer: there is no ``prange`` twin to compile.

A frame is cut into ``chunks`` interleaved row sets (rows k, k + chunks, ...),
so every set holds its share of the beacon-heavy rows. The calling thread and
the pool's workers claim sets one at a time from a shared counter until none is
left; a worker that has not started by then is cancelled, never waited for. So
a busy machine that deschedules a worker costs at most the one set that worker
has begun: the caller takes over the rest, as a work-stealing scheduler would.
"""

from __future__ import annotations

import itertools
import os
import threading
from concurrent.futures import ThreadPoolExecutor

_lock = threading.Lock()
_pool: list = [None, None, 0]  # executor, pid that made it, its workers


def thread_count() -> int:
    """Threads a threaded frame may use: numba's thread count (``numba.set_num_threads``).

    When numba's thread pool is not running this reads the configured count
    (``NUMBA_NUM_THREADS``, default the number of cores) rather than start the pool.
    """
    import numba
    from numba.np.ufunc import parallel

    if parallel._is_initialized:
        return int(numba.get_num_threads())
    return int(numba.config.NUMBA_NUM_THREADS)


def _executor(workers: int) -> ThreadPoolExecutor:
    """The process's pool of ``workers`` threads (a new one after a fork or a change of count)."""
    with _lock:
        pool, pid, n = _pool
        if pool is None or pid != os.getpid() or n != workers:
            if pool is not None and pid == os.getpid():
                pool.shutdown(wait=False)
            pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="omniloc-render")
            _pool[:] = [pool, os.getpid(), workers]
        return pool


def run_rows(kernel, args: tuple, chunks: int, threads: int) -> None:
    """Call ``kernel(k, chunks, *args)`` for every row set k in [0, chunks), on up to ``threads`` threads
    (one thread: ``kernel(0, 1, *args)``, all rows in one call).

    ``kernel(first, step, ...)`` renders rows first, first + step, ...; the sets
    are disjoint, so the threads write disjoint rows of the output arrays. An
    exception in any call is raised here, after every started call has ended.
    """
    workers = min(int(threads), int(chunks)) - 1
    if workers <= 0:
        kernel(0, 1, *args)
        return
    claim = itertools.count()

    def work() -> None:
        k = next(claim)
        while k < chunks:
            kernel(k, chunks, *args)
            k = next(claim)

    pool = _executor(workers)
    futures = [pool.submit(work) for _ in range(workers)]
    try:
        work()
    finally:
        for future in futures:
            if not future.cancel():
                future.result()
