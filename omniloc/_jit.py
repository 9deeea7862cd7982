"""Numba options and the thread policy in one place.

Every compiled kernel in omniloc is built with :func:`njit` from here, so the
cache and floating-point settings are the same everywhere. ``cache=True`` keeps
compiled machine code between processes, so only the very first run pays the
compile time, in a directory named by a hash of the kernel's module and every
omniloc module it imports (:mod:`omniloc._cache`): an edit to any of them is
never answered with old machine code. :mod:`omniloc._compile` counts the time
spent compiling, so runs can report it apart from their own time.

Threads. A frame takes a fraction of a millisecond, so a parallel kernel is only
worth it if a busy machine cannot make it wait. With numba's TBB threading
layer (the ``tbb`` package, which omniloc depends on where wheels exist) the
calling thread takes whatever work a descheduled worker has not started, so a
parallel frame is never much slower than a serial one. numba's OpenMP and
workqueue layers make the caller wait for every worker, so on a machine whose
cores are busy with other processes a frame on two of their threads can take
longer than on one (``python benchmarks/bench_render.py --load 2`` measures
both, with ``NUMBA_THREADING_LAYER=omp`` for OpenMP). So the renderer uses
threads by default only on TBB (:func:`threads_pay`).

Finding TBB. pip's ``tbb`` wheel puts ``libtbb.so.12`` in ``<prefix>/lib``, where
the dynamic loader does not look for a virtual environment's Python (conda's
Python has that directory in its run path, a venv's does not), so numba's
``CDLL("libtbb.so.12")`` fails and numba quietly takes OpenMP. Importing this
module loads the library by its full path first (:func:`_load_tbb`); numba's
lookup by name then finds the loaded copy.

BLAS without ``scipy.linalg``. The first kernel a process loads makes numba
check that BLAS is there by importing ``scipy.linalg.cython_blas``, which imports
all of ``scipy.linalg`` first (and through it ``numpy.f2py``): the largest part of
a warm command's start-up. numba only needs that one extension module (its
BLAS function pointers), so :func:`_load_blas` loads it from its file under its
own name before numba asks; anything unusual (no scipy, another layout) leaves
numba to import it its own way.
"""

import ctypes
import functools
import os
import site
import sys

import numba
from llvmlite import ir

from . import _cache, _compile
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic
from .errors import InputError

#: ``no_cfunc_wrapper``: numba would also build each kernel a C-callable wrapper, for passing it
#: to C code or to other kernels as a first-class function value; omniloc does neither, and the
#: wrapper is code to compile in every kernel.
OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy", "no_cfunc_wrapper": True}


def _load_tbb() -> str | None:
    """Load pip's ``libtbb.so.12`` by full path on Linux, so numba's threading layer can be TBB.

    Returns the path loaded, or None (not Linux, no such file in this
    environment's or the user's ``lib``, or it would not load: numba then
    chooses another layer, as it would have anyway).
    """
    if not sys.platform.startswith("linux"):
        return None
    for prefix in (sys.prefix, site.getuserbase()):
        path = os.path.join(prefix, "lib", "libtbb.so.12")
        if os.path.exists(path):
            try:
                ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
            except OSError:
                return None
            return path
    return None


TBB_LIBRARY = _load_tbb()


def _load_blas() -> bool:
    """Put ``scipy.linalg.cython_blas`` in ``sys.modules`` without importing ``scipy.linalg``.

    Returns True when it did (or it was there already), False when numba is left to import it.
    """
    name = "scipy.linalg.cython_blas"
    if name in sys.modules or "scipy.linalg" in sys.modules:
        return True
    try:
        import glob
        import importlib.machinery
        import importlib.util

        import scipy

        found = sorted(glob.glob(os.path.join(os.path.dirname(scipy.__file__), "linalg", "cython_blas.*")))
        found = [p for p in found if p.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES))]
        if not found:
            return False
        loader = importlib.machinery.ExtensionFileLoader(name, found[0])
        spec = importlib.util.spec_from_file_location(name, found[0], loader=loader)
        module = importlib.util.module_from_spec(spec)
        loader.exec_module(module)
    except Exception:  # numba then imports scipy.linalg as usual
        return False
    sys.modules[name] = module
    sys.meta_path.insert(0, _LinalgAttribute())
    return True


