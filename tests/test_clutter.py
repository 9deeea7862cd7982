"""Ceiling clutter: [[objects]] in world files, validated, printed, and rendered in RGB and depth."""

from __future__ import annotations

import json
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from omniloc.cli import main
from omniloc.render import Camera, render
from omniloc.world.model import (Beacon, CameraParams, CeilingObject, World, WorldError, default_world,
                                 load_world, world_from_dict, world_to_dict, world_to_toml)

from reference_render import reference_render_np

WORLD = default_world()
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "clutter.toml"
BASE = {"room": {"length": 8.0, "width": 3.0, "height": 4.0}, "beacons": [{"code": "121", "x": 0.0, "y": 0.0}]}

CLUTTER = (
    CeilingObject("lamp", 0.45, 0.3, (0.5, 0.2), angle_deg=20.0),
    CeilingObject("pipe", 0.0, 0.12, (6.0, 0.08), angle_deg=5.0),  # crosses the beacon at the origin
    CeilingObject("duct", -0.55, 0.0, (0.2, 2.0, 0.15), angle_deg=-10.0),
    CeilingObject("poster", 0.6, -0.45, (0.3,), shape="disk", colour=(200, 30, 200)),
    CeilingObject("sign", -0.3, -0.5, (0.3, 0.12), angle_deg=30.0, colour=(20, 150, 60)),
)


def clutter_world(width=96, height=72, hfov=40.0, lens=(0.0,) * 5):
    beacons = (Beacon("213", 0.0, 0.0), Beacon("321", 0.7, 0.45), Beacon("12", -0.6, -0.4, (0.2, 0.1)))
    return World(room=WORLD.room, beacons=beacons, camera=CameraParams(width, height, hfov, 0.10, distortion=lens),
                 objects=CLUTTER)


# --------------------------------------------------------------------------- world files


def test_objects_round_trip_through_toml_and_json():
    world = clutter_world()
    assert world_from_dict(tomllib.loads(world_to_toml(world))) == world
    assert world_from_dict(json.loads(json.dumps(world_to_dict(world)))) == world
    d = world_to_dict(world)["objects"][1]
    assert d == {"kind": "pipe", "shape": "cylinder", "x": 0.0, "y": 0.12, "size": [6.0, 0.08], "angle_deg": 5.0,
                 "colour": [150, 150, 150], "drop": 0.3}
    assert "objects" not in world_to_dict(WORLD)  # a world without clutter prints as before


def test_defaults_per_kind():
    lamp = CeilingObject("lamp", 0.0, 0.0, (0.6, 0.3))
    assert (lamp.shape, lamp.colour, lamp.drop) == ("rect", (255, 255, 255), 0.03)
    assert CeilingObject("pipe", 0.0, 0.0, (3.0, 0.1)).shape == "cylinder"
    assert CeilingObject("poster", 0.0, 0.0, (0.5,), shape="disk").drop == 0.0


@pytest.mark.parametrize("obj, message", [
    ({"kind": "chandelier", "x": 0.0, "y": 0.0, "size": [1.0, 1.0]}, r"objects\[0\].kind: 'chandelier' is not"),
    ({"kind": "lamp", "x": 0.0, "y": 0.0, "size": [1.0]}, r"objects\[0\].size: a rect takes \[length, width\]"),
    ({"kind": "lamp", "x": 0.0, "y": 0.0, "size": [1.0, -1.0]}, r"objects\[0\].size: must be > 0"),
    ({"kind": "lamp", "shape": "cylinder", "x": 0.0, "y": 0.0, "size": [1.0, 1.0]}, r"objects\[0\].shape: a lamp may be rect or"),
    ({"kind": "poster", "x": 0.0, "y": 0.0, "size": [1.0, 1.0], "colour": [300, 0, 0]}, r"objects\[0\].colour: expected \[r, g, b\]"),
    ({"kind": "pipe", "x": 0.0, "y": 0.0, "size": [3.0, 0.2], "drop": 0.1}, r"objects\[0\].drop: .*thickness \(0.2 m\)"),
    ({"kind": "lamp", "x": 0.0, "y": 0.0, "size": [1.0, 1.0], "drop": "low"}, r"objects\[0\].drop: expected a number"),
    ({"kind": "lamp", "x": 9.0, "y": 0.0, "size": [1.0, 1.0]}, r"objects\[0\] \(lamp\): centre \(9.0, 0.0\) is outside"),
    ({"kind": "sign", "x": 0.0, "y": 0.0, "size": [1.0, 1.0], "drop": 3.95}, r"objects\[0\].drop: .* not above the camera"),
    ({"kind": "lamp", "x": 0.0, "y": 0.0, "size": [1.0, 1.0], "glow": 2}, r"objects\[0\].glow: unknown key"),
    ({"kind": "lamp", "x": 0.0, "y": 0.0}, r"objects\[0\].size: missing"),
    ({"kind": "lamp", "x": 0.0, "y": 0.0, "size": 1.0}, r"objects\[0\].size: expected a list"),
])
def test_bad_objects_name_the_file_key_and_value(obj, message):
    with pytest.raises(WorldError, match=f"^w.toml: {message}"):
        world_from_dict({**BASE, "objects": [obj]}, source="w.toml")


