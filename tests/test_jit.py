"""The thread policy of omniloc._jit."""

import os

import numba
import pytest

from omniloc import _jit


def test_threads_pay_follows_the_layer_and_the_thread_count(monkeypatch):
    assert _jit.threads_pay(False) is False
    assert _jit.threads_pay(True) is (numba.get_num_threads() > 1)
    layer_is_tbb = _jit.work_stealing_threads()
    assert layer_is_tbb == (numba.threading_layer() == "tbb")
    assert _jit.threads_pay(None) is (numba.get_num_threads() > 1 and layer_is_tbb)
    monkeypatch.setattr(_jit, "work_stealing_threads", lambda: False)  # e.g. OpenMP: the calling thread
    assert _jit.threads_pay(None) is False
    monkeypatch.setattr(_jit, "work_stealing_threads", lambda: True)
    assert _jit.threads_pay(None) is (numba.get_num_threads() > 1)
    for bad in ("yes", 1, 0.0):
        with pytest.raises(ValueError, match="parallel: expected True, False or None"):
            _jit.threads_pay(bad)


def test_one_numba_thread_means_the_calling_thread(monkeypatch):
    monkeypatch.setattr(numba, "get_num_threads", lambda: 1)
    assert _jit.threads_pay(None) is False and _jit.threads_pay(True) is False


def test_prefetch_compiles_and_changes_nothing():
    import numpy as np

    @numba.njit
    def touch(a):
        total = 0.0
        for i in range(a.shape[0]):
            _jit.prefetch(a, min(i + 4, a.shape[0] - 1), np.int32(0))
            for j in range(a.shape[1]):
                total += a[i, j]
        return total

    a = np.arange(12.0, dtype=np.float32).reshape(3, 4)
    before = a.copy()
    assert touch(a) == a.sum() and np.array_equal(a, before)
    assert touch(np.asfortranarray(a)) == a.sum()


def test_the_tbb_package_gives_numba_the_tbb_layer():
    # pip's tbb wheel puts libtbb.so.12 in <prefix>/lib, which a venv's Python does not
    # search: without omniloc._jit loading it by path, numba silently falls back to OpenMP
    import importlib.metadata
    import platform
    import subprocess
    import sys

    try:
        importlib.metadata.version("tbb")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("the tbb package is not installed (not a platform it has wheels for)")
    if not (sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")):
        pytest.skip("the TBB loading is for Linux x86-64")
    code = ("import omniloc._jit as j, numba; print(j.TBB_LIBRARY is not None, j.work_stealing_threads(), "
            "numba.threading_layer())")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.split() == ["True", "True", "tbb"], out.stdout + out.stderr



def _defined(kernel) -> list[str]:
    """Names of the functions a kernel compiled in this process defines (its own module, fresh)."""
    [overload] = kernel.overloads.values()
    return [f.name for f in overload.library._final_module.functions if not f.is_declaration]


def test_an_inner_kernel_is_called_by_kernels_and_refused_by_python():
    @_jit.njit(cache=False, inner=True)
    def doubled(x):
        return 2.0 * x

    @_jit.njit(cache=False)
    def caller(x):
        return doubled(x) + 1.0

    assert caller(3.0) == 7.0
    with pytest.raises(TypeError, match=r"test_jit\..*doubled is a kernel for other kernels"):
        doubled(3.0)  # no Python entry point: refused, not a crash
    assert not any(n.startswith(("cfunc.", "_ZN7cpython")) for n in _defined(doubled))  # neither wrapper
    assert any(n.startswith("_ZN7cpython") for n in _defined(caller))  # Python calls this one
    assert not any(n.startswith("cfunc.") for n in _defined(caller))  # no C-callable wrapper: nothing uses it


def test_the_vision_helpers_only_kernels_call_are_inner():
    import numpy as np

    from omniloc.vision import _runs

    with pytest.raises(TypeError, match=r"omniloc\.vision\._runs\._grow is a kernel for other kernels"):
        _runs._grow(np.arange(3, dtype=np.int32), 3, 6)
