"""Shared test settings: a Hypothesis profile with sensible example counts and no deadlines
(numba compiles on first call, which would trip a per-example deadline), and the session's
kernels compiled ahead in two processes, once per run (with ``pytest -n N``, by the controller
before the workers start)."""

import os
import shutil
import tempfile

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "omniloc",
    max_examples=int(os.environ.get("OMNILOC_HYPOTHESIS_EXAMPLES", "40")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
settings.load_profile("omniloc")

# no compile notice in a command's stderr (tests/test_startup.py checks the notice with it unset)
os.environ["OMNILOC_QUIET_COMPILE"] = "1"

_SCRATCH = []  # the fresh cache this process made, deleted at the end of the run


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist starts its workers (in its own pytest_sessionstart)
def pytest_sessionstart(session):
    """Compile every kernel the commands use before the first test, in two processes.

    When the cache lacks simulate's kernels, they are compiled by a real ``omniloc simulate
    --json`` run with a fresh cache of its own (its result is kept for the fresh-against-warm
    test, ``startup_runs.fresh_run()``), then the commands whose inputs add tasks (a lens,
    reused codes, ``startup_runs.INPUT_COMMANDS``) run in that cache, each recording what
    compiled after its cold path (``startup_runs.input_runs()``), and the cache is copied into
    the suite's; ``omniloc._warmup`` then compiles the rest. An xdist worker does nothing here: the controller has done it, and
    passes the fresh run on in the environment the workers inherit. ``OMNILOC_TEST_PRECOMPILE=0``
    leaves every kernel to compile on first use instead (a quick run of a few tests).
    """
    config = session.config
    if hasattr(config, "workerinput") or config.option.collectonly:
        return
    if os.environ.get("OMNILOC_TEST_PRECOMPILE", "1") == "0":
        return
    from omniloc import _cache, _warmup

    import startup_runs

    reporter = config.pluginmanager.get_plugin("terminalreporter")
    missing = _warmup.missing_tasks(_warmup.TASKS)
    if missing and reporter is not None:
        reporter.write_line(f"omniloc: compiling the kernels ahead of the tests ({', '.join(missing)}) in "
                            f"{_cache.cache_root()}")
    if _warmup.missing_tasks(_warmup.COMMAND_TASKS["simulate"]):
        scratch = tempfile.mkdtemp(prefix="omniloc-fresh-cache-")
        _SCRATCH.append(scratch)
        startup_runs.keep_fresh_run(startup_runs.run_simulate(os.path.join(scratch, "cache")), scratch)
        runs = os.path.join(scratch, "inputs")
        os.mkdir(runs)
        startup_runs.keep_input_runs(startup_runs.run_input_commands(os.path.join(scratch, "cache"), runs), scratch)
        startup_runs.donate(os.path.join(scratch, "cache"), _cache.cache_root())
    missing = _warmup.missing_tasks(_warmup.TASKS)
    if missing:
        _warmup.run_tasks(missing, processes=2)


def pytest_unconfigure(config):
    for path in _SCRATCH:
        shutil.rmtree(path, ignore_errors=True)
    _SCRATCH.clear()
