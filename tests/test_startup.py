"""What a command does about compiling: the notice, ``omniloc compile``, compile time kept out of a
run's own time, and the same results whether the kernels were compiled fresh or loaded."""

import gc
import io
import json
import os
import subprocess
import sys

import numba
import numpy as np
import pytest

import startup_runs
from omniloc import _compile, _warmup
from omniloc.cli import main

_compile.install()  # omniloc._jit does this when the first kernel module is imported


def test_a_fresh_and_a_warm_cache_give_the_same_json(tmp_path):
    fresh = startup_runs.fresh_run()
    if not fresh:  # neither this session's warm-up nor an earlier session made one from these sources
        fresh = startup_runs.run_simulate(tmp_path / "cache")
        startup_runs.keep_fresh_run(fresh, tmp_path)
    lines = fresh["stderr"].splitlines()
    assert lines and lines[0].startswith("omniloc simulate: compiling omniloc's kernels for this CPU, once: about ")
    warm = startup_runs.run_simulate(fresh["cache_dir"])
    assert "compiling" not in warm["stderr"]
    a, b = fresh["json"], warm["json"]
    assert a["compile_time_s"] > 0 and b["compile_time_s"] == 0
    for key in startup_runs.TIMING_FIELDS:
        a.pop(key), b.pop(key)
    assert a == b and a["reached"]


def _fresh_kernel():
    @numba.njit(cache=False)
    def twice(x):
        return 2 * x

    return twice


def test_compile_seconds_count_compiles_only():
    kernel = _fresh_kernel()
    s0, n0 = _compile.seconds(), _compile.compiles()
    assert kernel(2.0) == 4.0
    s1, n1 = _compile.seconds(), _compile.compiles()
    assert n1 == n0 + 1 and s1 > s0
    assert kernel(3.0) == 6.0  # compiled already: nothing counted
    assert (_compile.seconds(), _compile.compiles()) == (s1, n1)
    assert not _compile.active()


@pytest.mark.parametrize("before", [(700, 10, 10), (90_000, 5, 30)])
def test_the_cycle_collector_runs_less_often_while_numba_compiles(before):
    from numba.core import event

    seen = []

    class During(event.Listener):  # registered after _compile's, so it sees what that one set
        def on_start(self, ev):
            seen.append(gc.get_threshold())

        def on_end(self, ev):
            pass

    listener = During()
    saved = gc.get_threshold()
    gc.set_threshold(*before)
    event.register("numba:compile", listener)
    try:
        assert _fresh_kernel()(2) == 4
        after = gc.get_threshold()
    finally:
        event.unregister("numba:compile", listener)
        gc.set_threshold(*saved)
    # each threshold at least the compile one, none lowered from what was set; put back after
    assert seen == [tuple(max(a, b) for a, b in zip(_compile.COMPILE_GC_THRESHOLD, before))]
    assert after == before


def test_the_notice_shows_once_when_a_compile_starts():
    stream = io.StringIO()
    notice = _compile.Notice("omniloc simulate", 41.6, stream=stream)
    assert notice.progress is False  # not a terminal
    _compile.watch(notice)
    try:
        _fresh_kernel()(1)
        _fresh_kernel()(1)
    finally:
        _compile.watch(None)
    assert stream.getvalue() == "omniloc simulate: compiling omniloc's kernels for this CPU, once: about 42 s\n"


def test_the_progress_line_counts_on_a_terminal():
    stream = io.StringIO()
    notice = _compile.Notice("omniloc locate", 5, stream=stream, progress=True)
    notice.start()
    notice.stop("done")
    text = stream.getvalue()
    assert text.startswith("omniloc locate: compiling omniloc's kernels for this CPU, once: about 5 s\n")
    assert "\r  | compiling:    0 s of about 5 s" in text
    assert text.endswith("\r\x1b[K  done\n")


