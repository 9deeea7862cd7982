"""The detector's blob pass, and the thread that runs tasks beside the caller's (private; see ``detect``).

Each task of a frame is one compiled entry point, called from Python and
compiled once, whichever thread runs it: the blob pass (:func:`_beacon_pass`),
the depth image's block sums (``_blocks._block_sums_rows``), the start plane
(``_plane._disk_seed_kernel``), the beacons' sub-pixel centres
(``_centre._refine_centres``) and the block fit (``_plane._fit_plane_blocks``).
The kernels release the GIL (``nogil``), so two Python threads run two of them
at once: :func:`beside` runs one task on the calling thread and a list of
others on a second thread. The tasks read different data and write different
arrays (the depth sums go in :func:`row_shares`, each share its own block rows),
and each is the same strict code on either thread, so the results are the same
bits as on the calling thread alone.

The calling thread never waits for a task the helper has not started: when it
is done with its own, it runs the tasks the helper has not claimed, then waits
only for the one the helper is running. So a pair costs at most about what the
tasks cost one after the other, plus the rest of the one share the helper holds.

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


#: Shares the helper thread's depth task is cut into, so that a helper the scheduler holds up
#: keeps at most one share while the calling thread runs the others.
SHARES = 4


def row_shares(n_rows: int, threads: bool) -> list:
    """Ranges (start, stop) of ``n_rows`` rows in :data:`SHARES` shares with ``threads``, else one."""
    k = max(1, min(SHARES if threads else 1, n_rows))
    return [(i * n_rows // k, (i + 1) * n_rows // k) for i in range(k)]


class _Batch:
    """Calls ``fn(*args)`` of a list, each taken by whichever thread claims it first."""

    __slots__ = ("tasks", "next", "lock", "running", "idle", "error")

    def __init__(self, tasks):
        self.tasks = tasks
        self.next = 0  # the first task nobody has claimed
        self.lock = threading.Lock()
        self.running = 0  # claimed by the helper and not yet ended
        self.idle = threading.Event()  # set while the helper runs none
        self.idle.set()
        self.error = None

    def claim(self, helper: bool):
        """The next unclaimed task (fn, args), or None when every one is claimed."""
        with self.lock:
            if self.next == len(self.tasks):
                return None
            task = self.tasks[self.next]
            self.next += 1
            if helper:
                self.running += 1
                self.idle.clear()
            return task

    def run(self, helper: bool) -> None:
        """Claim and run tasks until none is left; keep the first exception for the caller."""
        while True:
            task = self.claim(helper)
            if task is None:
                return
            try:
                task[0](*task[1])
            except BaseException as exc:  # the caller raises it
                if self.error is None:
                    self.error = exc
            finally:
                if helper:
                    with self.lock:
                        self.running -= 1
                        if self.running == 0:
                            self.idle.set()


class _Helper:
    """The second thread of :func:`beside`: a daemon that runs the tasks it claims, one at a time."""

    def __init__(self):
        self.queue = queue.SimpleQueue()
        self.busy = threading.Lock()  # one batch at a time; other callers run every task themselves
        self.thread = None

    def start(self):
        if self.thread is None or not self.thread.is_alive():
            self.thread = threading.Thread(target=self._work, name="omniloc-vision", daemon=True)
            self.thread.start()

    def _work(self):
        while True:
            self.queue.get().run(helper=True)


_HELPER = _Helper()


def _reset_after_fork():
    global _HELPER
    _HELPER = _Helper()  # the parent's thread does not exist in the child


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reset_after_fork)


def beside(threads: bool, own, own_args, tasks) -> None:
    """``own(*own_args)`` on the calling thread and the calls ``fn(*args)`` of ``tasks`` (a
    sequence of (fn, args)) beside it on the helper thread when ``threads`` (see
    :func:`side_pays`), else all here in order; returns when all are done.

    The helper takes the tasks one at a time in order; the calling thread, when done with
    ``own``, runs those the helper has not started (all of them when another caller has
    the helper), then waits only for the one the helper is running. An exception of any
    is raised here, after all have ended.
    """
    helper = _HELPER
    if not threads or not helper.busy.acquire(blocking=False):
        own(*own_args)
        for fn, args in tasks:
            fn(*args)
        return
    try:
        batch = _Batch(tasks)
        helper.start()
        helper.queue.put(batch)
        try:
            own(*own_args)
        finally:
            batch.run(helper=False)
            batch.idle.wait()
        if batch.error is not None:
            raise batch.error
    finally:
        helper.busy.release()
