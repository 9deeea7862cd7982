"""Compile time and start-up of the ``omniloc`` command, each a median of fresh processes.

Prints
- ``omniloc simulate --target 3,1,-11.6`` with an empty numba cache (the whole process:
  what a new user waits for after ``pip install``);
- the same with a warm cache, and ``omniloc locate`` on one frame with a warm cache;
- ``omniloc compile`` with an empty cache;
- with ``--breakdown``: where a warm process's time goes (interpreter and imports, loading
  the cached kernels, the work);
- with ``--profile``: the compile time of each compiled entry point (kernels that Python
  calls), one process, empty cache, callees counted in their first caller, and the part of
  it Python's cycle collector took;
- with ``--tasks``: each compile-ahead task of ``omniloc._warmup`` alone, empty cache.

``--tree PATH`` (repeatable) times the omniloc of each source tree (a checkout, or a
``git worktree``), in turns within each run, so a before-and-after comparison sees the same
machine load; without it, the tree this script is in. Each tree gets a warm cache of its own.

The machine is shared: expect noise from other processes, and compare numbers from one run.
Each line gives the wall time and the CPU time (user + system, the process and its children):
on a busy machine the CPU time is the steadier of the two.

Run: ``python benchmarks/bench_startup.py [--runs 5] [--cold-runs 5] [--tree PATH ...] [--breakdown]
[--profile] [--tasks]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

TARGET = "3,1,-11.6"
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _env(cache: str | None, tree: str) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = tree + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("OMNILOC_QUIET_COMPILE", None)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # an installed package has its bytecode (compile_bytecode below)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    return env


#: CPU seconds (user + system) of the last :func:`whole_process` and its children, and the
#: seconds from its start to its first line on stderr (None: it printed none).
LAST_CPU = [0.0]
LAST_FIRST_LINE = [None]


def compile_bytecode(tree: str) -> None:
    """Write the ``.pyc`` files of ``tree``'s omniloc, as ``pip install`` does, so no timed run
    compiles Python source (``PYTHONDONTWRITEBYTECODE`` would otherwise make every run do it)."""
    subprocess.run([sys.executable, "-m", "compileall", "-q", os.path.join(tree, "omniloc")], check=True,
                   stdout=subprocess.DEVNULL)


def whole_process(args, cache: str | None, tree: str = ROOT) -> float:
    """Wall time of ``python -m omniloc ARGS`` of ``tree`` in a fresh process [s] (CPU time in ``LAST_CPU``).

    The process runs in ``tree`` (``python -m`` puts the working directory first on the path).
    """
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "omniloc", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=_env(cache, tree), cwd=tree)
    first = proc.stderr.readline()
    LAST_FIRST_LINE[0] = time.perf_counter() - t if first else None
    proc.stderr.read()
    if proc.wait() != 0:
        raise RuntimeError(f"omniloc {' '.join(args)} ({tree}) failed: {first.decode(errors='replace')}")
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    LAST_CPU[0] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall


class Times:
    """Wall and CPU times [s] of the runs of one command of one tree, and seconds to the compile notice."""

    def __init__(self):
        self.walls, self.cpus, self.to_notice = [], [], []


def timed(args_of, caches: dict, runs: int) -> dict:
    """``runs`` fresh processes of each tree, the trees in turns within each run.

    ``args_of``: tree -> argument list (or one list for every tree); ``caches``: tree -> numba
    cache directory, or None for a new empty cache each run. Returns tree -> :class:`Times`.
    """
    out = {tree: Times() for tree in caches}
    for _ in range(runs):
        for tree, cache in caches.items():
            args = args_of[tree] if isinstance(args_of, dict) else args_of
            times = out[tree]
            if cache is None:
                with tempfile.TemporaryDirectory() as empty:
                    times.walls.append(whole_process(args, empty, tree))
                if LAST_FIRST_LINE[0] is not None:
                    times.to_notice.append(LAST_FIRST_LINE[0])
            else:
                times.walls.append(whole_process(args, cache, tree))
            times.cpus.append(LAST_CPU[0])
    return out


def frame_files(folder: str, cache: str, tree: str) -> list[str]:
    """Render one frame into ``folder`` with ``tree``'s omniloc; the ``locate`` arguments that read it."""
    subprocess.run([sys.executable, "-m", "omniloc", "render", "--pose", "1.2,0.4,30", "--noise", "realistic",
                    "--out", folder], check=True, stdout=subprocess.DEVNULL, env=_env(cache, tree), cwd=tree)
    return ["locate", "--rgb", os.path.join(folder, "rgb.png"), "--depth", os.path.join(folder, "depth.npy"),
            "--camera", os.path.join(folder, "camera.json")]