class _LinalgAttribute:
    """Import hook: when ``scipy.linalg`` is imported after :func:`_load_blas`, give it its
    ``cython_blas`` attribute, as an ordinary import of the package would."""

    def find_spec(self, fullname, path, target=None):
        if fullname != "scipy.linalg":
            return None
        sys.meta_path.remove(self)
        import importlib.util

        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            module.cython_blas = sys.modules["scipy.linalg.cython_blas"]

        spec.loader.exec_module = exec_module
        return spec


BLAS_PRELOADED = _load_blas()
_compile.install()


#: The option :func:`njit` adds for ``inner=True``: numba then builds no wrapper that lets Python
#: call the kernel (the unboxing of every tuple and array argument): code that would be compiled
#: and optimised for nothing, since only other kernels call it.
INNER = {"no_cpython_wrapper": True}


class _InnerKernel(numba.core.registry.CPUDispatcher):
    """A kernel built with ``inner=True``: other kernels call it; a call from Python raises
    (the compiled code has no Python entry point to call)."""

    def __call__(self, *args, **kwargs):
        raise TypeError(f"{self.py_func.__module__}.{self.py_func.__qualname__} is a kernel for other kernels "
                        f"to call (omniloc._jit.njit(inner=True)); Python cannot call it")


def njit(*args, parallel: bool = False, inner: bool = False, keep_gil: bool = False, **kwargs):
    """``numba.njit`` with omniloc's options; ``parallel=True`` for kernels that use ``prange``,
    ``inner=True`` for kernels that only other kernels call (Python cannot call them).

    ``keep_gil=True`` for a kernel that Python calls once a frame and that takes microseconds
    (a frame's setup, the levelling, the filters' updates, a wheel step): the others release the
    GIL, so a second Python thread runs beside them, but with the renderer or the detector busy
    on another thread, each release of a microsecond kernel can cost a wait to take the GIL back.
    """
    options = {**OPTIONS, "parallel": parallel, **(INNER if inner else {}), **kwargs}
    if keep_gil:
        options["nogil"] = False
    cache = options.pop("cache")

    def build(func):
        dispatcher = numba.njit(cache=False, **options)(func)
        if inner:
            dispatcher.__class__ = _InnerKernel
        if cache:
            _cache.enable(dispatcher)
        return dispatcher

    if args and callable(args[0]):
        return build(args[0])
    return build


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
        raise InputError(f"parallel: expected True, False or None, got {parallel!r}")
    return parallel and numba.get_num_threads() > 1


@intrinsic
def prefetch(typingctx, array, row, col):
    """``prefetch(a, i, j)`` in compiled code: ask the CPU to start loading the cache line
    of ``a[i, j]`` (a 2-D array) now, without waiting for it. Indices must be in bounds.

    A pass that streams an image out of memory and does real work per pixel
    leaves the hardware prefetcher behind; asking a few rows ahead lets the
    loads overlap that work. A prefetch is only a hint: results are bit for bit
    the same with or without it (``python benchmarks/bench_detect.py`` times the
    detector, whose depth passes use it). LLVM's ``llvm.prefetch`` (read, keep in all cache levels).
    """
    if not (isinstance(array, types.Array) and array.ndim == 2):
        return None
    sig = types.void(array, row, col)

    def codegen(context, builder, signature, args):
        aryty, rowty, colty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        i = context.cast(builder, args[1], rowty, types.intp)
        j = context.cast(builder, args[2], colty, types.intp)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [i, j])
        i8p = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        fn = builder.module.declare_intrinsic("llvm.prefetch", [i8p], ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]))
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return sig, codegen

