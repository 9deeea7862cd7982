"""Compile time: how long numba spends compiling in this process, and what the user sees meanwhile.

:func:`install` (done by :mod:`omniloc._jit`) registers a listener on numba's
``numba:compile`` event, which numba fires only when it compiles (not when it
loads a kernel from its cache). The outermost compile of each thread is timed,
so :func:`seconds` is the time spent compiling, callees included once. A run
subtracts the compile time that fell inside its clock (:func:`seconds` before
and after) from its wall time and reports it apart.

:class:`Notice` is what a command shows while kernels compile: one line on
stderr at once, and on a terminal a progress line that counts the seconds.
:func:`watch` arms a notice for compiles nobody planned (a cache that exists
but misses kernels, another CPU's cache): it shows when the first one starts.

While any thread compiles, Python's cycle collector runs less often
(:data:`COMPILE_GC_THRESHOLD`): numba makes and drops hundreds of thousands of
small objects per kernel, and at the default thresholds the collector ran 1,330
times in the detector's compile, 2.3 s of its 19.8 s; at these, 36 times, 0.8 s of
16.3 s (``python benchmarks/bench_startup.py --profile vision --tree OLD --tree .``
prints the collector's share for a tree without this and one with it).
The thresholds in force before the first compile come back when the last one ends.
"""

from __future__ import annotations

import gc
import sys
import threading
import time

__all__ = ["install", "seconds", "compiles", "active", "note_ahead", "take_ahead", "Notice", "watch", "NOTICE"]

NOTICE = "compiling omniloc's kernels for this CPU, once: about {estimate} s"

_lock = threading.Lock()
_local = threading.local()
_totals = {"seconds": 0.0, "compiles": 0, "active": 0}
_installed = False
_watcher: "Notice | None" = None
_ahead = [0.0]
_gc_before: list = []  # the collector's thresholds while a compile runs, to put back after it

#: Collector thresholds while numba compiles (each one at least what was set before): young
#: collections every 50,000 new objects instead of 700, so the garbage a compile makes is
#: walked a few dozen times, and the older generations about never within a compile.
COMPILE_GC_THRESHOLD = (50_000, 20, 20)


def _start(event) -> None:
    depth = getattr(_local, "depth", 0)
    _local.depth = depth + 1
    if depth == 0:
        _local.t0 = time.perf_counter()
        with _lock:
            _totals["active"] += 1
            if _totals["active"] == 1:
                before = gc.get_threshold()
                _gc_before[:] = [before]
                gc.set_threshold(*(max(a, b) for a, b in zip(COMPILE_GC_THRESHOLD, before)))
        watcher = _watcher
        if watcher is not None:
            watcher.start()


def _end(event) -> None:
    _local.depth -= 1
    if _local.depth == 0:
        with _lock:
            _totals["seconds"] += time.perf_counter() - _local.t0
            _totals["compiles"] += 1
            _totals["active"] -= 1
            if _totals["active"] == 0 and _gc_before:
                gc.set_threshold(*_gc_before.pop())


def install() -> None:
    """Start counting compile time (idempotent; imports numba)."""
    global _installed
    if _installed:
        return
    from numba.core import event

    class _Clock(event.Listener):
        def on_start(self, ev):
            _start(ev)

        def on_end(self, ev):
            _end(ev)

    event.register("numba:compile", _Clock())
    _installed = True


def seconds() -> float:
    """Seconds this process has spent compiling so far, over all threads, finished compiles
    plus the one now running on this thread [s]."""
    with _lock:
        total = _totals["seconds"]
    if getattr(_local, "depth", 0) > 0:
        total += time.perf_counter() - _local.t0
    return total


def compiles() -> int:
    """How many outermost compiles this process has finished."""
    with _lock:
        return _totals["compiles"]


def note_ahead(seconds: float) -> None:
    """Record the seconds a command's cold path spent compiling ahead (``omniloc._warmup.prepare``)."""
    _ahead[0] += float(seconds)


def take_ahead() -> float:
    """The seconds recorded by :func:`note_ahead` since the last call (then 0)."""
    seconds, _ahead[0] = _ahead[0], 0.0
    return seconds


def active() -> bool:
    """True while some thread of this process compiles."""
    with _lock:
        return _totals["active"] > 0


class Notice:
    """The compile notice of a command: one line on ``stream``, then (on a terminal) a progress line.

    Parameters
    ----------
    prog : str
        The command, e.g. ``"omniloc simulate"``; prefixes the line.
    estimate_s : float
        The expected compile time [s], said in the line.
    stream : file, optional
        Default ``sys.stderr``.
    progress : bool or None
        Draw the progress line; None (default): when ``stream`` is a terminal.
    """

    def __init__(self, prog: str, estimate_s: float, stream=None, progress: bool | None = None):
        self.prog = prog
        self.estimate_s = max(1, int(round(estimate_s)))
        self.stream = sys.stderr if stream is None else stream
        if progress is None:
            isatty = getattr(self.stream, "isatty", None)
            progress = bool(isatty and isatty())
        self.progress = progress
        self.started = None
        self._stop = threading.Event()
        self._thread = None
        self._shown = threading.Lock()

    def line(self) -> str:
        return f"{self.prog}: " + NOTICE.format(estimate=self.estimate_s)

    def start(self) -> None:
        """Print the line (once) and start the progress line; cheap to call again."""
        if not self._shown.acquire(blocking=False):
            return
        self.started = time.perf_counter()
        print(self.line(), file=self.stream, flush=True)
        if self.progress:
            self._thread = threading.Thread(target=self._draw, name="omniloc-compile-progress", daemon=True)
            self._thread.start()

    def _draw(self) -> None:
        spinner = "|/-\\"
        i = 0
        while True:
            elapsed = time.perf_counter() - self.started
            self.stream.write(f"\r  {spinner[i % 4]} compiling: {elapsed:4.0f} s of about {self.estimate_s} s ")
            self.stream.flush()
            i += 1
            if self._stop.wait(0.25):
                return

    def stop(self, done: str | None = None) -> None:
        """End the progress line (and, on a terminal, replace it with ``done``)."""
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join()
        self._thread = None
        self.stream.write("\r\x1b[K" + (f"  {done}\n" if done else ""))
        self.stream.flush()


def watch(notice: "Notice | None") -> None:
    """Show ``notice`` when the next compile starts in this process (None: stop watching)."""
    global _watcher
    previous, _watcher = _watcher, notice
    if previous is not None and previous is not notice:
        previous.stop()
