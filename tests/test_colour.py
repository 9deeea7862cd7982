"""Colour constancy: white-balance casts and exposure do not cost beacons or give wrong codes.

Frames rendered with realistic noise get a camera's per-channel gains
(0.7-1.3) and exposure (0.3-1.6) in numpy (``synthetic.camera_cast``: scaled,
noisy, rounded and clipped as a sensor saturates); ``detect`` balances each
frame by its ceiling's colour with no per-scene setting.
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from synthetic import camera_cast, score_detections
from omniloc.render import render
from omniloc.vision import detect, segment
from omniloc.vision._colour import REFERENCE_LEVEL, _ceiling_gains
from omniloc.world.coverage import visible_mask
from omniloc.world.model import Beacon, CameraParams, Room, World, default_world, valid_codes


def other_world():
    """A 6 x 4 x 3 m room, smaller disks, a wide tilted camera (as benchmarks/accuracy_detect.py)."""
    codes = valid_codes(3)
    xs, ys = (-2.2, -0.75, 0.75, 2.2), (-1.2, 0.0, 1.2)
    beacons = [Beacon(codes[i * 3 + j], x, y, (0.16, 0.09, 0.04)) for i, x in enumerate(xs) for j, y in enumerate(ys)]
    return World(room=Room(6.0, 4.0, 3.0), beacons=tuple(beacons),
                 camera=CameraParams(width=848, height=480, hfov_deg=87.0, mount_height=0.25, tilt_deg=(0.8, -0.5)))


def _frames(world, n, seed):
    rng = np.random.default_rng(seed)
    hx, hy = world.room.length / 2 - 0.3, world.room.width / 2 - 0.3
    out = []
    for _ in range(n):
        frame = render(world, (rng.uniform(-hx, hx), rng.uniform(-hy, hy), rng.uniform(-np.pi, np.pi)),
                       noise="realistic", rng=rng)
        T_cw = np.linalg.inv(frame.T_world_camera)
        centres = np.array([[b.x, b.y, world.room.height] for b in world.beacons])
        uv = frame.camera.project(centres @ T_cw[:3, :3].T + T_cw[:3, 3])
        out.append((frame, uv, visible_mask(world, frame.pose, frame.camera)[0]))
    return out


FRAMES = {}


def frames(name):
    if name not in FRAMES:
        world = default_world() if name == "default" else other_world()
        FRAMES[name] = (world, _frames(world, 5, 17))
    return FRAMES[name]


def score(name, gains, exposure, rng, **options):
    """(beacons found, fully visible beacons, wrong detections) over the frames of world ``name``."""
    world, items = frames(name)
    codes = [b.code for b in world.beacons]
    found = expected = wrong = 0
    for frame, uv, visible in items:
        img = camera_cast(frame.rgb, gains, exposure, 2.0, rng)
        f, e, w = score_detections(detect(img, frame.depth, frame.camera.K, **options), uv, codes, visible)
        found, expected, wrong = found + f, expected + e, wrong + w
    return found, expected, wrong


CASTS = [g for g in itertools.product((0.7, 1.3), repeat=3)] + [(1.25, 1.0, 0.7), (0.8, 0.95, 1.2), (1.0, 1.0, 1.0)]


@pytest.mark.parametrize("name", ["default", "other"])
@pytest.mark.parametrize("exposure", [0.3, 0.6, 1.0, 1.6])
def test_casts_and_exposure_keep_recall_and_codes(name, exposure):
    rng = np.random.default_rng(int(exposure * 10))
    found = expected = wrong = 0
    for gains in CASTS:
        f, e, w = score(name, gains, exposure, rng)
        found, expected, wrong = found + f, expected + e, wrong + w
    assert wrong == 0 and expected > 100
    assert found >= 0.99 * expected


def test_without_balance_a_cast_costs_beacons():
    # the reason for the balance: the raw thresholds take a cast ceiling for colour
    rng = np.random.default_rng(0)
    f_raw, e, _ = score("default", (1.25, 1.0, 0.7), 1.0, rng, white_balance=None)
    f_auto, e2, w = score("default", (1.25, 1.0, 0.7), 1.0, rng)
    assert f_raw < 0.5 * e and f_auto == e2 and w == 0


@settings(max_examples=20, deadline=None)
@given(st.tuples(*[st.floats(0.7, 1.3)] * 3), st.floats(0.3, 1.6), st.integers(0, 2**31))
def test_any_cast_and_exposure_never_gives_a_wrong_code(gains, exposure, seed):
    found, expected, wrong = score("default", gains, exposure, np.random.default_rng(seed))
    assert wrong == 0 and found >= 0.95 * expected


# ---------------------------------------------------------------- the estimate itself


@pytest.mark.parametrize("gains", [(1.0, 1.0, 1.0), (1.3, 1.0, 0.7), (0.7, 1.2, 1.3)])
@pytest.mark.parametrize("level", [60, 150, 230])
def test_gains_make_a_grey_ceiling_neutral_at_the_reference_level(gains, level):
    rng = np.random.default_rng(1)
    img = camera_cast(np.full((120, 160, 3), level, np.uint8), gains, 1.0, 1.0, rng)
    g = _ceiling_gains(img, 16)
    balanced = img.reshape(-1, 3).mean(axis=0) * g
    assert np.allclose(balanced, REFERENCE_LEVEL, rtol=0.03)


def test_saturated_ceiling_stays_grey_and_implausible_frames_keep_unit_gains():
    # green saturates everywhere: the clip at the balanced level keeps the ceiling grey
    img = np.empty((120, 160, 3), np.uint8)
    img[:] = (173, 255, 175)
    classes = segment(img, white_balance="auto")
    assert not classes.any()
    assert segment(img).all()  # raw, the same ceiling is taken for green
    # a frame filled by one colour has no grey to balance by
    red = np.zeros((120, 160, 3), np.uint8)
    red[..., 0] = 200
    assert np.array_equal(_ceiling_gains(red, 16), np.ones(3))
    assert np.array_equal(_ceiling_gains(np.zeros((120, 160, 3), np.uint8), 16), np.ones(3))


def test_white_balance_option():
    world, items = frames("default")
    frame = items[0][0]
    img = camera_cast(frame.rgb, (1.25, 1.0, 0.7), 1.0)
    auto = detect(img, frame.depth, frame.camera.K)
    assert auto and detect(img, frame.depth, frame.camera.K, white_balance="auto") == auto
    # fixed gains that undo the cast do as well as the estimate
    fixed = detect(img, frame.depth, frame.camera.K, white_balance=(1 / 1.25, 1.0, 1 / 0.7))
    assert [d.code for d in fixed] == [d.code for d in auto]
    assert all(math.hypot(a.u - b.u, a.v - b.v) < 0.05 for a, b in zip(fixed, auto))
    for bad in ("yes", (1.0, 1.0), (1.0, -1.0, 1.0), (1.0, np.nan, 1.0), 3.0):
        with pytest.raises(ValueError, match="white_balance"):
            detect(img, None, frame.camera.K, white_balance=bad)
