"""Every command I/O on worlds of 2, 3, 4, 5 rings and mixed ring counts, and the example worlds.

The worlds are small, so each command runs in a second or two once compiled.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from omniloc.cli import main
from omniloc.world.layout import tiled_world
from omniloc.world.model import Beacon, Room, World, default_world, load_world, world_to_toml

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _two_rings() -> World:
    codes = ["12", "13", "21", "23", "31", "32"]
    xy = [(-1.0, -0.6), (0.0, -0.6), (1.0, -0.6), (-1.0, 0.6), (0.0, 0.6), (1.0, 0.6)]
    return World(room=Room(3.2, 2.4, 2.6), beacons=tuple(Beacon(c, x, y, (0.2, 0.1)) for c, (x, y) in zip(codes, xy)))


def _mixed() -> World:
    """The default corridor with a third of its beacons two-ring and a third four-ring."""
    two, four = iter(["12", "13", "21", "23"]), iter(["1212", "1313", "2121", "2323"])
    beacons = []
    for i, b in enumerate(default_world().beacons):
        if i % 3 == 0:
            beacons.append(Beacon(next(two), b.x, b.y, (0.2, 0.1)))
        elif i % 3 == 1:
            beacons.append(Beacon(next(four), b.x, b.y, (0.2, 0.15, 0.1, 0.05)))
        else:
            beacons.append(b)
    return World(room=default_world().room, beacons=tuple(beacons))


WORLDS = {
    "rings2": _two_rings,
    "rings3": default_world,
    "rings4": lambda: tiled_world(Room(5.0, 4.0, 3.0), 1.0, 4, seed=1),
    "rings5": lambda: tiled_world(Room(6.0, 4.0, 3.0), 1.0, 5, seed=1),
    "mixed": _mixed,
}


@pytest.fixture(params=sorted(WORLDS))
def world_file(request, tmp_path):
    world = WORLDS[request.param]()
    path = tmp_path / f"{request.param}.toml"
    path.write_text(world_to_toml(world))
    return world, path


def test_world_command_reports_coverage(world_file, capsys):
    world, path = world_file
    assert main(["world", "--world", str(path), "--json", "-", "--step", "0.5", "--headings", "4"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["beacons"]) == len(world.beacons)
    assert data["coverage"]["min_visible"] >= 1


def test_simulate_reaches_a_target(world_file, capsys):
    world, path = world_file
    target = (0.4, 0.3, 20.0)
    code = main(["simulate", "--world", str(path), "--target", ",".join(map(str, target)), "--noise", "none",
                 "--json", "-", "--max-time", "40", "--camera-rate", "10"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0, out.get("reason")
    assert out["reached"] and out["fixes"] == out["frames"] > 0
    assert math.hypot(out["final"]["true"]["x"] - target[0], out["final"]["true"]["y"] - target[1]) < 0.01


def test_evaluate_finds_every_ring_count(world_file, capsys):
    world, path = world_file
    code = main(["evaluate", "--world", str(path), "--grid", "1.0", "--headings", "2", "--noise", "none",
                 "--workers", "1", "--json", "-"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["fix_rate"] > 0.6  # the two-ring room's corners see one beacon
    assert out["position_max_m"] < 0.001


@pytest.mark.parametrize("name", ["office", "corridor", "hall"])
def test_examples_load_and_localize(name, capsys):
    path = EXAMPLES / f"{name}.toml"
    world = load_world(path)
    assert len(world.beacons) >= 12
    assert main(["evaluate", "--world", str(path), "--grid", "1.5", "--headings", "2", "--noise", "none",
                 "--workers", "1", "--json", "-"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["fix_rate"] > 0.9


def test_example_files_are_what_the_script_writes():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_examples", EXAMPLES / "make_examples.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name, make in module.EXAMPLES.items():
        if name == "warehouse":  # benchmarks/bench_scale.py --examples checks the large one
            continue
        assert (EXAMPLES / f"{name}.toml").read_text() == world_to_toml(make()), name


def test_world_views_reports_ambiguity(tmp_path, capsys):
    periodic = tmp_path / "periodic.toml"
    periodic.write_text(world_to_toml(tiled_world(Room(24.0, 12.0, 3.0), 1.25, 5)))
    assert main(["world", "--world", str(periodic), "--views", "--step", "0.5", "--headings", "4", "--json", "-"]) == 0
    views = json.loads(capsys.readouterr().out)["views"]
    assert not views["unique"] and views["ambiguous_poses"] > 0
    assert main(["world", "--world", str(EXAMPLES / "hall.toml"), "--views", "--step", "0.5", "--headings", "4"]) == 0
    assert "every one identifies its pose" in capsys.readouterr().out
