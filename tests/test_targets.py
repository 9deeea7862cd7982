"""No beacon from part of a target: touching, overlapping, nested and cut targets never give a wrong code.

A target of n disks whose outer ring merged with a touching blob of its colour,
was cut by the border or hidden in part, still holds a whole-looking target of
n - 1 disks inside. The detector must report the real code at the real place or
nothing, whatever ring counts it searches.
"""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from naive_vision import PRIMARIES, paint_beacon
from omniloc.geometry.camera import intrinsics
from omniloc.vision import DetectOptions, _labels, detect, group_beacons
from omniloc.world.model import RING_COUNTS, valid_codes

K = intrinsics(640, 480, 60.0)
RADII4 = (30.0, 22.0, 14.0, 6.0)
CENTRE = (320.3, 240.7)
EVERY = tuple(RING_COUNTS)


def blank(h=480, w=640, grey=220):
    return np.full((h, w, 3), grey, np.uint8)


def wrong(dets, truth):
    """Detections that are not one of ``truth`` {code: (u, v)} at its place (within 1.5 px)."""
    return [d for d in dets if not (d.code in truth and math.hypot(d.u - truth[d.code][0],
                                                                    d.v - truth[d.code][1]) < 1.5)]


def touching_disk(img, centre, outer_radius, angle, radius, digit, overlap=1.0):
    """A disk of colour ``digit`` touching a target's outer edge at ``angle`` [rad] (overlapping it by ``overlap`` px)."""
    d = outer_radius + radius - overlap
    paint_beacon(img, (centre[0] + d * math.cos(angle), centre[1] + d * math.sin(angle)), (radius,), digit)


# ---------------------------------------------------------------- touching a blob of the outer colour


@pytest.mark.parametrize("code", ["1231", "2132", "3121", "1213", "2313", "3232"])
@pytest.mark.parametrize("rings", [(3,), EVERY])
def test_target_touching_a_blob_of_its_outer_colour_gives_no_inner_beacon(code, rings):
    for angle in np.linspace(0.0, 2 * math.pi, 8, endpoint=False):
        for radius in (6.0, 12.0, 40.0):
            img = paint_beacon(blank(), CENTRE, RADII4, code)
            touching_disk(img, CENTRE, RADII4[0], angle, radius, code[0])
            dets = detect(img, None, K, rings=rings)
            assert wrong(dets, {code: CENTRE}) == [], (angle, radius)


def test_five_ring_target_touching_its_colour_and_a_lamp_sized_blob():
    code = "12312"
    radii = (40.0, 32.0, 24.0, 15.0, 7.0)
    img = paint_beacon(blank(), CENTRE, radii, code)
    img[200:280, 355:420] = PRIMARIES[1]  # a red poster overlapping the outer ring
    for rings in ((3,), (4,), EVERY):
        assert wrong(detect(img, None, K, rings=rings), {code: CENTRE}) == []


def test_a_beacon_touched_on_one_side_by_another_colour_is_still_found():
    for angle in np.linspace(0.0, 2 * math.pi, 6, endpoint=False):
        img = paint_beacon(blank(), CENTRE, RADII4[1:], "213")
        touching_disk(img, CENTRE, RADII4[1], angle, 10.0, "3", overlap=-1.0)  # blue, one pixel off
        (d,) = detect(img, None, K, rings=EVERY)
        assert d.code == "213" and math.hypot(d.u - CENTRE[0], d.v - CENTRE[1]) < 0.3


def test_a_merged_blob_is_not_taken_for_the_outer_ring():
    # the distractor merges with the outer ring without moving its centroid much: the ring's
    # bounding box is lopsided, so the whole target is dropped, not reported off-centre
    img = paint_beacon(blank(), CENTRE, RADII4[1:], "213")
    img[int(CENTRE[1]) - 3:int(CENTRE[1]) + 4, int(CENTRE[0] + 21):int(CENTRE[0] + 32)] = PRIMARIES[2]
    assert detect(img, None, K, rings=EVERY) == []


# ---------------------------------------------------------------- cut, hidden, overlapping, nested


@pytest.mark.parametrize("side", ["left", "right", "top", "bottom"])
def test_target_cut_by_the_border_gives_no_inner_beacon(side):
    code = "3123"
    # the outer ring is cut, the three inner disks lie whole inside the image
    u, v = {"left": (24.0, 240.0), "right": (616.0, 240.0), "top": (320.0, 24.0), "bottom": (320.0, 456.0)}[side]
    img = paint_beacon(blank(), (u, v), RADII4, code)
    assert wrong(detect(img, None, K, rings=EVERY), {code: (u, v)}) == []


