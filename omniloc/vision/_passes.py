"""The detector's blob pass, and the thread that runs a task beside the caller's (private; see ``detect``).

Each task of a frame is one compiled entry point, called from Python and
compiled once, whichever thread runs it: the blob pass (:func:`_beacon_pass`),
the depth image's block sums (``_blocks._block_sums_rows``), the start plane
(``_plane._disk_seed_kernel``), the beacons' sub-pixel centres
(``_centre._refine_centres``) and the block fit (``_plane._fit_plane_blocks``).
The kernels release the GIL (``nogil``), so two Python threads run two of them
at once: :func:`beside` runs one task on a second thread while the calling
thread runs another. The tasks of a pair read different data and write
different arrays, and each is the same strict code on either thread, so the
results are the same bits as on the calling thread alone.

The calling thread never waits for a helper that has not started: when it is
done with its own task and the helper has not yet taken the other, it runs
that one itself. So a pair costs at most about what the two tasks cost one
after the other, however busy the machine.

A kernel cannot hand back arrays of a size it finds out into buffers the
caller made, so the beacons go into buffers of :data:`MAX_BEACONS` rows; the
caller finds out from the count when a frame held more and then groups the
blobs again with arrays of their own size.
"""

from __future__ import annotations

import os
import queue
import threading

import numba

from .._jit import njit
from ._enclosure import _drop_enclosed
from ._labels import _detect_blobs
from ._rows import BeaconRows, _copy_beacon
from .grouping import _group

#: Rows of the beacon buffers of the blob pass (a frame with more beacons takes the slow path).
MAX_BEACONS = 128


@njit
def _beacon_pass(rgb, rule, step, tile, rules, out, count):
    """The blobs (``_labels._detect_blobs``, grid ``step``, tiles ``tile``) and beacons
    (``grouping._group`` under ``rules``, less those ``_enclosure._drop_enclosed`` drops)
    of ``rgb`` under the colour ``rule``, into the buffers ``out`` (``grouping.BeaconRows``, or a
    plain tuple in its field order) up to their length; ``count[0]``: how many beacons there were."""
    out = BeaconRows(*out)
    stats, _ = _detect_blobs(rgb, rule, step, tile)
    n, rows = _group(stats, rgb.shape[0], rgb.shape[1], rules)
    n = _drop_enclosed(rgb, rule, stats, n, rows)
    count[0] = n
    for i in range(min(n, out.u.shape[0])):
        _copy_beacon(rows, i, out, i)


def side_pays(parallel) -> bool:
    """Whether :func:`beside` should use its second thread: when ``parallel`` is True and this
    process may use more than one thread (``numba.set_num_threads``); never for None or False.

    A frame's tasks take a fraction of a millisecond, so a second thread gains little even on
    an idle core and loses whenever the machine is busy (each hand-over then waits for the
    scheduler): by default everything runs on the calling thread.
    """
    return parallel is True and numba.get_num_threads() > 1


class _Task:
    """One call ``fn(*args)``, taken by whichever thread claims it first."""

    __slots__ = ("fn", "args", "taken", "lock", "done", "error")

    def __init__(self, fn, args):
        self.fn, self.args = fn, args
        self.taken = False
        self.lock = threading.Lock()
        self.done = threading.Event()
        self.error = None

    def claim(self) -> bool:
        with self.lock:
            if self.taken:
                return False
            self.taken = True
            return True


class _Helper:
    """The second thread of :func:`beside`: a daemon that runs the tasks it claims, one at a time."""

    def __init__(self):
        self.queue = queue.SimpleQueue()
        self.busy = threading.Lock()  # one pair at a time; other callers run both tasks themselves
        self.thread = None

    def start(self):
        if self.thread is None or not self.thread.is_alive():
            self.thread = threading.Thread(target=self._work, name="omniloc-vision", daemon=True)
            self.thread.start()

    def _work(self):
        while True:
            task = self.queue.get()
            if task.claim():
                try:
                    task.fn(*task.args)
                except BaseException as exc:  # the caller raises it
                    task.error = exc
                task.done.set()


_HELPER = _Helper()


def _reset_after_fork():
    global _HELPER
    _HELPER = _Helper()  # the parent's thread does not exist in the child


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reset_after_fork)


def beside(threads: bool, own, own_args, other, other_args) -> None:
    """``own(*own_args)`` on the calling thread and ``other(*other_args)`` beside it on the helper
    thread when ``threads`` (see :func:`side_pays`), else both here; returns when both are done.

    The calling thread runs ``other`` itself when the helper has not started it by the time
    ``own`` is done, or when another caller has the helper. An exception of either is raised
    here, after both have ended.
    """
    helper = _HELPER
    if not threads or not helper.busy.acquire(blocking=False):
        own(*own_args)
        other(*other_args)
        return
    try:
        task = _Task(other, other_args)
        helper.start()
        helper.queue.put(task)
        try:
            own(*own_args)
        finally:
            if task.claim():
                other(*other_args)
            else:
                task.done.wait()
        if task.error is not None:
            raise task.error
    finally:
        helper.busy.release()
