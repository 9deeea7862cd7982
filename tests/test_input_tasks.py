"""The compile-ahead tasks a command's inputs add (a lens, ceiling objects, a map that reuses codes,
another method, harsh noise, the view check): which inputs add which, and that a command with such
inputs compiles nothing beyond its tasks, from an empty cache and after ``omniloc compile``."""

import json
import os
import subprocess
import sys
from dataclasses import replace

import pytest

import startup_runs
from omniloc import _warmup
from omniloc.world.model import default_world, load_world

EXAMPLES = startup_runs.ROOT / "examples"
LENS = (0.1, -0.2, 0.001, 0.001, 0.0)


def _tasks(command, **inputs):
    return set(_warmup.input_tasks(command, **inputs))


def test_a_plain_world_adds_nothing_so_simulate_compiles_only_what_it_uses():
    world = default_world()
    for command in _warmup.COMMAND_TASKS:
        assert _warmup.input_tasks(command, world=world) == ()
    assert _warmup.command_tasks("simulate", world=world, noise="realistic") == _warmup.COMMAND_TASKS["simulate"]
    # simulate localizes with method "best": the other methods are not in its tasks
    assert "localize-methods" not in _warmup.COMMAND_TASKS["simulate"]


def test_a_lens_adds_the_lens_detector_and_the_lens_renderer():
    world = replace(default_world(), camera=replace(default_world().camera, distortion=LENS))
    assert _tasks("simulate", world=world) == {"render-lens", "lens"}
    assert _tasks("render", world=world) == {"render-lens-threads"}
    assert _tasks("locate", world=default_world(), distortion=LENS) == {"lens"}  # camera.json's lens
    assert _tasks("detect", distortion=LENS) == {"lens"}
    assert _tasks("detect", distortion=(0.0,) * 5) == set()
    assert _tasks("survey", world=world) == {"lens"}


def test_a_lens_rendered_but_not_assumed_adds_the_renderer_and_the_outlier_search():
    plain = default_world()
    assert _tasks("evaluate", world=plain, render_distortion=LENS) == {"render-lens", "associate"}
    assert _tasks("render", world=plain, render_distortion=LENS) == {"render-lens-threads"}
    # --render-distortion 0,0,0,0,0 on a lens world: a pinhole rendered, the lens assumed
    world = replace(plain, camera=replace(plain.camera, distortion=LENS))
    assert _tasks("simulate", world=world, render_distortion=(0.0,) * 5) == {"lens", "associate"}


def test_ceiling_objects_add_the_lens_renderer():
    clutter = load_world(EXAMPLES / "clutter.toml")
    assert clutter.objects
    assert _tasks("simulate", world=clutter) == {"render-lens"}
    assert _tasks("render", world=clutter) == {"render-lens-threads"}
    assert _tasks("locate", world=clutter) == set()  # it renders nothing


def test_a_map_that_reuses_codes_adds_the_association():
    warehouse = load_world(EXAMPLES / "warehouse.toml")
    codes = [b.code for b in warehouse.beacons]
    assert len(codes) > len(set(codes))
    for command in ("simulate", "locate", "survey", "evaluate", "sweep"):
        assert _tasks(command, world=warehouse) == {"associate"}
    assert _tasks("simulate", world=default_world(), map_world=warehouse) == {"associate"}  # --map
    assert _tasks("render", world=warehouse) == set()
    assert _tasks("locate", world=_warmup.reused_codes_world()) == {"associate"}


def test_options_that_add_tasks():
    world = default_world()
    assert _tasks("locate", world=world, method="lsq") == {"localize-methods"}
    assert _tasks("evaluate", world=world, method="paper") == {"localize-methods"}
    assert _tasks("locate", world=world, method="pose") == set()  # "best" is "pose"
    assert _tasks("simulate", world=world, noise="harsh") == {"render-harsh"}
    assert _tasks("world", views=True) == {"uniqueness"} and _tasks("world") == set()
    assert _tasks("locate", world=world, ekf=True) == {"track"} and "track" not in _warmup.COMMAND_TASKS["locate"]
    assert "uniqueness" in _warmup.COMMAND_TASKS["layout"]


