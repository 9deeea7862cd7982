"""Any ring count: detect's default finds beacons of every count a world may hold; a world narrows the search.

Small worlds of 2-, 4-, 5-ring and mixed beacons are rendered with omniloc's
renderer; every fully visible beacon must come out with its code at its
projected centre, through the API and through ``omniloc detect --world`` /
``--rings``, and a search for other counts must find nothing (never a shorter code).
"""

import json
import math

import numpy as np
import pytest

from omniloc.render import render
from omniloc.vision import detect
from omniloc.world.coverage import visible_mask
from omniloc.world.model import RING_COUNTS, Beacon, CameraParams, Room, World, valid_codes, world_to_toml

_SPOTS = ((-0.55, -0.4), (0.55, -0.4), (-0.55, 0.4), (0.55, 0.4), (0.0, 0.0))


def _radii(n):
    """n disk radii [m], outer 0.2 m, evenly shrinking."""
    return tuple(0.2 * (n - i) / n for i in range(n))


def ring_world(counts) -> World:
    """A 4 x 3 x 3 m room with one beacon of each of ``counts`` (cycled) at five spots under the camera."""
    beacons = []
    for i, (x, y) in enumerate(_SPOTS):
        n = counts[i % len(counts)]
        beacons.append(Beacon(valid_codes(n)[(7 * i) % len(valid_codes(n))], x, y, _radii(n)))
    return World(room=Room(4.0, 3.0, 3.0), beacons=tuple(beacons),
                 camera=CameraParams(width=640, height=480, hfov_deg=70.0, mount_height=0.3))


WORLDS = {"2": (2,), "4": (4,), "5": (5,), "mixed": (2, 3, 4, 5, 6)}
POSES = ((0.0, 0.0, 0.0), (0.15, -0.1, math.radians(35)), (-0.2, 0.1, math.radians(-120)))


def truth(world, frame):
    """{code: (u, v)} of the beacons whose outer disk lies whole in the frame."""
    T_cw = np.linalg.inv(frame.T_world_camera)
    centres = np.array([[b.x, b.y, world.room.height] for b in world.beacons])
    uv = frame.camera.project(centres @ T_cw[:3, :3].T + T_cw[:3, 3])
    visible = visible_mask(world, frame.pose, frame.camera)[0]
    return {b.code: tuple(uv[i]) for i, b in enumerate(world.beacons) if visible[i]}


def check(dets, want):
    got = {d.code: (d.u, d.v) for d in dets}
    assert len(got) == len(dets) and set(got) == set(want)
    for code, (u, v) in got.items():
        assert math.hypot(u - want[code][0], v - want[code][1]) < 0.3, code


@pytest.mark.parametrize("name", list(WORLDS))
@pytest.mark.parametrize("noise", ["none", "realistic"])
def test_default_and_world_counts_find_every_beacon(name, noise):
    world = ring_world(WORLDS[name])
    assert world.ring_counts == tuple(sorted(set(WORLDS[name])))
    rng = np.random.default_rng(3)
    for pose in POSES:
        frame = render(world, pose, noise=noise, rng=rng)
        want = truth(world, frame)
        assert len(want) >= 3
        default = detect(frame.rgb, frame.depth, frame.camera.K)
        check(default, want)
        assert detect(frame.rgb, frame.depth, frame.camera.K, rings=world.ring_counts) == default
        # a search for the other counts finds nothing: never a beacon's inside as a shorter code
        others = tuple(r for r in RING_COUNTS if r not in world.ring_counts)
        if others:
            assert detect(frame.rgb, frame.depth, frame.camera.K, rings=others) == []


def test_mixed_world_one_count_at_a_time():
    world = ring_world(WORLDS["mixed"])
    frame = render(world, POSES[0], noise="realistic", rng=np.random.default_rng(1))
    want = truth(world, frame)
    for n in RING_COUNTS:
        check(detect(frame.rgb, frame.depth, frame.camera.K, rings=n),
              {c: uv for c, uv in want.items() if len(c) == n})


def _against_the_map(world, frames, options):
    """(detection, code of the map's beacon whose centre projects nearest it, that distance
    [pixels]) for every detection of ``frames`` random realistic frames of ``world`` (seed 0)."""
    rng = np.random.default_rng(0)
    centres = np.array([[b.x, b.y, world.room.height] for b in world.beacons])
    for _ in range(frames):
        pose = (rng.uniform(-3.5, 3.5), rng.uniform(-1.2, 1.2), rng.uniform(-math.pi, math.pi))
        frame = render(world, pose, noise="realistic", rng=rng)
        T_cw = np.linalg.inv(frame.T_world_camera)
        uv = frame.camera.project(centres @ T_cw[:3, :3].T + T_cw[:3, 3])
        for d in detect(frame.rgb, frame.depth, frame.camera.K, **options):
            miss = np.hypot(uv[:, 0] - d.u, uv[:, 1] - d.v)
            nearest = int(np.argmin(miss))
            yield d, world.beacons[nearest].code, float(miss[nearest])


