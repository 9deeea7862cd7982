"""A one-line progress bar on the terminal, for long runs only.

Nothing is drawn when the stream is not a terminal (pipes, files, CI logs),
when the caller disables it (``--json -`` puts JSON alone on stdout), or before
``delay`` seconds have passed, so short runs print nothing at all.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """Count work done and redraw ``label [#####.....] 40% 1200/3000 95/s ETA 19s`` in place.

    Parameters
    ----------
    total : int
        Units of work in the whole run (e.g. frames).
    label : str
        Text in front of the bar.
    enabled : bool, optional
        Force the bar on or off; default: on when ``stream`` is a terminal.
    stream : file, optional
        Where to draw; default ``sys.stderr``.
    delay : float
        Seconds to wait before the first draw [s].
    interval : float
        Smallest time between redraws [s].
    clock : callable
        Time source in seconds (a test can pass a fake one).

    Examples
    --------
    >>> with Progress(10, enabled=False) as bar:
    ...     bar.update(10)
    >>> bar.done
    10
    """

    def __init__(self, total: int, label: str = "", enabled: bool | None = None, stream=None,
                 delay: float = 2.0, interval: float = 0.2, clock=time.monotonic):
        if total < 0:
            raise ValueError(f"total: must be >= 0, got {total}")
        self.total = int(total)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.delay, self.interval, self.clock = delay, interval, clock
        self.done = 0
        self.start = clock()
        self._last_draw = None
        self._drawn = False

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, n: int = 1) -> None:
        """Add ``n`` units of finished work and redraw when due."""
        self.done = min(self.total, self.done + int(n))
        if not self.enabled:
            return
        now = self.clock()
        if now - self.start < self.delay:
            return
        if self._last_draw is not None and now - self._last_draw < self.interval and self.done < self.total:
            return
        self._last_draw = now
        self._draw(now)

    def line(self, now: float | None = None, width: int = 30) -> str:
        """The text of the bar at time ``now`` [s] (default: the clock)."""
        now = self.clock() if now is None else now
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * width))
        elapsed = max(now - self.start, 1e-9)
        rate = self.done / elapsed
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        eta_text = f"ETA {eta:.0f}s" if eta != float("inf") else "ETA ?"
        head = f"{self.label} " if self.label else ""
        return f"{head}[{'#' * filled}{'.' * (width - filled)}] {100 * frac:3.0f}% {self.done}/{self.total} {rate:.0f}/s {eta_text}"

    def _draw(self, now: float) -> None:
        self.stream.write("\r" + self.line(now) + "\033[K")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """Finish the line if anything was drawn."""
        if self._drawn:
            self._draw(self.clock())
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False