def test_omniloc_compile_loads_what_is_compiled(capsys):
    assert main(["compile", "--tasks", "control,world", "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "loaded (already compiled) 2 kernel groups" in out
    assert _warmup.missing_tasks(_warmup.TASKS) == []


@pytest.mark.parametrize("argv, message", [
    (["compile", "--jobs", "0"], "--jobs: expected a whole number of processes from 1 to 64, got '0'"),
    (["compile", "--tasks", "vision,nope"], "--tasks: expected names from vision, vision-depth, render"),
])
def test_omniloc_compile_rejects_bad_options(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_python_m_omniloc_compile():
    out = subprocess.run([sys.executable, "-m", "omniloc", "compile", "--tasks", "control"], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "omniloc compile: loaded (already compiled) 1 kernel groups in" in out.stdout


def test_tasks_split_longest_first_between_processes(monkeypatch):
    monkeypatch.setattr(_warmup, "TASKS", {"vision": 11.0, "vision-depth": 8.5, "render": 8.0, "localize": 7.0,
                                           "control": 1.0})
    parts = _warmup._split(["control", "vision", "render", "localize", "vision-depth"], 2)
    # longest first, each to the process with the least so far: 11 | 8.5, then 8 and 7 to the lighter
    assert parts == [["vision", "localize"], ["vision-depth", "render", "control"]]
    assert _warmup.estimate_s(["vision", "render", "localize", "vision-depth", "control"]) == 18.0
    assert _warmup.estimate_s(["vision", "control"]) == 11.0
    assert _warmup.estimate_s([]) == 0.0
    with pytest.raises(ValueError, match="task: expected one of"):
        _warmup.run_tasks(["nope"])


@pytest.mark.parametrize("writable_depth", [False, True])
def test_the_drawn_frame_shows_the_beacons_the_detections_say(writable_depth):
    from omniloc.vision.detect import detect

    rgb, depth, K = _warmup.frame(writable_depth)
    assert rgb.flags.writeable is False and depth.flags.writeable is writable_depth
    assert rgb.dtype == np.uint8 and depth.dtype == np.float32
    exact, world, camera = _warmup.detections()
    found = detect(rgb, depth, K)
    assert sorted(d.code for d in found) == sorted(d.code for d in exact) and len(found) >= 3
    for d in found:
        e = next(x for x in exact if x.code == d.code)
        assert abs(d.u - e.u) < 0.5 and abs(d.v - e.v) < 0.5
        assert abs(d.range_m - e.range_m) < 0.01


def test_every_command_that_compiles_names_its_tasks():
    from omniloc.cli import _COMMANDS

    assert set(_warmup.COMMAND_TASKS) <= set(_COMMANDS)
    for tasks in _warmup.COMMAND_TASKS.values():
        assert set(tasks) <= set(_warmup.TASKS)


def _prepare_in_fresh_process(cache_dir, command: str):
    code = (f"from omniloc import _warmup; seconds = _warmup.prepare({command!r}, 'omniloc {command}'); "
            f"print(seconds > 0, _warmup.missing_tasks(_warmup.COMMAND_TASKS[{command!r}]))")
    env = {k: v for k, v in os.environ.items() if k != "OMNILOC_QUIET_COMPILE"}
    env.update(NUMBA_CACHE_DIR=str(cache_dir), PYTHONPATH=str(startup_runs.ROOT))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip(), out.stderr


def test_the_cold_path_says_so_first_and_compiles_what_the_command_uses(tmp_path):
    out, err = _prepare_in_fresh_process(tmp_path, "world")
    assert err == f"omniloc world: compiling omniloc's kernels for this CPU, once: about " \
                  f"{round(_warmup.TASKS['world'])} s\n"
    assert out == "True []"
    names = {p.name.rsplit("-", 1)[0] for p in next(tmp_path.iterdir()).iterdir()}
    assert "omniloc.world.coverage" in names and "task-world" in names  # its kernels, and its marker
    assert not any(n.startswith(("omniloc.vision", "omniloc.render")) for n in names)  # only what it uses
    out, err = _prepare_in_fresh_process(tmp_path, "world")  # now warm: silent, nothing to do
    assert (out, err) == ("False []", "")


@pytest.mark.parametrize("argv", [
    ["simulate", "--target", "100,0,0"],
    ["locate", "--rgb", "missing.png", "--depth", "missing.npy", "--camera", "missing.json"],
    ["render", "--pose=-100,0,0", "--out", "out"],
])
def test_bad_input_on_a_cold_cache_is_reported_at_once_without_compiling(tmp_path, argv):
    env = {k: v for k, v in os.environ.items() if k not in ("OMNILOC_QUIET_COMPILE", "OMNILOC_NO_PRECOMPILE")}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "empty cache")
    out = subprocess.run([sys.executable, "-m", "omniloc", *argv], env=env, capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0] and "compiling" not in out.stderr, out.stderr
    cache = tmp_path / "empty cache"
    assert not cache.exists() or not any(cache.rglob("*.nbi"))  # nothing was compiled


# Runs the command line in a fresh process and prints the exit status and every module it imported.
_MODULES_OF = ("import json, sys\n"
               "from omniloc.cli import main\n"
               "status = main(sys.argv[1:])\n"
               "print(json.dumps({'status': status, 'modules': sorted(sys.modules)}))\n")


def _modules_of(argv, cwd) -> set:
    env = dict(os.environ, PYTHONPATH=str(startup_runs.ROOT))
    out = subprocess.run([sys.executable, "-c", _MODULES_OF, *argv], env=env, capture_output=True, text=True,
                         cwd=cwd, timeout=600)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout.strip().splitlines()[-1])
    assert data["status"] == 0, out.stdout
    return set(data["modules"])


def _under(modules, *packages) -> list:
    return sorted(m for m in modules if any(m == p or m.startswith(p + ".") for p in packages))


def test_import_omniloc_and_the_parser_import_no_numba_and_no_kernels():
    code = ("import json, sys, omniloc, omniloc.cli\n"
            "bare = sorted(sys.modules)\n"
            "omniloc.cli.build_parser('')\n"  # omniloc --help
            "top = sorted(sys.modules)\n"
            "omniloc.cli.build_parser('locate')\n"
            "print(json.dumps([bare, top, sorted(sys.modules)]))")
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONPATH=str(startup_runs.ROOT)),
                         capture_output=True, text=True, timeout=300, check=True)
    bare, top, locate = (set(m) for m in json.loads(out.stdout))
    assert _under(bare, "numpy", "numba", "scipy", "matplotlib") == []
    assert _under(bare, "omniloc") == ["omniloc", "omniloc.cli", "omniloc.errors"]
    for modules in (top, locate):  # no compiler, no plotting, no kernel module
        assert _under(modules, "numba", "llvmlite", "scipy", "matplotlib", "PIL", "tqdm") == []
        assert [m for m in _under(modules, "omniloc") if m.rsplit(".", 1)[-1].startswith("_kernels")] == []