def test_target_with_its_outer_ring_hidden_in_part_gives_no_inner_beacon():
    code = "2313"
    for width in (4, 10, 20):
        img = paint_beacon(blank(), CENTRE, RADII4, code)
        x0 = int(CENTRE[0] + 23)  # a grey pipe over the outer ring's right side
        img[:, x0:x0 + width] = 200
        assert wrong(detect(img, None, K, rings=EVERY), {code: CENTRE}) == []


def test_overlapping_targets_give_no_wrong_code():
    for dx in (20.0, 35.0, 50.0, 58.0):
        img = paint_beacon(blank(), CENTRE, RADII4, "1231")
        other = (CENTRE[0] + dx, CENTRE[1] + 5.0)
        paint_beacon(img, other, RADII4, "3212")
        truth = {"1231": CENTRE, "3212": other}
        assert wrong(detect(img, None, K, rings=EVERY), truth) == []


def test_nested_target_inside_a_disk_or_ring_is_not_reported():
    # a three-disk target painted inside a large green disk: enclosed by colour, so dropped
    img = paint_beacon(blank(), (300.0, 240.0), (120.0,), "2")
    paint_beacon(img, (280.0, 230.0), RADII4[1:], "313")
    assert wrong(detect(img, None, K, rings=EVERY), {}) == []
    # a target inside the middle of a big two-ring target: never a wrong code at either place
    img = paint_beacon(blank(), (320.0, 240.0), (150.0, 100.0), "12")
    paint_beacon(img, (320.0, 240.0), (60.0, 40.0, 20.0), "313")
    assert wrong(detect(img, None, K, rings=EVERY), {"12313": (320.0, 240.0)}) == []


def test_group_beacons_drops_enclosed_beacons_when_given_the_image():
    img = paint_beacon(blank(), CENTRE, RADII4, "1231")
    touching_disk(img, CENTRE, RADII4[0], 0.3, 12.0, "1")
    opts = DetectOptions(rings=EVERY)
    img.flags.writeable = False  # read-only, as detect passes frames: the kernel's one compiled signature
    stats, _ = _labels._detect_blobs(img, opts.segmentation.rule(), opts.sample_step, opts.tile_px)
    without = group_beacons(stats, img.shape, opts.grouping)
    assert [b.code for b in without] == ["231"]  # the rules on statistics alone cannot tell
    assert group_beacons(stats, img.shape, opts.grouping, rgb=img) == []
    with pytest.raises(ValueError, match="rgb"):
        group_beacons(stats, img.shape, opts.grouping, rgb=img[:10])


# ---------------------------------------------------------------- property: random targets, touching distractors


@st.composite
def targets(draw):
    rings = draw(st.sampled_from(EVERY))
    code = draw(st.sampled_from(valid_codes(rings)))
    outer = draw(st.floats(22.0, 90.0))
    radii = [outer]
    for _ in range(rings - 1):
        radii.append(radii[-1] * draw(st.floats(0.5, 0.85)))
    assume(radii[-1] >= 3.5 and all(a - b >= 2.5 for a, b in zip(radii, radii[1:])))
    u = draw(st.floats(outer * 0.3, 400 - outer * 0.3))
    v = draw(st.floats(outer * 0.3, 300 - outer * 0.3))
    distractors = draw(st.lists(st.tuples(
        st.floats(0.0, 2 * math.pi),  # where it touches the outer ring
        st.floats(3.0, 1.5 * outer),  # its size
        st.sampled_from("123"),  # its colour
        st.floats(-1.0, 4.0),  # how far it overlaps the ring [px]
        st.booleans(),  # disk or square
    ), min_size=1, max_size=3))
    return code, tuple(radii), (u, v), distractors


@settings(max_examples=40, deadline=None)
@given(targets())
def test_random_targets_with_touching_distractors_never_give_a_wrong_code(target):
    code, radii, centre, distractors = target
    img = paint_beacon(blank(300, 400), centre, radii, code, supersample=2)
    for angle, size, digit, overlap, disk in distractors:
        d = radii[0] + size - overlap
        c = (centre[0] + d * math.cos(angle), centre[1] + d * math.sin(angle))
        if disk:
            paint_beacon(img, c, (size,), digit, supersample=2)
        else:
            y0, x0 = max(0, int(c[1] - size)), max(0, int(c[0] - size))
            img[y0:max(0, int(c[1] + size)), x0:max(0, int(c[0] + size))] = PRIMARIES[int(digit)]
    k = intrinsics(400, 300, 60.0)
    assert wrong(detect(img, None, k, rings=EVERY), {code: centre}) == []