def test_every_task_is_some_command_s_and_omniloc_compile_runs_them_all():
    used = set()
    for tasks in _warmup.COMMAND_TASKS.values():
        used |= set(tasks)
    lens = replace(default_world(), camera=replace(default_world().camera, distortion=LENS))
    for command in _warmup.COMMAND_TASKS:
        used |= set(_warmup.input_tasks(command, world=_warmup.reused_codes_world(), distortion=LENS,
                                        method="lsq", noise="harsh", views=True, ekf=True))
        used |= set(_warmup.input_tasks(command, world=lens))
    assert used == set(_warmup.TASKS)


def test_tasks_that_share_kernels_run_in_one_process_the_shared_one_first():
    parts = _warmup._split(list(_warmup.TASKS), 2)
    assert sorted(t for p in parts for t in p) == sorted(_warmup.TASKS)
    for task, first in _warmup.SHARES.items():
        part = next(p for p in parts if task in p)
        assert first in part and part.index(first) < part.index(task)
    assert _warmup._split(["localize-methods"], 2) == [["localize-methods"], []]  # alone when alone
    assert _warmup._split(["localize-methods", "vision", "localize"], 2) == [["vision"], ["localize",
                                                                                          "localize-methods"]]


def test_the_reused_codes_world_puts_every_code_twice_never_in_view_together():
    import math

    from omniloc.world.model import code_reuse_spacing

    world = _warmup.reused_codes_world()
    codes = [b.code for b in world.beacons]
    assert len(codes) == 2 * len(set(codes))
    spacing = code_reuse_spacing(world.room, world.camera)
    for code in set(codes):
        a, b = (x for x in world.beacons if x.code == code)
        assert math.hypot(a.x - b.x, a.y - b.y) > spacing + a.outer_radius


@pytest.fixture(scope="module")
def input_runs(tmp_path_factory):
    """The commands of ``startup_runs.INPUT_COMMANDS`` from an empty cache: the session warm-up's
    record, or run here when the warm-up found simulate's kernels compiled already."""
    runs = startup_runs.input_runs()
    if not runs:
        folder = tmp_path_factory.mktemp("input-runs")
        runs = startup_runs.run_input_commands(folder / "cache", folder)
    return runs


@pytest.mark.parametrize("command, tasks", [
    ("render", {"render-threads", "render-lens-threads", "render-harsh"}),
    ("locate", {"lens", "associate", "localize-methods", "track"}),
    ("simulate", {"render-lens", "render-harsh", "lens", "associate"}),
    ("layout", {"world", "uniqueness"}),
])
def test_from_an_empty_cache_a_command_compiles_nothing_beyond_its_tasks(input_runs, command, tasks):
    run = input_runs[command]
    # simulate's 2 s end before the target: exit status 1 says so (a result, not an error)
    assert run["status"] == (1 if command == "simulate" else 0), run["stderr"]
    assert tasks <= set(run["tasks"])
    assert run["compiled"] == [], f"{command} compiled {run['compiled']} beyond its tasks {run['tasks']}"


def test_after_omniloc_compile_the_lens_and_reused_codes_commands_compile_nothing(tmp_path):
    from omniloc import _cache

    assert _warmup.missing_tasks(_warmup.TASKS) == []  # the session's warm-up: what omniloc compile does
    world = startup_runs.lens_reused_world(tmp_path)
    frame = tmp_path / "frame"
    # no cold path: every kernel the commands use comes from the cache the tasks filled
    env = dict(os.environ, PYTHONPATH=str(startup_runs.ROOT), OMNILOC_NO_PRECOMPILE="1",
               NUMBA_CACHE_DIR=os.path.dirname(_cache.cache_root()))
    for argv in (["render", "--pose", "0.2,0.1,20", "--world", world, "--out", str(frame)],
                 ["locate", "--rgb", str(frame / "rgb.png"), "--depth", str(frame / "depth.npy"), "--camera",
                  str(frame / "camera.json"), "--world", world, "--method", "paper"],
                 ["detect", "--rgb", str(frame / "rgb.png"), "--depth", str(frame / "depth.npy"), "--camera",
                  str(frame / "camera.json")]):
        result = tmp_path / "compiles.json"
        out = subprocess.run([sys.executable, "-c", startup_runs._LISTEN, str(result), *argv], env=env,
                             capture_output=True, text=True, timeout=600, cwd=tmp_path)
        assert out.returncode == 0, out.stderr
        run = json.loads(result.read_text())
        assert run["status"] == 0 and run["compiled"] == [], (argv[0], run)
