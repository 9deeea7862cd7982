"""The detector's tasks: one compiled signature per kernel whatever the input arrays, and the
helper thread that runs tasks beside the caller's (``omniloc.vision._passes``)."""

import threading

import numpy as np
import pytest

from naive_vision import paint_beacon
from omniloc.geometry.camera import intrinsics
from omniloc.vision import _blocks, _centre, _colour, _passes, _plane, detect
from omniloc.vision._arrays import depth_input, read_only

K = intrinsics(320, 240, 60.0)
#: The kernels ``detect`` calls on a frame with depth whose disks start the plane fit.
KERNELS = (_passes._beacon_pass, _blocks._block_sums_rows, _plane._disk_seed_kernel, _plane._fit_plane_blocks,
           _centre._refine_centres, _colour._ceiling_gains)


def _frame():
    rgb = np.full((240, 320, 3), 220, np.uint8)
    paint_beacon(rgb, (100.3, 90.6), (28.0, 18.0, 8.5), "123")
    paint_beacon(rgb, (220.7, 150.2), (26.0, 17.0, 8.0), "312")
    depth = np.full((240, 320), 3.9, np.float32)
    depth[::7, ::5] = 0.0
    return rgb, depth


def test_every_kind_of_input_array_meets_the_same_compiled_kernels():
    rgb, depth = _frame()
    want = detect(read_only(rgb), depth_input(depth), K)
    assert [d.code for d in want] == ["123", "312"]
    counts = [len(k.signatures) for k in KERNELS]
    assert all(c >= 1 for c in counts)
    for r, d in ((rgb, depth),  # writable
                 (read_only(rgb), depth.astype(np.float64)),
                 (np.asfortranarray(rgb), np.asfortranarray(depth)),
                 (rgb[:, ::-1][:, ::-1], depth[::-1][::-1])):  # views with negative strides taken back
        assert detect(r, d, K) == want
        assert detect(r, d, K, parallel=False) == want
        assert detect(r, d, K, parallel=True) == want
    assert [d.code for d in detect(rgb, None, K)] == ["123", "312"]
    assert [len(k.signatures) for k in KERNELS] == counts


def test_read_only_views_share_the_data():
    a = np.zeros((4, 5), np.float32)
    v = read_only(a)
    assert not v.flags.writeable and np.shares_memory(a, v) and a.flags.writeable
    assert read_only(v) is v
    assert depth_input(v) is v
    d = depth_input(np.zeros((4, 5)))
    assert d.dtype == np.float32 and d.flags.c_contiguous and not d.flags.writeable


def test_beside_runs_both_tasks_on_either_path():
    for threads in (False, True):
        out = []
        _passes.beside(threads, out.append, ("own",), [(out.append, ("other",)), (out.append, ("third",))])
        assert sorted(out) == ["other", "own", "third"]
        if not threads:
            assert out == ["own", "other", "third"]  # in order on the calling thread


def test_beside_gives_the_other_task_to_the_helper_thread():
    seen = {}
    started = threading.Event()

    def other():
        seen["other"] = threading.get_ident()
        started.set()

    def own():
        seen["own"] = threading.get_ident()
        started.wait(5.0)  # the helper takes the other task meanwhile

    _passes.beside(True, own, (), [(other, ())])
    assert seen["own"] == threading.get_ident() != seen["other"]


def test_the_caller_runs_the_other_task_when_the_helper_is_taken():
    helper = _passes._HELPER
    assert helper.busy.acquire(blocking=False)  # another caller holds the helper
    try:
        where = []
        _passes.beside(True, lambda: None, (), [(lambda: where.append(threading.get_ident()), ())] * 2)
        assert where == [threading.get_ident()] * 2
    finally:
        helper.busy.release()


def test_a_failing_task_raises_in_the_caller_after_both_ended():
    done = []

    def fail():
        raise ValueError("the other task failed")

    with pytest.raises(ValueError, match="the other task failed"):
        _passes.beside(True, lambda: done.append("own"), (), [(fail, ())])
    assert done == ["own"]
    with pytest.raises(ValueError, match="the other task failed"):
        _passes.beside(False, lambda: done.append("own"), (), [(fail, ())])
    with pytest.raises(KeyError):
        _passes.beside(True, lambda: {}["x"], (), [(lambda: done.append("other"), ())])
    assert done[-1] == "other"  # the helper is free again and ended its task
    out = []
    _passes.beside(True, out.append, (1,), [(out.append, (2,))])
    assert sorted(out) == [1, 2]


def test_side_pays_follows_the_option_and_the_thread_budget():
    import numba

    assert _passes.side_pays(False) is _passes.side_pays(None) is False
    assert _passes.side_pays(True) is (numba.get_num_threads() > 1)


def test_the_caller_runs_the_tasks_the_helper_has_not_started():
    where = {}
    started, release = threading.Event(), threading.Event()

    def first():  # the helper's: held until the caller has run the others
        where[0] = threading.get_ident()
        started.set()
        assert release.wait(5.0)

    def other(i):
        where[i] = threading.get_ident()
        if i == 3:
            release.set()

    def own():
        assert started.wait(5.0)

    _passes.beside(True, own, (), [(first, ()), (other, (1,)), (other, (2,)), (other, (3,))])
    me = threading.get_ident()
    assert where[0] != me and where[1] == where[2] == where[3] == me


def test_row_shares_cover_every_row_once():
    for n in (0, 1, 3, 30, 31):
        for threads in (False, True):
            shares = _passes.row_shares(n, threads)
            assert len(shares) == (max(1, min(_passes.SHARES, n)) if threads else 1)
            assert shares[0][0] == 0 and shares[-1][1] == n
            assert all(a[1] == b[0] for a, b in zip(shares, shares[1:]))


def test_detect_gives_the_same_bits_when_the_helper_sums_depth_shares(monkeypatch):
    # the helper must take a share of the depth sums while the caller runs the blob pass
    # (whatever numba's thread count: the helper is a Python thread)
    rgb, depth = _frame()
    want = detect(rgb, depth, K, parallel=False)
    sums, blob_pass = _blocks._block_sums_rows, _passes._beacon_pass
    on_helper = threading.Event()

    def sums_here(*args):
        if threading.current_thread().name == "omniloc-vision":
            on_helper.set()
        return sums(*args)

    def blob_pass_late(*args):
        on_helper.wait(5.0)
        return blob_pass(*args)

    monkeypatch.setattr(_passes, "side_pays", lambda parallel: parallel is True)
    monkeypatch.setattr(_blocks, "_block_sums_rows", sums_here)
    monkeypatch.setattr(_passes, "_beacon_pass", blob_pass_late)
    detect(rgb, depth * 0.7, K)  # leaves other sums in the memory the next buffer may reuse
    assert detect(rgb, depth, K, parallel=True) == want
    assert on_helper.is_set()