#: Runs ``omniloc ARGS...`` up to its cold path, then prints whether numba was imported by then.
_AT_COLD_PATH = """
import os, sys
from omniloc import _warmup
from omniloc.cli import main
def at_cold_path(*args, **kwargs):
    print("numba imported" if "numba" in sys.modules else "numba not imported", flush=True)
    os._exit(0)
_warmup.prepare = at_cold_path
main(sys.argv[1:])
print("no cold path")
"""


def test_the_compile_notice_comes_before_numba_is_imported(tmp_path):
    # numba's import takes about a third of a second, so a command checks its inputs and reaches its
    # cold path (which prints the notice) with none of its kernel modules imported
    frame = tmp_path / "frame"
    assert main(["render", "--pose", "1.2,0.4,30", "--out", str(frame)]) == 0
    files = ["--rgb", str(frame / "rgb.png"), "--depth", str(frame / "depth.npy"), "--camera", str(frame / "camera.json")]
    commands = [["simulate", "--target", "3,1,-11.6"], ["render", "--pose", "1,1,0", "--out", str(tmp_path / "out")],
                ["detect", *files], ["locate", *files], ["evaluate", "--grid", "2.0"], ["sweep", "hfov", "60", "70"],
                ["world", "--views"], ["layout", "--room", "5,3,3", "--out", str(tmp_path / "layout.toml")]]
    env = dict(os.environ, PYTHONPATH=str(startup_runs.ROOT))
    for argv in commands:
        out = subprocess.run([sys.executable, "-c", _AT_COLD_PATH, *argv], env=env, capture_output=True, text=True,
                             cwd=tmp_path, timeout=300)
        assert (argv[0], out.stdout.strip()) == (argv[0], "numba not imported"), out.stderr


def test_locate_one_frame_imports_neither_the_renderer_nor_plotting(tmp_path):
    frame = tmp_path / "frame"
    assert main(["render", "--pose", "1.2,0.4,30", "--out", str(frame)]) == 0
    modules = _modules_of(["locate", "--rgb", str(frame / "rgb.png"), "--depth", str(frame / "depth.npy"),
                           "--camera", str(frame / "camera.json")], tmp_path)
    assert "omniloc.vision.detect" in modules and "omniloc.localize.estimate" in modules
    assert _under(modules, "omniloc.render", "omniloc.sim", "omniloc.control", "omniloc.deploy", "omniloc.io.plots",
                  "matplotlib", "tqdm", "scipy.optimize", "scipy.spatial") == []
    assert "scipy.linalg" not in modules  # numba's BLAS check is given scipy.linalg.cython_blas alone (omniloc._jit)


def test_simulate_without_a_plot_imports_no_plotting(tmp_path):
    modules = _modules_of(["simulate", "--target", "0.3,0,0", "--noise", "none", "--json", str(tmp_path / "r.json")],
                          tmp_path)
    assert "omniloc.sim.simulation" in modules and "omniloc.vision.detect" in modules
    assert _under(modules, "matplotlib", "omniloc.io.plots", "omniloc.world.layout", "tqdm",
                  "scipy.optimize") == []
    assert "scipy.linalg" not in modules
