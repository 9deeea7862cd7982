"""Numba options and the thread policy in one place.

Every compiled kernel in omniloc is built with :func:`njit` from here, so the
cache and floating-point settings are the same everywhere. ``cache=True`` keeps
compiled machine code in ``__pycache__`` (or ``$NUMBA_CACHE_DIR``) between
processes, so only the very first run pays the compile time.

Threads. A frame takes a fraction of a millisecond, so a parallel kernel is only
worth it if a busy machine cannot make it wait. With numba's TBB threading
layer (the ``tbb`` package, which omniloc depends on where wheels exist) the
calling thread takes whatever work a descheduled worker has not started, so a
parallel frame is never much slower than a serial one. numba's OpenMP and
workqueue layers make the caller wait for every worker: on a 2-core machine
with both cores busy, a 640 x 480 frame took 5.0 ms on average with two OpenMP
threads against 1.3 ms with TBB and 1.3 ms on one thread
(``python benchmarks/bench_render.py --load 2``). So the renderer uses threads by
default only on TBB (:func:`threads_pay`); the detector's depth pass can (its
``parallel`` option) but does not by default.
"""

import functools

import numba

OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}


def njit(*args, parallel: bool = False, **kwargs):
    """``numba.njit`` with omniloc's options; ``parallel=True`` for kernels that use ``prange``."""
    options = {**OPTIONS, "parallel": parallel, **kwargs}
    if args and callable(args[0]):
        return numba.njit(**options)(args[0])
    return numba.njit(**options)


@functools.lru_cache(maxsize=1)
def work_stealing_threads() -> bool:
    """True when numba's threading layer is TBB (starts numba's threads to find out, once)."""
    try:
        return numba.threading_layer() == "tbb"
    except ValueError:  # no parallel kernel has run yet, so no layer is chosen: let numba choose now
        from numba.np.ufunc import parallel

        parallel._launch_threads()
        return numba.threading_layer() == "tbb"


def threads_pay(parallel) -> bool:
    """Whether a sub-millisecond kernel should run on numba's threads.

    ``parallel``: True or False forces the choice; None (the default of the
    public functions that take it) means yes when there is more than one numba
    thread (``numba.set_num_threads``) and the threading layer is TBB.
    """
    if parallel is None:
        return numba.get_num_threads() > 1 and work_stealing_threads()
    if not isinstance(parallel, bool):
        raise ValueError(f"parallel: expected True, False or None, got {parallel!r}")
    return parallel and numba.get_num_threads() > 1
