"""The thread policy of omniloc._jit."""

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