def _label(tree: str, trees) -> str:
    return "" if len(trees) == 1 else f" [{os.path.basename(os.path.normpath(tree))}]"


def _print(name: str, results: dict, notice: bool = False) -> None:
    for tree, t in results.items():
        line = (f"{name + _label(tree, results):48s} median {statistics.median(t.walls):7.2f} s wall, "
                f"{statistics.median(t.cpus):7.2f} s CPU (runs: {', '.join(f'{w:.2f}' for w in t.walls)})")
        print(line, flush=True)
        if notice and t.to_notice:
            print(f"{'  its compile notice came after':48s} median {statistics.median(t.to_notice):7.2f} s",
                  flush=True)


BREAKDOWN = r"""
import sys, time
t0 = time.perf_counter()
import numpy
t_numpy = time.perf_counter()
from omniloc.cli import build_parser
build_parser("locate")
t_cli = time.perf_counter()
import numba
t_numba = time.perf_counter()
from omniloc.io.files import read_frame_files
from omniloc.localize.estimate import estimate_pose
from omniloc.vision.detect import detect
from omniloc.world.model import default_world
t_import = time.perf_counter()
folder = sys.argv[1]
world = default_world()
rgb, depth, camera = read_frame_files(folder + "/rgb.png", folder + "/depth.npy", folder + "/camera.json")
t_read = time.perf_counter()
fix = estimate_pose(detect(rgb, depth, camera.K), world, camera)
t_first = time.perf_counter()
fix = estimate_pose(detect(rgb, depth, camera.K), world, camera)
t_second = time.perf_counter()
print(f"  numpy import              {t_numpy - t0:6.3f} s")
print(f"  omniloc.cli, locate parser{t_cli - t_numpy:6.3f} s")
print(f"  numba import              {t_numba - t_cli:6.3f} s")
print(f"  omniloc modules import    {t_import - t_numba:6.3f} s")
print(f"  read the frame files      {t_read - t_import:6.3f} s")
print(f"  first detect + estimate   {t_first - t_read:6.3f} s  (loads the cached kernels)")
print(f"  second detect + estimate  {t_second - t_first:6.3f} s  (the work)")
"""

PROFILE = r"""
import collections, gc, sys, threading, time
from numba.core import event
inclusive = collections.defaultdict(float)
state = threading.local()
collector = [0.0, 0, 0.0]  # seconds in Python's cycle collector, collections, start of the current one
def on_collect(phase, info):
    if phase == "start":
        collector[2] = time.perf_counter()
    else:
        collector[0] += time.perf_counter() - collector[2]
        collector[1] += 1
gc.callbacks.append(on_collect)
class Clock(event.Listener):
    def on_start(self, ev):
        state.stack = getattr(state, "stack", [])
        state.stack.append(time.perf_counter())
    def on_end(self, ev):
        t = state.stack.pop()
        if not state.stack:
            f = ev.data["dispatcher"].py_func
            inclusive[f"{f.__module__}.{f.__qualname__}"] += time.perf_counter() - t
event.register("numba:compile", Clock())
from omniloc import _warmup
for task in sys.argv[1:]:
    _warmup.run_task(task)
for name, seconds in sorted(inclusive.items(), key=lambda kv: -kv[1]):
    print(f"  {seconds:7.2f} s  {name}")
print(f"  {sum(inclusive.values()):7.2f} s  in all")
print(f"  {collector[0]:7.2f} s  of it in Python's cycle collector ({collector[1]} collections)")
"""


