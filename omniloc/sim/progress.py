"""Progress bars for long runs: tqdm, with the defaults omniloc's commands want.

A bar is drawn only on a terminal (not into pipes, files or CI logs), can be
switched off by the caller (``--json -`` puts JSON alone on stdout), and waits
``delay`` seconds before its first draw, so short runs print nothing at all.
tqdm brings notebook and logging support (``tqdm.contrib.logging``) with it.
"""

from __future__ import annotations

import sys

from ..errors import InputError

__all__ = ["Progress"]


def Progress(total: int, label: str = "", enabled: bool | None = None, stream=None,
             delay: float = 2.0, interval: float = 0.2):
    """A tqdm bar over ``total`` units of work (e.g. frames), used as a context manager.

    Parameters
    ----------
    total : int
        Units of work in the whole run, >= 0.
    label : str
        Text in front of the bar.
    enabled : bool, optional
        Force the bar on or off; default: on when ``stream`` is a terminal.
    stream : file, optional
        Where to draw; default ``sys.stderr``.
    delay : float
        Seconds before the first draw [s].
    interval : float
        Smallest time between redraws [s].

    Returns
    -------
    tqdm.tqdm
        Call ``update(n)`` for each ``n`` units done.
    """
    from tqdm import tqdm

    if isinstance(total, bool) or not isinstance(total, int) or total < 0:
        raise InputError(f"total: expected an integer >= 0 units of work, got {total!r}")
    stream = sys.stderr if stream is None else stream
    if enabled is None:
        isatty = getattr(stream, "isatty", None)
        enabled = bool(isatty and isatty())
    return tqdm(total=total, desc=label or None, disable=not enabled, file=stream, delay=delay,
                mininterval=interval, unit="frame", dynamic_ncols=True, leave=True)
