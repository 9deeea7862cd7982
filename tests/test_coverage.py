"""Visibility and coverage: geometry of the camera footprint and the default layout."""

import math

import numpy as np
import pytest

from omniloc.world.coverage import coverage, pose_grid, spread_m, visible_beacons, visible_mask
from omniloc.geometry.camera import Camera
from omniloc.world.model import Beacon, CameraParams, Room, World, default_world


def single(x, y, r=0.1, height=4.0, camera=CameraParams()):
    return World(room=Room(10, 10, height), beacons=(Beacon("121", x, y, (r, r * 0.6, r * 0.3)),), camera=camera)


def test_beacon_overhead_is_visible_and_far_one_is_not():
    assert visible_beacons(single(0.0, 0.0), (0, 0, 0)) == [0]
    assert visible_beacons(single(4.0, 4.0), (0, 0, 0)) == []


def test_visibility_edge_matches_footprint():
    # Camera 0.1 m up, ceiling 4 m: the image's half-height covers 3.9 * 240 / f metres.
    cam = Camera.from_params(CameraParams())
    f = cam.K[0, 0]
    half_h = 3.9 * 240 / f  # along robot x (image vertical) at heading 0
    r = 0.1
    inside = half_h - r - 0.02
    outside = half_h - r + 0.02
    assert visible_beacons(single(inside, 0.0, r), (0, 0, 0)) == [0]
    assert visible_beacons(single(outside, 0.0, r), (0, 0, 0)) == []
    # turned 90 degrees, the wide image side lies along world x
    assert visible_beacons(single(outside, 0.0, r), (0, 0, math.pi / 2)) == [0]


def test_tilted_camera_shifts_view():
    w = single(0.0, 0.0, 0.1)
    cam = Camera.from_params(CameraParams()).with_tilt((0.0, 20.0))
    assert visible_mask(w, (0, 0, 0))[0, 0]
    # a 20 degree pitch moves the view ~1.4 m: a beacon at the old edge goes out of view
    edge = World(room=Room(10, 10, 4), beacons=(Beacon("121", -1.5, 0.0, (0.1, 0.06, 0.03)),))
    assert visible_mask(edge, (0, 0, 0))[0, 0] != visible_mask(edge, (0, 0, 0), cam)[0, 0]


def test_spread():
    assert spread_m([[0, 0], [1, 0], [2, 0]]) == pytest.approx(0.0, abs=1e-12)
    assert spread_m([[0, 0], [1, 0]]) == 0.0
    assert spread_m([[0, 0], [1, 0], [0, 1]]) > 0.1


def test_pose_grid_respects_margin():
    w = default_world()
    xs, ys, th, poses = pose_grid(w, step=0.5, headings=4, margin=0.25)
    assert xs.min() == pytest.approx(-3.75) and xs.max() == pytest.approx(3.75)
    assert ys.min() == pytest.approx(-1.25) and ys.max() == pytest.approx(1.25)
    assert poses.shape == (len(xs), len(ys), 4, 3)
    assert np.all(th > -math.pi) and np.all(th <= math.pi)
    with pytest.raises(ValueError, match="margin"):
        pose_grid(w, margin=2.0)


def test_default_world_coverage():
    """The default layout: every pose 0.25 m from the walls sees >= 2 complete beacons at every
    heading, and almost all see >= 3 non-collinear ones. Three everywhere is impossible with twelve
    beacons and this camera (docs/coverage.md gives the bound)."""
    cov = coverage(default_world(), step=0.1, headings=36)
    assert cov.min_visible >= 2
    assert cov.fraction_good >= 0.995
    assert cov.median_visible >= 4
    # the scenario paths of the paper (start to the targets) are covered fully
    w = default_world()
    t = np.linspace(0, 1, 50)[:, None]
    for target in ((3.0, 1.0), (2.0, 1.0)):
        path = t * np.array(target)
        for heading in np.linspace(-math.pi, math.pi, 24, endpoint=False):
            poses = np.column_stack([path, np.full(len(path), heading)])
            assert (visible_mask(w, poses).sum(axis=1) >= 3).all()


def test_three_everywhere_is_impossible():
    """The bound of docs/coverage.md: 12 beacons cannot triple-cover the long edges at every heading."""
    w = default_world()
    cam = Camera.from_params(w.camera)
    depth = w.room.height - w.camera.mount_height
    r = (cam.height / 2 - 1) / cam.K[1, 1] * depth - w.beacons[0].outer_radius
    edge_y = w.room.width / 2 - 0.25
    per_beacon = 4 * math.sqrt(r * r - edge_y**2)
    assert len(w.beacons) * per_beacon < 3 * 2 * (w.room.length - 0.5)
    # and the disk model is right: a beacon just inside r is visible at all headings, just outside is not
    headings = np.linspace(-math.pi, math.pi, 72, endpoint=False)
    for dist, expect in ((r - 0.01, True), (r + 0.01, False)):
        one = World(room=Room(10, 10, 4), beacons=(Beacon("121", dist, 0.0),))
        poses = np.column_stack([np.zeros((72, 2)), headings])
        assert visible_mask(one, poses).all() == expect


