"""Run a list of independent tasks serially, on a local process pool, or on a Dask cluster.

A task is any picklable object that is called with no arguments and returns a
picklable result. :func:`run_tasks` returns the results in task order however
they were run, so a caller that derives every random draw from its inputs (not
from the worker that runs it) gets the same numbers serially, with N local
processes and on a Dask scheduler. Dask is imported only when a scheduler
address is given: it is an optional extra (``pip install 'omniloc[dask]'``).
"""

from __future__ import annotations

import math
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from ..errors import InputError

__all__ = ["available_cores", "split", "run_tasks"]


def available_cores() -> int:
    """Cores this process may run on (the CPU affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def split(n_items: int, workers: int, per_worker: int = 4, min_chunk: int = 8, max_chunk: int = 512) -> list[range]:
    """Cut ``range(n_items)`` into contiguous chunks: about ``per_worker`` per worker, within size limits.

    Parameters
    ----------
    n_items : int
        Items to split (>= 0).
    workers : int
        Workers that will share them (>= 1).
    per_worker : int
        Chunks per worker to aim at, so a slow chunk does not leave the others idle.
    min_chunk, max_chunk : int
        Bounds on a chunk's size, so per-task overhead stays small and progress is visible.

    Returns
    -------
    list of range
        Consecutive, non-overlapping, covering ``range(n_items)``.
    """
    if n_items < 0:
        raise InputError(f"n_items: must be >= 0, got {n_items}")
    if workers < 1:
        raise InputError(f"workers: must be >= 1, got {workers}")
    if n_items == 0:
        return []
    size = math.ceil(n_items / (workers * per_worker))
    size = max(1, min(max(size, min_chunk), max_chunk))
    return [range(a, min(a + size, n_items)) for a in range(0, n_items, size)]


def _init_worker() -> None:
    """One compute thread per worker process: the pool already uses every core."""
    try:
        import numba

        numba.set_num_threads(1)
    except (ImportError, ValueError):  # pragma: no cover - numba is a dependency
        pass


def _call(task):
    return task()


def run_tasks(
    tasks: Sequence[Callable[[], object]],
    workers: int | None = None,
    scheduler=None,
    on_done: Callable[[int], None] | None = None,
) -> list:
    """Run ``tasks`` and return their results in task order.

    Parameters
    ----------
    tasks : sequence of callables
        Zero-argument picklable callables (e.g. frozen dataclasses with ``__call__``).
    workers : int, optional
        Local worker processes; default :func:`available_cores`. 1 runs the
        tasks in this process, one after the other. Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        Address of a Dask distributed scheduler (``"tcp://host:8786"``), or a
        connected ``Client``: the tasks run on its workers.
    on_done : callable, optional
        Called with a task's index each time one finishes (in completion order).

    Returns
    -------
    list
        ``[task() for task in tasks]``, whichever way they ran.

    Raises
    ------
    ValueError
        ``workers`` below 1; ``scheduler`` given but dask.distributed not installed.
    OSError
        The scheduler cannot be reached.
    """
    tasks = list(tasks)
    on_done = on_done or (lambda i: None)
    if scheduler is not None:
        return _run_dask(tasks, scheduler, on_done)
    workers = available_cores() if workers is None else int(workers)
    if workers < 1:
        raise InputError(f"workers: must be >= 1, got {workers}")
    if workers == 1 or len(tasks) <= 1:
        results = []
        for i, task in enumerate(tasks):
            results.append(task())
            on_done(i)
        return results
    return _run_pool(tasks, min(workers, len(tasks)), on_done)


def _run_pool(tasks, workers: int, on_done) -> list:
    # forkserver: workers start from a clean interpreter (no inherited threads), cheaper than spawn.
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    results: list = [None] * len(tasks)
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context(method), initializer=_init_worker) as pool:
        futures = {pool.submit(_call, task): i for i, task in enumerate(tasks)}
        try:
            for fut in as_completed(futures):
                i = futures[fut]
                results[i] = fut.result()
                on_done(i)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
    return results


def _run_dask(tasks, scheduler, on_done) -> list:
    try:
        from distributed import Client, as_completed as dask_completed
    except ImportError:
        raise InputError(
            "--scheduler: needs dask.distributed, which is not installed (pip install 'omniloc[dask]')"
        ) from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, set_as_default=False, timeout="10s") if own else scheduler
    except (OSError, TimeoutError) as exc:
        raise OSError(f"--scheduler: cannot reach a Dask scheduler at {scheduler!r} ({exc})") from None
    try:
        futures = client.map(_call, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list = [None] * len(tasks)
        for fut in dask_completed(futures, loop=client.loop):
            i = index[fut.key]
            results[i] = fut.result()
            on_done(i)
        return results
    finally:
        if own:
            client.close()
