"""Compile time and start-up of the ``omniloc`` command, each a median of fresh processes.

Prints
- ``omniloc simulate --target 3,1,-11.6`` with an empty numba cache (the whole process:
  what a new user waits for after ``pip install``);
- the same with a warm cache, and ``omniloc locate`` on one frame with a warm cache;
- ``omniloc compile`` with an empty cache;
- with ``--breakdown``: where a warm process's time goes (interpreter and imports, loading
  the cached kernels, the work);
- with ``--profile``: the compile time of each compiled entry point (kernels that Python
  calls), one process, empty cache, callees counted in their first caller;
- with ``--tasks``: each compile-ahead task of ``omniloc._warmup`` alone, empty cache.

The machine is shared: expect noise from other processes, and compare numbers from one run.
Each line gives the wall time and the CPU time (user + system, the process and its children):
on a busy machine the CPU time is the steadier of the two.

Run: ``python benchmarks/bench_startup.py [--runs 5] [--cold-runs 5] [--breakdown] [--profile] [--tasks]``.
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


def _env(cache: str | None) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    return env


#: CPU seconds (user + system) of the last :func:`whole_process` and its children, and the
#: seconds from its start to its first line on stderr (None: it printed none).
LAST_CPU = [0.0]
LAST_FIRST_LINE = [None]


def whole_process(args, cache: str | None) -> float:
    """Wall time of ``python -m omniloc ARGS`` in a fresh process [s] (its CPU time in ``LAST_CPU``)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "omniloc", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=_env(cache), cwd=ROOT)
    first = proc.stderr.readline()
    LAST_FIRST_LINE[0] = time.perf_counter() - t if first else None
    proc.stderr.read()
    if proc.wait() != 0:
        raise RuntimeError(f"omniloc {' '.join(args)} failed: {first.decode(errors='replace')}")
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    LAST_CPU[0] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall


#: Seconds to the first stderr line (the compile notice) of the last empty-cache runs of :func:`timed`.
TIMES_TO_NOTICE: list = []


def timed(args, cache: str | None, runs: int) -> tuple[list[float], list[float]]:
    """Wall and CPU times of ``runs`` fresh processes (``cache`` None: a new empty cache each)."""
    walls, cpus = [], []
    TIMES_TO_NOTICE.clear()
    for _ in range(runs):
        if cache is None:
            with tempfile.TemporaryDirectory() as empty:
                walls.append(whole_process(args, empty))
                if LAST_FIRST_LINE[0] is not None:
                    TIMES_TO_NOTICE.append(LAST_FIRST_LINE[0])
        else:
            walls.append(whole_process(args, cache))
        cpus.append(LAST_CPU[0])
    return walls, cpus


def frame_files(folder: str, cache: str | None) -> list[str]:
    """Render one frame into ``folder``; the ``locate`` arguments that read it."""
    subprocess.run([sys.executable, "-m", "omniloc", "render", "--pose", "1.2,0.4,30", "--noise", "realistic",
                    "--out", folder], check=True, stdout=subprocess.DEVNULL, env=_env(cache), cwd=ROOT)
    return ["locate", "--rgb", os.path.join(folder, "rgb.png"), "--depth", os.path.join(folder, "depth.npy"),
            "--camera", os.path.join(folder, "camera.json")]


def _line(name: str, times: tuple[list[float], list[float]]) -> str:
    walls, cpus = times
    return (f"{name:40s} median {statistics.median(walls):7.2f} s wall, {statistics.median(cpus):7.2f} s CPU "
            f"(runs: {', '.join(f'{t:.2f}' for t in walls)})")


BREAKDOWN = r"""
import sys, time
t0 = time.perf_counter()
import numba, numpy
t_numba = time.perf_counter()
from omniloc.cli import build_parser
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
print(f"  numba + numpy import      {t_numba - t0:6.3f} s")
print(f"  omniloc modules import    {t_import - t_numba:6.3f} s")
print(f"  read the frame files      {t_read - t_import:6.3f} s")
print(f"  first detect + estimate   {t_first - t_read:6.3f} s  (loads the cached kernels)")
print(f"  second detect + estimate  {t_second - t_first:6.3f} s  (the work)")
"""

PROFILE = r"""
import collections, sys, threading, time
from numba.core import event
inclusive = collections.defaultdict(float)
state = threading.local()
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
"""


def startup(args) -> None:
    print(f"omniloc start-up, medians of fresh processes ({os.cpu_count()} CPUs; a shared machine: expect noise)")
    with tempfile.TemporaryDirectory() as own, tempfile.TemporaryDirectory() as folder:
        cache = own if args.cache is None else args.cache
        sim = ["simulate", "--target", TARGET]
        if args.cold_runs:
            print(_line("first run, empty cache (simulate)", timed(sim, None, args.cold_runs)), flush=True)
            if TIMES_TO_NOTICE:
                print(f"{'  its compile notice came after':40s} median {statistics.median(TIMES_TO_NOTICE):7.2f} s",
                      flush=True)
        whole_process(["compile"], cache)  # the warm runs' cache: compiled once (nothing to do if it is)
        locate = frame_files(folder, cache)
        print(_line("warm simulate --target 3,1,-11.6", timed(sim, cache, args.runs)), flush=True)
        print(_line("warm locate, one frame", timed(locate, cache, args.runs)), flush=True)
        if args.cold_runs:
            print(_line("omniloc compile, empty cache", timed(["compile"], None, args.cold_runs)), flush=True)
        if args.breakdown:
            print("where a warm locate's time goes (one process):")
            subprocess.run([sys.executable, "-c", BREAKDOWN, folder], check=True, env=_env(cache), cwd=ROOT)
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", "pass"], check=True)
            print(f"  bare interpreter          {time.perf_counter() - t:6.3f} s (a process of its own)")


def profile(tasks) -> None:
    print(f"compile time per compiled entry point, empty cache, one process, tasks {', '.join(tasks)}:", flush=True)
    with tempfile.TemporaryDirectory() as cache:
        subprocess.run([sys.executable, "-c", PROFILE, *tasks], check=True, env=_env(cache), cwd=ROOT)


def task_times() -> None:
    from omniloc import _warmup

    print("compile-ahead tasks, each alone in a fresh process with an empty cache:", flush=True)
    for task in _warmup.TASKS:
        with tempfile.TemporaryDirectory() as cache:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "omniloc._warmup", task], check=True, env=_env(cache), cwd=ROOT)
            print(f"  {task:16s} {time.perf_counter() - t:7.2f} s (whole process; _warmup.TASKS says "
                  f"{_warmup.TASKS[task]:g} s)", flush=True)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="warm runs of each command (default 5)")
    parser.add_argument("--cold-runs", type=int, default=5, help="empty-cache runs (default 5; 0 skips them)")
    parser.add_argument("--breakdown", action="store_true", help="where a warm process's time goes")
    parser.add_argument("--profile", nargs="*", metavar="TASK",
                        help="compile time per entry point (default tasks: those of simulate)")
    parser.add_argument("--tasks", action="store_true", help="time each compile-ahead task alone")
    parser.add_argument("--no-startup", action="store_true", help="skip the start-up medians")
    parser.add_argument("--cache", metavar="DIR", help="numba cache of the warm runs (default: a new one, "
                        "filled by omniloc compile first)")
    args = parser.parse_args(argv)
    if not args.no_startup:
        startup(args)
    if args.profile is not None:
        from omniloc import _warmup

        profile(args.profile or list(_warmup.COMMAND_TASKS["simulate"]))
    if args.tasks:
        task_times()


if __name__ == "__main__":
    main()
