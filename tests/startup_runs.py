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


# --------------------------------------------------------------------------- commands whose inputs add tasks

#: Runs ``omniloc ARGS...`` in this process and writes to the JSON file named first: the tasks its
#: cold path compiled, every top-level kernel compiled after it, and the exit status.
_LISTEN = """
import json, sys
from numba.core import event
from omniloc import _warmup
from omniloc.cli import main
compiled, prepared = [], []
class Listener(event.Listener):
    depth = 0
    def on_start(self, ev):
        self.depth += 1
    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0:
            d = ev.data["dispatcher"]
            compiled.append(d.py_func.__module__ + "." + d.py_func.__name__)
event.register("numba:compile", Listener())
prepare = _warmup.prepare
def traced(command, prog, stream=None, tasks=None):
    prepared.extend(tasks)
    seconds = prepare(command, prog, stream, tasks)
    compiled.clear()  # what the cold path compiled in this process: the tasks' own kernels
    return seconds
_warmup.prepare = traced
status = main(sys.argv[2:])
with open(sys.argv[1], "w", encoding="utf-8") as fh:
    json.dump({"status": status, "tasks": prepared, "compiled": compiled}, fh)
"""

#: Command lines whose inputs need the tasks beyond the commands' own (a lens, reused codes, another
#: method, harsh noise, the view check), each run after the ones before it in one cache but for
#: ``layout``, whose tasks no other command has, beside ``simulate`` (whose cold path compiles one
#: task, on one core); WORLD is a world whose camera has a lens and whose map reuses every code,
#: SEQ a sequence rendered in it.
INPUT_COMMANDS = {
    "render": ["render", "--path", "TRAJ", "--world", "WORLD", "--noise", "harsh", "--out", "SEQ"],
    "locate": ["locate", "--frames", "SEQ", "--world", "WORLD", "--method", "lsq", "--ekf", "--json", "OUT"],
    "simulate": ["simulate", "--world", "WORLD", "--target", "0.2,0.05,0", "--noise", "harsh", "--max-time", "2",
                 "--json", "OUT"],
    "layout": ["layout", "--room", "5,3,3", "--time-limit", "3", "--out", "OUT.toml"],
}


def lens_reused_world(folder) -> str:
    """Write the world of :data:`INPUT_COMMANDS` into ``folder``; its path."""
    from dataclasses import replace

    from omniloc import _warmup
    from omniloc.world.model import world_to_toml

    world = _warmup.reused_codes_world()
    world = replace(world, camera=replace(world.camera, distortion=(-0.08, 0.02, 0.0005, -0.0005, 0.0)))
    path = os.path.join(str(folder), "lens-reused.toml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(world_to_toml(world))
    return path


def run_input_commands(cache_dir, folder) -> dict:
    """Each of :data:`INPUT_COMMANDS` in a fresh process with ``NUMBA_CACHE_DIR=cache_dir``, in order:
    {name: {"status", "tasks" (its cold path's), "compiled" (top-level kernels compiled after it)}}."""
    folder = Path(folder)
    world = lens_reused_world(folder)
    traj = folder / "path.csv"
    traj.write_text("t_s,x_m,y_m,theta_rad\n0.0,0.0,0.0,0.0\n0.1,0.2,0.05,0.1\n0.2,0.4,0.1,0.2\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("OMNILOC_NO_PRECOMPILE", None)
    names = {"TRAJ": str(traj), "WORLD": world, "SEQ": str(folder / "seq")}
    out = {}
    for wave in (["render"], ["locate"], ["simulate", "layout"]):
        procs = {}
        for name in wave:
            args = [names.get(a, str(folder / f"{name}-out{a[3:]}") if a.startswith("OUT") else a)
                    for a in INPUT_COMMANDS[name]]
            procs[name] = subprocess.Popen([sys.executable, "-c", _LISTEN, str(folder / f"{name}-compiles.json"),
                                            *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                           text=True, cwd=folder)
        for name, proc in procs.items():
            _, err = proc.communicate(timeout=1200)
            result = folder / f"{name}-compiles.json"
            out[name] = json.loads(result.read_text()) if result.is_file() else {"status": None}
            out[name]["stderr"] = err[-2000:]
    return out


#: Environment variable naming the JSON file of :func:`run_input_commands` the session's warm-up made.
INPUT_RUNS_VARIABLE = "OMNILOC_TEST_INPUT_RUNS"


def keep_input_runs(runs: dict, folder) -> None:
    """Keep ``runs`` for :func:`input_runs` (this session and the processes it starts)."""
    path = os.path.join(str(folder), "input-runs.json")
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(runs, fh)
    os.environ[INPUT_RUNS_VARIABLE] = path


def input_runs() -> dict:
    """The :func:`run_input_commands` result of this session's warm-up, else an empty dict."""
    path = os.environ.get(INPUT_RUNS_VARIABLE)
    if path and os.path.isfile(path):
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    return {}
