"""Runs of ``omniloc simulate --json`` in fresh processes with a chosen numba cache (test helper)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: The seeded run compared between a fresh and a warm cache: the README's scenario 1.
SIMULATE = ["simulate", "--target", "3,1,-11.6", "--seed", "0", "--json", "-"]
#: Fields that measure time, not the result.
TIMING_FIELDS = ("wall_time_s", "compile_time_s")

#: Environment variable naming the JSON file of the fresh-cache run the session's warm-up made
#: (set by conftest in the process that ran it, and so inherited by pytest-xdist's workers).
FRESH_RUN_VARIABLE = "OMNILOC_TEST_FRESH_RUN"


def run_simulate(cache_dir) -> dict:
    """``python -m omniloc simulate ...`` with ``NUMBA_CACHE_DIR=cache_dir``: its JSON and stderr."""
    env = {k: v for k, v in os.environ.items() if k != "OMNILOC_QUIET_COMPILE"}
    env["NUMBA_CACHE_DIR"] = str(cache_dir)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    out = subprocess.run([sys.executable, "-m", "omniloc", *SIMULATE], env=env, capture_output=True, text=True,
                         timeout=1200, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return {"json": json.loads(out.stdout), "stderr": out.stderr, "cache_dir": str(cache_dir)}


def _stored_name() -> str:
    """The file name a fresh run is kept under in the suite's cache: a hash of the source keys of
    every kernel module simulate's tasks use, numba's version and Python's."""
    import hashlib

    import numba

    from omniloc import _cache, _warmup

    modules = {}
    for task in _warmup.COMMAND_TASKS["simulate"]:
        with open(_warmup._marker(task), encoding="utf-8") as fh:
            modules.update(json.load(fh)["modules"])
    keys = {m: _cache.source_key(m) for m in modules}
    text = json.dumps([keys, numba.__version__, sys.version], sort_keys=True)
    return os.path.join(_cache.cache_root(), f"fresh-simulate-{hashlib.sha256(text.encode()).hexdigest()[:20]}.json")


def keep_fresh_run(run: dict, folder) -> None:
    """Keep ``run`` (a :func:`run_simulate` result with a fresh cache) for :func:`fresh_run`: in
    ``folder`` for this session and the processes it starts, and in the suite's cache under the
    kernel sources it was compiled from, for later sessions with the same sources."""
    path = os.path.join(str(folder), "fresh-run.json")
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(run, fh)
    os.environ[FRESH_RUN_VARIABLE] = path
    try:
        stored = _stored_name()
        with open(stored + ".tmp", "w", encoding="utf-8") as fh:
            json.dump({k: v for k, v in run.items() if k != "cache_dir"}, fh)
        os.replace(stored + ".tmp", stored)
    except (OSError, ValueError, KeyError):  # no markers or a read-only cache: this session only
        pass


def fresh_run() -> dict:
    """The fresh-cache run of this session (:func:`keep_fresh_run`), else one kept by an earlier
    session from the same kernel sources, else an empty dict. ``cache_dir`` is where its
    kernels are (the suite's own cache for a kept run)."""
    path = os.environ.get(FRESH_RUN_VARIABLE)
    if path and os.path.isfile(path):
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    try:
        from omniloc import _cache

        with open(_stored_name(), encoding="utf-8") as fh:
            run = json.load(fh)
        run["cache_dir"] = os.path.dirname(_cache.cache_root())
        return run
    except (OSError, ValueError, KeyError):
        return {}


def donate(cache_dir, root: str) -> None:
    """Copy the kernels compiled under ``cache_dir`` into the cache ``root`` (omniloc._cache.cache_root())."""
    tag = os.path.basename(root)
    source = Path(cache_dir) / tag
    if source.is_dir():
        shutil.copytree(source, root, dirs_exist_ok=True)
