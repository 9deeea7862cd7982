"""Shared test settings: a Hypothesis profile with sensible example counts and no deadlines
(numba compiles on first call, which would trip a per-example deadline), and the session's
kernels compiled ahead in two processes."""

import os

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "omniloc",
    max_examples=int(os.environ.get("OMNILOC_HYPOTHESIS_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
settings.load_profile("omniloc")

# no compile notice in a command's stderr (tests/test_startup.py checks the notice with it unset)
os.environ["OMNILOC_QUIET_COMPILE"] = "1"


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels(tmp_path_factory):
    """Compile every kernel the commands use before the first test, in two processes.

    When the cache lacks simulate's kernels, they are compiled by a real ``omniloc simulate
    --json`` run with a fresh cache of its own (its result is kept in ``startup_runs.FRESH``
    for the fresh-against-warm test) and copied into the suite's cache; ``omniloc._warmup``
    then compiles the rest. ``OMNILOC_TEST_PRECOMPILE=0`` leaves every kernel to compile on
    first use instead (a quick run of a few tests).
    """
    if os.environ.get("OMNILOC_TEST_PRECOMPILE", "1") == "0":
        return
    from omniloc import _cache, _warmup

    import startup_runs

    if _warmup.missing_tasks(_warmup.COMMAND_TASKS["simulate"]):
        fresh = tmp_path_factory.mktemp("fresh-numba-cache")
        startup_runs.FRESH.update(startup_runs.run_simulate(fresh))
        startup_runs.donate(fresh, _cache.cache_root())
    missing = _warmup.missing_tasks(_warmup.TASKS)
    if missing:
        _warmup.run_tasks(missing, processes=2)