def test_example_world_loads_and_world_command_prints_objects(capsys):
    world = load_world(EXAMPLE)
    assert {o.kind for o in world.objects} == {"lamp", "poster", "sign", "pipe", "duct"}
    assert main(["world", "--world", str(EXAMPLE), "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["objects"]) == len(world.objects) and data["objects"][0]["kind"] == "lamp"


def test_cli_rejects_a_bad_object_with_one_line(tmp_path, capsys):
    text = EXAMPLE.read_text().replace('kind = "duct"', 'kind = "ductt"')
    (tmp_path / "bad.toml").write_text(text)
    assert main(["world", "--world", str(tmp_path / "bad.toml")]) == 2
    err = capsys.readouterr().err
    assert "objects[6].kind: 'ductt'" in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------- rendering


@pytest.mark.parametrize("lens, pose, tilt", [
    ((0.0,) * 5, (0.02, -0.03, 0.2), (0.0, 0.0)),
    ((0.0,) * 5, (-0.05, 0.04, -0.9), (3.0, -2.0)),
    ((0.15, -0.1, 0.002, -0.001, 0.0), (0.05, 0.0, 0.5), (-1.0, 2.0)),
])
def test_clutter_render_matches_numpy_reference(lens, pose, tilt):
    world = clutter_world(lens=lens)
    camera = Camera.from_params(world.camera).with_tilt(tilt)
    frame = render(world, pose, camera=camera)
    ref_rgb, ref_depth, ref_face = reference_render_np(world, pose, camera, samples=12)
    objects = ref_face == -1
    assert objects.mean() > 0.1  # the clutter is in view
    # depth of every pixel, objects included, to float32 rounding
    np.testing.assert_allclose(frame.depth, ref_depth, rtol=2e-6, atol=2e-6)
    # object pixels take the object's colour exactly (lamps white)
    np.testing.assert_array_equal(frame.rgb[objects], ref_rgb[objects].astype(np.uint8))
    diff = np.abs(frame.rgb.astype(float) - ref_rgb)
    assert diff.max() <= 30
    edge = ~(np.all(ref_rgb == np.round(ref_rgb), axis=-1) & np.all(diff < 1, axis=-1))
    assert diff[edge].mean() <= 4


def test_lamps_saturate_whatever_the_exposure():
    world = clutter_world()
    dim = replace(__import__("omniloc.render.noise", fromlist=["REALISTIC"]).REALISTIC, gain=0.3)
    frame = render(world, (0.0, 0.0, 0.0), noise=dim, rng=np.random.default_rng(0))
    clean = render(world, (0.0, 0.0, 0.0))
    lamp = np.all(clean.rgb == 255, axis=-1)
    assert lamp.sum() > 50
    assert np.all(frame.rgb[lamp] == 255)
    assert frame.rgb[~lamp].mean() < 100  # everything else is dim


def test_pipe_hides_part_of_a_beacon_in_rgb_and_depth():
    world = clutter_world()
    frame = render(world, (0.0, 0.0, 0.0))
    bare = render(replace(world, objects=()), (0.0, 0.0, 0.0))
    hidden = np.any(frame.rgb != bare.rgb, axis=-1) & np.all(frame.rgb == (150, 150, 150), axis=-1)
    assert hidden.sum() > 20
    was_beacon = np.any(bare.rgb[hidden] != bare.rgb[0, 0], axis=-1)
    assert was_beacon.sum() > 5  # the pipe covers beacon pixels
    # the pipe's lowest point is 0.3 m below the ceiling, 3.9 m from the camera; up to its axis 4 cm higher
    z = frame.depth[hidden]
    assert np.all(z > 3.6 - 1e-3) and np.all(z < 3.64 + 1e-3) and z.min() < 3.601


def test_clutter_with_noise_and_threads_is_deterministic():
    world = clutter_world(width=128, height=96)
    a = render(world, (0.0, 0.0, 0.3), noise="harsh", rng=np.random.default_rng(4), parallel=False)
    b = render(world, (0.0, 0.0, 0.3), noise="harsh", rng=np.random.default_rng(4), parallel=True)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.depth, b.depth)