def startup(args, trees) -> None:
    print(f"omniloc start-up, medians of fresh processes ({os.cpu_count()} CPUs; a shared machine: expect noise; "
          f"load average {os.getloadavg()[0]:.1f})")
    with tempfile.TemporaryDirectory() as scratch:
        caches = {t: (args.cache or os.path.join(scratch, f"cache-{i}")) for i, t in enumerate(trees)}
        sim = ["simulate", "--target", TARGET]
        if args.cold_runs:
            _print("first run, empty cache (simulate)", timed(sim, dict.fromkeys(trees), args.cold_runs), notice=True)
        locate = {}
        for i, tree in enumerate(trees):
            whole_process(["compile"], caches[tree], tree)  # the warm runs' cache (nothing to do if it is full)
            locate[tree] = frame_files(os.path.join(scratch, f"frame-{i}"), caches[tree], tree)
        _print(f"warm simulate --target {TARGET}", timed(sim, caches, args.runs))
        _print("warm locate, one frame", timed(locate, caches, args.runs))
        if args.cold_runs:
            _print("omniloc compile, empty cache", timed(["compile"], dict.fromkeys(trees), args.cold_runs))
        if args.breakdown:
            for tree in trees:
                print(f"where a warm locate's time goes (one process){_label(tree, trees)}:")
                subprocess.run([sys.executable, "-c", BREAKDOWN, os.path.dirname(locate[tree][2])], check=True,
                               env=_env(caches[tree], tree), cwd=tree)
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", "pass"], check=True)
            print(f"  bare interpreter          {time.perf_counter() - t:6.3f} s (a process of its own)")


def profile(tasks, trees) -> None:
    for tree in trees:
        print(f"compile time per compiled entry point, empty cache, one process, tasks {', '.join(tasks)}"
              f"{_label(tree, trees)}:", flush=True)
        with tempfile.TemporaryDirectory() as cache:
            subprocess.run([sys.executable, "-c", PROFILE, *tasks], check=True, env=_env(cache, tree), cwd=tree)


def task_times(trees) -> None:
    sys.path.insert(0, trees[0])
    from omniloc import _warmup

    print("compile-ahead tasks, each alone in a fresh process with an empty cache:", flush=True)
    for task in _warmup.TASKS:
        for tree in trees:
            with tempfile.TemporaryDirectory() as cache:
                t = time.perf_counter()
                code = subprocess.run([sys.executable, "-m", "omniloc._warmup", task], env=_env(cache, tree),
                                      cwd=tree, stderr=subprocess.DEVNULL).returncode
                what = "" if code == 0 else " (not a task of this tree)"
                print(f"  {task + _label(tree, trees):24s} {time.perf_counter() - t:7.2f} s whole process{what}",
                      flush=True)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="warm runs of each command (default 5)")
    parser.add_argument("--cold-runs", type=int, default=5, help="empty-cache runs (default 5; 0 skips them)")
    parser.add_argument("--tree", action="append", metavar="PATH",
                        help="an omniloc source tree to time (repeat to compare trees, timed in turns; "
                             "default: this script's tree)")
    parser.add_argument("--breakdown", action="store_true", help="where a warm process's time goes")
    parser.add_argument("--profile", nargs="*", metavar="TASK",
                        help="compile time per entry point (default tasks: those of simulate)")
    parser.add_argument("--tasks", action="store_true", help="time each compile-ahead task alone")
    parser.add_argument("--no-startup", action="store_true", help="skip the start-up medians")
    parser.add_argument("--cache", metavar="DIR", help="numba cache of the warm runs (default: a new one per tree, "
                        "filled by omniloc compile first)")
    args = parser.parse_args(argv)
    trees = [os.path.abspath(t) for t in (args.tree or [ROOT])]
    for tree in trees:
        if not os.path.isfile(os.path.join(tree, "omniloc", "__init__.py")):
            parser.error(f"--tree: {tree} holds no omniloc/__init__.py")
    if len(set(trees)) != len(trees):
        parser.error("--tree: each tree once")
    for tree in trees:
        compile_bytecode(tree)
    if not args.no_startup:
        startup(args, trees)
    if args.profile is not None:
        sys.path.insert(0, trees[0])
        from omniloc import _warmup

        profile(args.profile or list(_warmup.COMMAND_TASKS["simulate"]), trees)
    if args.tasks:
        task_times(trees)


if __name__ == "__main__":
    main()