def _visible_mask_reference(world, poses, camera):
    """Every beacon against every pose, in plain numpy (24 edge samples of the outer disk)."""
    poses = np.atleast_2d(poses)
    phi = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    out = np.zeros((len(poses), len(world.beacons)), dtype=bool)
    R, t = camera.T_robot_camera[:3, :3], camera.T_robot_camera[:3, 3]
    for p, (x, y, th) in enumerate(poses):
        c, s = math.cos(th), math.sin(th)
        for j, b in enumerate(world.beacons):
            ex = b.x + b.outer_radius * np.cos(phi) - x
            ey = b.y + b.outer_radius * np.sin(phi) - y
            pr = np.stack([c * ex + s * ey, -s * ex + c * ey, np.full_like(ex, world.room.height)], -1)
            pc = (pr - t) @ R
            z = pc[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = camera.K[0, 0] * pc[:, 0] / z + camera.K[0, 2]
                v = camera.K[1, 1] * pc[:, 1] / z + camera.K[1, 2]
            out[p, j] = bool(np.all((z > 0) & (u >= 0.5) & (u <= camera.width - 1.5)
                                    & (v >= 0.5) & (v <= camera.height - 1.5)))
    return out


@pytest.mark.parametrize("tilt", [(0.0, 0.0), (3.0, -5.0)])
def test_visible_mask_matches_every_beacon_against_every_pose(tilt):
    rng = np.random.default_rng(11)
    beacons = tuple(Beacon("121", float(x), float(y), (float(r), float(r) * 0.6, float(r) * 0.3))
                    for x, y, r in zip(rng.uniform(-9, 9, 150), rng.uniform(-4, 4, 150), rng.uniform(0.05, 0.3, 150)))
    world = World(room=Room(20, 10, 3.5), beacons=beacons, camera=CameraParams(tilt_deg=tilt))
    camera = Camera.from_params(world.camera)
    poses = np.column_stack([rng.uniform(-9, 9, 60), rng.uniform(-4, 4, 60), rng.uniform(-math.pi, math.pi, 60)])
    expect = _visible_mask_reference(world, poses, camera)
    got = visible_mask(world, poses, camera)
    assert expect.sum() > 100  # the test sees plenty of beacons
    np.testing.assert_array_equal(got, expect)


def test_footprint_reach_bounds_every_visible_centre():
    from omniloc.world.coverage import footprint_reach

    cam = Camera.from_params(CameraParams(tilt_deg=(4.0, 2.0)))
    reach = footprint_reach(cam, 4.0)
    # the image corners on the ceiling are at most the reach away, and it is not loose
    f = cam.K[0, 0]
    assert 3.9 * math.hypot(320, 240) / f < reach < 3.9 * math.hypot(320, 240) / f + 0.5
    assert footprint_reach(Camera.from_params(CameraParams(hfov_deg=179.0)), 4.0) > 100


def test_coverage_of_a_large_map_is_bounded():
    """A 2,000-beacon map: coverage streams one grid column at a time and looks only at nearby beacons."""
    xs, ys = np.meshgrid(np.linspace(-39.5, 39.5, 50), np.linspace(-19.5, 19.5, 40), indexing="ij")
    beacons = tuple(Beacon("121", float(x), float(y)) for x, y in zip(xs.ravel(), ys.ravel()))
    world = World(room=Room(80, 40, 4), beacons=beacons)
    assert len(beacons) == 2000
    cov = coverage(world, step=1.0, headings=4)
    assert cov.counts.shape == (81, 41, 4)
    assert cov.min_visible >= 1 and cov.counts.max() <= 30
    idx = [(0, 0, 0), (40, 20, 1), (80, 40, 3), (13, 7, 2), (66, 33, 0)]
    poses = np.array([[cov.xs[i], cov.ys[j], cov.thetas[k]] for i, j, k in idx])
    ref = _visible_mask_reference(world, poses, Camera.from_params(world.camera))
    np.testing.assert_array_equal([cov.counts[i] for i in idx], ref.sum(axis=1))
    np.testing.assert_array_equal(visible_mask(world, poses), ref)


def test_pose_grid_limits_are_input_errors():
    from omniloc.errors import InputError

    w = default_world()
    for kwargs in ({"step": float("inf")}, {"step": -1.0}, {"headings": 0}, {"margin": float("nan")},
                   {"margin": -1.0}, {"step": 0.001, "headings": 1000}):
        with pytest.raises(InputError):
            pose_grid(w, **kwargs)
