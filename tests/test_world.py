"""World model and world files: defaults, codes, and every kind of mistake in a file."""

import json
import math

import numpy as np

import pytest

from omniloc.world.model import (
    Beacon,
    CameraParams,
    RobotParams,
    Room,
    World,
    WorldError,
    default_world,
    is_valid_code,
    load_world,
    valid_codes,
    world_from_dict,
    world_to_dict,
    world_to_toml,
)

GOOD = """
[room]
length = 6.0
width = 4.0
height = 3.0

[[beacons]]
code = "121"
x = -1.0
y = 0.5

[[beacons]]
code = "323"
x = 1.0
y = -0.5
radii = [0.3, 0.2, 0.1]

[camera]
width = 320
height = 240
hfov_deg = 70.0

[robot]
wheel_radius = 0.02
"""


def write(tmp_path, text, name="world.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("rings, count", [(2, 6), (3, 12), (4, 24), (5, 48), (6, 96)])
def test_valid_codes_count_and_rule(rings, count):
    codes = valid_codes(rings)
    assert len(codes) == count == 3 * 2 ** (rings - 1)
    assert len(set(codes)) == count
    for code in codes:
        assert len(code) == rings and is_valid_code(code)
        assert all(a != b for a, b in zip(code, code[1:]))


@pytest.mark.parametrize("code", ["1", "2", "1212121", "12121212"])
def test_codes_outside_ring_counts_are_rejected(code):
    from omniloc.world.model import RING_COUNTS

    assert not is_valid_code(code)
    with pytest.raises(WorldError, match=f"{RING_COUNTS[0]} to {RING_COUNTS[-1]} digits"):
        Beacon(code, 0.0, 0.0, radii=tuple(0.2 - 0.02 * i for i in range(len(code))))


def test_is_valid_code_rejects():
    for bad in ["", "112", "124", "1 2", 121, None, "0"]:
        assert not is_valid_code(bad)


def test_default_world_is_the_paper_corridor():
    w = default_world()
    assert (w.room.length, w.room.width, w.room.height) == (8.0, 3.0, 4.0)
    assert sorted(w.codes) == valid_codes(3)
    assert (w.camera.width, w.camera.height, w.camera.hfov_deg, w.camera.mount_height) == (640, 480, 60.0, 0.10)
    assert w.robot.wheel_radius == 0.0176 and w.robot.wheel_distance == 0.093
    assert w.robot.wheel_angles_deg == (0.0, 120.0, 240.0)
    for b in w.beacons:
        assert abs(b.x) + b.outer_radius <= 4.0 and abs(b.y) + b.outer_radius <= 1.5


def test_load_good_file_and_defaults(tmp_path):
    w = load_world(write(tmp_path, GOOD))
    assert w.room == Room(6.0, 4.0, 3.0)
    assert w.beacons[0].radii == (0.20, 0.13, 0.06)
    assert w.beacons[1].radii == (0.3, 0.2, 0.1)
    assert w.camera == CameraParams(width=320, height=240, hfov_deg=70.0)
    assert w.robot.wheel_radius == 0.02 and w.robot.wheel_distance == RobotParams().wheel_distance


def test_round_trip_through_toml_and_dict(tmp_path):
    w = default_world()
    again = load_world(write(tmp_path, world_to_toml(w)))
    assert again == w
    assert world_from_dict(json.loads(json.dumps(world_to_dict(w)))) == w


BAD_CASES = [
    # (description, edit of GOOD, text the message must contain)
    ("missing room", lambda t: t.replace("[room]\nlength = 6.0\nwidth = 4.0\nheight = 3.0\n", ""), "room"),
    ("missing beacon key", lambda t: t.replace('code = "121"\nx = -1.0', 'code = "121"'), "beacons[0].x"),
    ("unknown top key", lambda t: t + "\n[lights]\non = true\n", "lights"),
    ("unknown room key", lambda t: t.replace("height = 3.0", "height = 3.0\ncolour = 'red'"), "room.colour"),
    ("unknown beacon key", lambda t: t.replace("y = 0.5", "y = 0.5\nz = 1.0"), "beacons[0].z"),
    ("unknown camera key", lambda t: t.replace("hfov_deg = 70.0", "hfov_deg = 70.0\nfps = 30"), "camera.fps"),
    ("wrong type", lambda t: t.replace("length = 6.0", 'length = "six"'), "room.length"),
    ("bool is not a number", lambda t: t.replace("length = 6.0", "length = true"), "room.length"),
    ("nan", lambda t: t.replace("x = -1.0", "x = nan"), "beacons[0].x"),
    ("inf", lambda t: t.replace("width = 4.0", "width = inf"), "room.width"),
    ("non-positive room", lambda t: t.replace("height = 3.0", "height = 0.0"), "room.height"),
    ("invalid code", lambda t: t.replace('"121"', '"112"'), "beacons[0].code"),
    ("code digit", lambda t: t.replace('"121"', '"141"'), "beacons[0].code"),
    ("code not a string", lambda t: t.replace('"121"', "121"), "beacons[0].code"),
    ("duplicate code", lambda t: t.replace('"323"', '"121"'), "beacons[1].code"),
    ("radii not decreasing", lambda t: t.replace("[0.3, 0.2, 0.1]", "[0.3, 0.3, 0.1]"), "beacons[1]"),
    ("radii not positive", lambda t: t.replace("[0.3, 0.2, 0.1]", "[0.3, 0.2, -0.1]"), "beacons[1]"),
    ("radii count", lambda t: t.replace("[0.3, 0.2, 0.1]", "[0.3, 0.2]"), "beacons[1]"),
    ("beacon outside ceiling", lambda t: t.replace("x = 1.0", "x = 2.9"), "beacons[1]"),
    ("camera above ceiling", lambda t: t.replace("hfov_deg = 70.0", "hfov_deg = 70.0\nmount_height = 3.5"), "camera.mount_height"),
    ("bad hfov", lambda t: t.replace("hfov_deg = 70.0", "hfov_deg = 190.0"), "camera.hfov_deg"),
    ("bad camera width", lambda t: t.replace("width = 320", "width = 320.5"), "camera.width"),
    ("bad robot value", lambda t: t.replace("wheel_radius = 0.02", "wheel_radius = -1"), "robot.wheel_radius"),
    ("not toml", lambda t: t + "\n[[[", "not valid TOML"),
]


@pytest.mark.parametrize("desc, edit, key", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_world_files_name_file_and_key(tmp_path, desc, edit, key):
    path = write(tmp_path, edit(GOOD))
    with pytest.raises(WorldError) as info:
        load_world(path)
    message = str(info.value)
    assert str(path) in message
    assert key in message, message
    assert "\n" not in message


def test_missing_file(tmp_path):
    with pytest.raises(WorldError, match="not found"):
        load_world(tmp_path / "nope.toml")


def test_world_error_is_value_error():
    assert issubclass(WorldError, ValueError)


def test_dataclasses_validate_directly():
    with pytest.raises(WorldError, match="strictly decreasing"):
        Beacon("121", 0, 0, (0.1, 0.2, 0.05))
    with pytest.raises(WorldError, match="not valid"):
        Beacon("11", 0, 0, (0.1, 0.05))
    with pytest.raises(WorldError, match="finite"):
        Room(length=math.nan)
    with pytest.raises(WorldError, match="not below the ceiling"):
        World(room=Room(height=2.0), camera=CameraParams(mount_height=2.5))
    with pytest.raises(WorldError, match="motor_command_limit"):
        RobotParams(max_wheel_speed=30, motor_command_limit=20)


def test_world_lookup_by_code():
    w = default_world()
    assert w.beacon("121").code == "121"
    with pytest.raises(KeyError):
        w.beacon("999")


def _first_reuse_brute(beacons, spacing):
    """The quadratic reference: first beacon in file order with an earlier same-code beacon too close."""
    for i, b in enumerate(beacons):
        for j in range(i):
            o = beacons[j]
            if o["code"] == b["code"]:
                need = spacing + 0.2
                if math.hypot(b["x"] - o["x"], b["y"] - o["y"]) <= need:
                    return i, j
    return None


def test_code_reuse_check_matches_the_quadratic_reference():
    from omniloc.world.model import CameraParams, Room, code_reuse_spacing, world_from_dict

    spacing = code_reuse_spacing(Room(60, 30, 4), CameraParams())
    rng = np.random.default_rng(7)
    for trial in range(30):
        n = int(rng.integers(2, 120))
        beacons = [{"code": str(rng.choice(["121", "131", "212", "232"])), "x": float(rng.uniform(-29, 29)),
                    "y": float(rng.uniform(-14, 14))} for _ in range(n)]
        data = {"room": {"length": 60, "width": 30, "height": 4}, "beacons": beacons}
        expect = _first_reuse_brute(beacons, spacing)
        if expect is None:
            assert len(world_from_dict(data).beacons) == n
        else:
            with pytest.raises(WorldError, match=rf"beacons\[{expect[0]}\]\.code: .* beacons\[{expect[1]}\] only"):
                world_from_dict(data)


def test_a_beacon_without_radii_takes_the_default_of_its_disk_count(tmp_path):
    from omniloc.world.model import DEFAULT_RADII, default_radii, load_world

    assert Beacon("121", 0, 0).radii == DEFAULT_RADII
    for code in ("12", "1212", "12121", "121212"):
        radii = Beacon(code, 0, 0).radii
        assert radii == default_radii(len(code)) and len(radii) == len(code)
    path = tmp_path / "w.toml"
    path.write_text('[room]\nlength = 4.0\nwidth = 3.0\nheight = 3.0\n\n[[beacons]]\ncode = "1212"\nx = 0.0\ny = 0.0\n')
    assert load_world(path).beacons[0].radii == default_radii(4)


@pytest.mark.parametrize("radii, disk", [((0.2, 0.19, 0.18), 2), ((0.2, 0.1, 0.02), 3), ((0.2, 0.13, 0.12), 3)])
def test_radii_the_detector_cannot_tell_apart_are_refused(radii, disk):
    # each disk must be 0.25 to 0.85 of the radius of the one around it (RING_RATIO_LIMITS);
    # (that the bounds themselves are detected: tests/test_rings.py renders them)
    with pytest.raises(WorldError, match=f"disk {disk} is .* each disk must be 0.25 to 0.85"):
        Beacon("121", 0, 0, radii)
    assert Beacon("121", 0, 0, (0.2, 0.17, 0.0425)).radii == (0.2, 0.17, 0.0425)


@pytest.mark.parametrize("angles", [(0, 0, 0), (0, 120, 480), (30, 30, 200)])
def test_wheels_sharing_an_angle_are_refused_where_the_world_is_read(tmp_path, angles, capsys):
    # singular kinematics: refused by RobotParams itself, so `world --check` says so and a
    # command stops at its world file, before any compile
    from omniloc.cli import main

    with pytest.raises(WorldError, match="singular kinematics"):
        RobotParams(wheel_angles_deg=angles)
    path = tmp_path / "w.toml"
    path.write_text(f"[room]\nlength = 4.0\nwidth = 3.0\nheight = 3.0\n\n[[beacons]]\ncode = \"121\"\nx = 0.0\ny = 0.0\n\n"
                    f"[robot]\nwheel_angles_deg = {list(angles)}\n")
    assert main(["world", "--check", str(path)]) == 2
    assert "singular kinematics" in capsys.readouterr().err
    assert RobotParams(wheel_angles_deg=(0, 120, 240)).wheel_angles_deg == (0.0, 120.0, 240.0)
