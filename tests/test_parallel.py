"""The task runner (serial, process pool, Dask) and the progress bar."""

from __future__ import annotations

import io
from dataclasses import dataclass, replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omniloc.sim.parallel import available_cores, run_tasks, split
from omniloc.sim.progress import Progress


@dataclass(frozen=True)
class Draw:
    """A task whose numbers depend only on its inputs (seed, index), never on the worker."""

    seed: int
    index: int

    def __call__(self):
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(self.index,)))
        return self.index, rng.normal(size=3)


def _equal(a, b) -> bool:
    return len(a) == len(b) and all(i == j and np.array_equal(x, y) for (i, x), (j, y) in zip(a, b))


# --------------------------------------------------------------------------- split


@given(n=st.integers(0, 5000), workers=st.integers(1, 16), min_chunk=st.integers(1, 50), extra=st.integers(0, 500))
@settings(max_examples=40)
def test_split_covers_everything_once_within_size_limits(n, workers, min_chunk, extra):
    max_chunk = min_chunk + extra
    chunks = split(n, workers, min_chunk=min_chunk, max_chunk=max_chunk)
    flat = [i for r in chunks for i in r]
    assert flat == list(range(n))
    assert all(len(r) <= max_chunk for r in chunks)
    assert all(len(r) >= min(min_chunk, n) for r in chunks[:-1])


def test_split_gives_several_chunks_per_worker_for_big_inputs():
    chunks = split(10_000, 2, per_worker=4, min_chunk=8, max_chunk=10_000)
    assert len(chunks) == 8


@pytest.mark.parametrize("args", [(-1, 2), (10, 0)])
def test_split_rejects_bad_arguments(args):
    with pytest.raises(ValueError, match="n_items|workers"):
        split(*args)


# --------------------------------------------------------------------------- run_tasks


def test_serial_runs_in_order_and_reports_each_task():
    tasks = [Draw(7, i) for i in range(6)]
    seen = []
    results = run_tasks(tasks, workers=1, on_done=seen.append)
    assert [r[0] for r in results] == list(range(6))
    assert seen == list(range(6))
    assert _equal(results, [t() for t in tasks])


def test_process_pool_gives_the_serial_results_in_task_order():
    tasks = [Draw(3, i) for i in range(12)]
    seen = []
    pooled = run_tasks(tasks, workers=2, on_done=seen.append)
    assert sorted(seen) == list(range(12))
    assert _equal(pooled, run_tasks(tasks, workers=1))


def test_results_depend_on_the_index_not_on_the_chunk_or_worker():
    # the same draws, cut differently, come out the same
    a = run_tasks([Draw(5, i) for i in range(8)], workers=1)
    b = run_tasks([Draw(5, i) for i in range(8)][::-1], workers=2)[::-1]
    assert _equal(a, b)
    assert not np.array_equal(a[0][1], run_tasks([Draw(6, 0)], workers=1)[0][1])


def test_bad_workers_are_rejected():
    with pytest.raises(ValueError, match="workers"):
        run_tasks([Draw(0, 0)], workers=0)
    assert available_cores() >= 1


def test_dask_local_cluster_gives_the_serial_numbers_for_an_evaluation():
    distributed = pytest.importorskip("distributed")
    from omniloc.sim.evaluate import EvalConfig, evaluate
    from omniloc.world.model import default_world

    world = default_world()
    world = replace(world, camera=replace(world.camera, width=320, height=240))
    config = EvalConfig(step=1.5, headings=2, noise="realistic", trials=2, seed=11)
    serial = evaluate(world, config, workers=1, chunk=5)
    pooled = evaluate(world, config, workers=2, chunk=3)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            on_dask = evaluate(world, config, scheduler=client, chunk=4)
        by_address = evaluate(world, config, scheduler=cluster.scheduler_address, chunk=7)
    for other in (pooled, on_dask, by_address):
        for name in ("ok", "position_error_m", "heading_error_rad", "detected", "visible", "dop"):
            np.testing.assert_array_equal(getattr(serial, name), getattr(other, name), err_msg=name)
        assert other.summary() == serial.summary()
    assert serial.fix_rate > 0.9
    assert on_dask.workers.startswith("dask")


# --------------------------------------------------------------------------- progress


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_draws_nothing_when_not_a_terminal():
    out = io.StringIO()
    with Progress(10, "x", stream=out, delay=0) as bar:
        bar.update(10)
    assert out.getvalue() == ""


def test_progress_draws_on_a_terminal_and_ends_the_line():
    out = Tty()
    with Progress(100, "eval", stream=out, delay=0, interval=0) as bar:
        bar.update(40)
        assert "eval" in out.getvalue() and "40/100" in out.getvalue()
    assert "100/100" not in out.getvalue() and out.getvalue().endswith("\n")


def test_progress_waits_for_the_delay():
    out = Tty()
    with Progress(100, "eval", stream=out, delay=60.0) as bar:  # a short run prints nothing
        bar.update(100)
    assert out.getvalue() == ""


def test_progress_can_be_forced_off_on_a_terminal_and_rejects_a_bad_total():
    out = Tty()
    with Progress(5, stream=out, enabled=False, delay=0) as bar:
        bar.update(5)
    assert out.getvalue() == ""
    for bad in (-1, 2.5, "3", True):
        with pytest.raises(ValueError, match="total"):
            Progress(bad)