@pytest.mark.parametrize("size", [(160, 120), (128, 96), (112, 84)])
def test_an_inner_disk_too_small_for_a_blob_never_leaves_a_shorter_code(size):
    # The default corridor's 3-disk beacons seen by a low-resolution camera: the inner disk
    # (0.06 m) is under 2 px in radius, too small for a blob, so the outer two disks alone look
    # like a 2-disk beacon. Every count is searched (the default): each detection must be a
    # beacon of the map with its own code at its own place, and at 160 x 120 most are still found.
    from dataclasses import replace

    from omniloc.world.model import default_world

    w, h = size
    world = default_world()
    world = replace(world, camera=replace(world.camera, width=w, height=h))
    found = 0
    for d, code, miss in _against_the_map(world, 12, {}):
        assert d.code == code and miss < 0.5, (size, d)
        found += 1
    if w == 160:
        assert found >= 30


def test_a_mixed_world_of_two_and_three_disks_keeps_every_code_at_low_resolution():
    # 2-disk beacons beside 3-disk ones whose outer two disks have the same colours: the outer
    # part of a 3-disk beacon must never be reported as the 2-disk code.
    from omniloc.world.model import CameraParams

    three = [("121", -3, -0.75), ("131", -1.5, 0.75), ("232", 0, -0.75), ("313", 1.5, 0.75), ("323", 3, -0.75),
             ("212", -3, 0.75), ("123", 0, 0.75), ("321", 3, 0.75)]
    two = [("12", -2.25, 0), ("13", -0.75, 0), ("23", 0.75, 0), ("31", 2.25, 0), ("21", -1.5, -0.75),
           ("32", 1.5, -0.75)]
    world = World(room=Room(8.0, 3.0, 4.0),
                  beacons=tuple([Beacon(c, x, y) for c, x, y in three] + [Beacon(c, x, y, (0.2, 0.1)) for c, x, y in two]),
                  camera=CameraParams(width=160, height=120))
    for d, code, _ in _against_the_map(world, 20, {"rings": world.ring_counts}):
        assert d.code == code, d


@pytest.mark.parametrize("radii", [(0.2, 0.17, 0.0425), (0.2, 0.05)])
def test_radii_at_the_ratio_limits_are_detected(radii):
    # World accepts each disk at 0.25 to 0.85 of the one around it (RING_RATIO_LIMITS): such
    # beacons must all be found where they are whole in view
    from dataclasses import replace

    from omniloc.world.model import RING_RATIO_LIMITS, default_world

    assert min(b / a for a, b in zip(radii, radii[1:])) == pytest.approx(RING_RATIO_LIMITS[0]) or \
        max(b / a for a, b in zip(radii, radii[1:])) == pytest.approx(RING_RATIO_LIMITS[1])
    base = default_world()
    world = replace(base, beacons=tuple(Beacon(b.code[:len(radii)], b.x, b.y, radii) for b in base.beacons))
    rng = np.random.default_rng(5)
    for _ in range(4):
        pose = (rng.uniform(-3, 3), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi))
        frame = render(world, pose, noise="realistic", rng=rng)
        seen = int(visible_mask(world, frame.pose, frame.camera)[0].sum())
        assert seen >= 3
        assert len(detect(frame.rgb, frame.depth, frame.camera.K, rings=world.ring_counts)) == seen


# ---------------------------------------------------------------- omniloc detect --world / --rings


@pytest.fixture
def mixed_files(tmp_path):
    imageio = pytest.importorskip("omniloc.io.files")
    world = ring_world((4, 5, 2))
    (tmp_path / "world.toml").write_text(world_to_toml(world))
    frame = render(world, POSES[1], noise="realistic", rng=np.random.default_rng(2))
    imageio.write_rgb(tmp_path / "rgb.png", frame.rgb)
    np.save(tmp_path / "depth.npy", frame.depth)
    imageio.write_camera_json(tmp_path / "camera.json", frame.camera, frame.T_world_camera)
    return tmp_path, world, frame


def _run(d, *extra):
    from omniloc.cli import main

    return main(["detect", "--rgb", str(d / "rgb.png"), "--depth", str(d / "depth.npy"),
                 "--camera", str(d / "camera.json"), "--json", "-", *extra])


def test_cli_detect_world_and_rings(mixed_files, capsys):
    d, world, frame = mixed_files
    want = truth(world, frame)
    for extra, codes in (((), set(want)), (("--world", str(d / "world.toml")), set(want)),
                         (("--rings", "4"), {c for c in want if len(c) == 4}),
                         (("--rings", "5,2"), {c for c in want if len(c) in (2, 5)}),
                         (("--rings", "3,6"), set())):
        assert _run(d, *extra) == 0
        got = {b["code"] for b in json.loads(capsys.readouterr().out)["beacons"]}
        assert got == codes, extra


@pytest.mark.parametrize("extra, match", [
    (("--rings", "7"), "--rings: 7 disks"),
    (("--rings", "3,x"), "--rings: 'x' is not an integer"),
    (("--rings", "1"), "allowed: 2, 3, 4, 5, 6"),
    (("--world", "nope.toml"), "nope.toml"),
    (("--world", "w.toml", "--rings", "3"), "not allowed with"),
])
def test_cli_detect_bad_world_or_rings_exit_2_with_one_line(mixed_files, capsys, extra, match):
    d, _, _ = mixed_files
    assert _run(d, *extra) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("omniloc detect: error:") and "\n" not in err and match in err
