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

#: The fresh-cache run the session's warm-up made (filled by conftest), else empty.
FRESH: dict = {}


def run_simulate(cache_dir) -> dict:
    """``python -m omniloc simulate ...`` with ``NUMBA_CACHE_DIR=cache_dir``: its JSON and stderr."""
    env = {k: v for k, v in os.environ.items() if k != "OMNILOC_QUIET_COMPILE"}
    env["NUMBA_CACHE_DIR"] = str(cache_dir)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    out = subprocess.run([sys.executable, "-m", "omniloc", *SIMULATE], env=env, capture_output=True, text=True,
                         timeout=1200, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return {"json": json.loads(out.stdout), "stderr": out.stderr, "cache_dir": str(cache_dir)}


def donate(cache_dir, root: str) -> None:
    """Copy the kernels compiled under ``cache_dir`` into the cache ``root`` (omniloc._cache.cache_root())."""
    tag = os.path.basename(root)
    source = Path(cache_dir) / tag
    if source.is_dir():
        shutil.copytree(source, root, dirs_exist_ok=True)
