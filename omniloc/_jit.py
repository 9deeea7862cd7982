"""Numba options in one place.

Every compiled kernel in omniloc is built with :func:`njit` from here, so the
cache and floating-point settings are the same everywhere. ``cache=True`` keeps
compiled machine code in ``__pycache__`` (or ``$NUMBA_CACHE_DIR``) between
processes, so only the very first run pays the compile time.
"""

import numba

OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}


def njit(*args, parallel: bool = False, **kwargs):
    """``numba.njit`` with omniloc's options; ``parallel=True`` for kernels that use ``prange``."""
    options = {**OPTIONS, "parallel": parallel, **kwargs}
    if args and callable(args[0]):
        return numba.njit(**options)(args[0])
    return numba.njit(**options)
