"""The pytest-benchmark suite: ``pytest benchmarks/ --benchmark-only``.

Each test times one stage on the frames of :mod:`common`, beside its OpenCV or
numpy reference in the same benchmark group. Every timed function runs a few
rounds untimed first (``warmup_rounds``), so compiling and loading kernels is
never timed. Results are saved as JSON under ``.benchmarks/`` (pytest-benchmark's
autosave), so ``pytest benchmarks/ --benchmark-only --benchmark-compare`` shows
the change against the last saved run.
"""

import itertools
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

#: Frames each benchmark cycles through, and untimed rounds before timing.
N_FRAMES = 8
WARMUP_ROUNDS = 3


def pytest_sessionstart(session):
    """Save every run's results (``--benchmark-autosave``) unless ``--benchmark-save`` names it."""
    bench = getattr(session.config, "_benchmarksession", None)
    if bench is not None and not bench.save and not bench.autosave:
        from pytest_benchmark.utils import get_tag

        bench.autosave = get_tag()  # what --benchmark-autosave stores: commit and time


@pytest.fixture(scope="session")
def frames():
    import common

    return common.frames(N_FRAMES)


@pytest.fixture
def run(benchmark):
    """``run(fn, items, rounds=...)``: time ``fn(item)`` over the items in turn, warm-up excluded."""
    def go(fn, items, rounds: int = 40):
        cycle = itertools.cycle(items)
        return benchmark.pedantic(lambda: fn(next(cycle)), rounds=rounds, iterations=1,
                                  warmup_rounds=max(WARMUP_ROUNDS, len(items)))
    return go


@pytest.fixture(scope="session")
def cv2():
    return pytest.importorskip("cv2", reason="OpenCV is the reference: pip install -e '.[bench]'")
