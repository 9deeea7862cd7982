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


def keep_fresh_run(run: dict, folder) -> None:
    """Keep ``run`` (a :func:`run_simulate` result) in ``folder`` for :func:`fresh_run`, in this
    process and in the processes it starts."""
    path = os.path.join(str(folder), "fresh-run.json")
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(run, fh)
    os.environ[FRESH_RUN_VARIABLE] = path


def fresh_run() -> dict:
    """The fresh-cache run kept by :func:`keep_fresh_run` this session, else an empty dict."""
    path = os.environ.get(FRESH_RUN_VARIABLE)
    if not path or not os.path.isfile(path):
        return {}
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def donate(cache_dir, root: str) -> None:
    """Copy the kernels compiled under ``cache_dir`` into the cache ``root`` (omniloc._cache.cache_root())."""
    tag = os.path.basename(root)
    source = Path(cache_dir) / tag
    if source.is_dir():
        shutil.copytree(source, root, dirs_exist_ok=True)
