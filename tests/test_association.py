"""Association of detections with map beacons on large maps with reused codes (through the code index)."""

import itertools
import math

import numpy as np
import pytest

from omniloc.geometry.camera import Camera
from omniloc.localize.association import hypotheses, inliers, map_index
from omniloc.localize.estimate import estimate_pose
from omniloc.world.coverage import visible_mask
from omniloc.world.layout import tiled_world
from omniloc.world.model import Room

from synthetic import synthetic_detections


def _random_code_world(room, pitch, rings, seed):
    """A tiled world whose codes are assigned in a random order: repeated arrangements are unlikely."""
    return tiled_world(room, pitch, rings, seed=seed)


def _poses_in_view(world, n, seed, at_least=3):
    cam = Camera.from_params(world.camera)
    rng = np.random.default_rng(seed)
    half = np.array([world.room.length / 2 - 0.3, world.room.width / 2 - 0.3])
    out = []
    while len(out) < n:
        p = np.array([*rng.uniform(-half, half), rng.uniform(-math.pi, math.pi)])
        if visible_mask(world, p, cam)[0].sum() >= at_least:
            out.append(p)
    return out


def _brute_best(src, codes, world, thr):
    """Every pair of correspondences proposes a pose; the most inliers any pose gets (the quadratic reference)."""
    xy = np.array([[b.x, b.y] for b in world.beacons])
    corr = [(i, j) for i, c in enumerate(codes) for j, b in enumerate(world.beacons) if b.code == c]
    best = 0
    for (i1, j1), (i2, j2) in itertools.combinations(corr, 2):
        if i1 == i2 or j1 == j2:
            continue
        ds, dq = src[i2] - src[i1], xy[j2] - xy[j1]
        if abs(math.hypot(*ds) - math.hypot(*dq)) > 2 * thr:
            continue
        th = math.atan2(ds[0] * dq[1] - ds[1] * dq[0], ds @ dq)
        c, s = math.cos(th), math.sin(th)
        t = (xy[j1] + xy[j2]) / 2 - np.array([[c, -s], [s, c]]) @ ((src[i1] + src[i2]) / 2)
        world_pts = src @ np.array([[c, -s], [s, c]]).T + t
        used, n = set(), 0
        for i, w in enumerate(world_pts):
            d = [(math.hypot(*(xy[j] - w)), j) for j, b in enumerate(world.beacons) if b.code == codes[i]]
            d = [x for x in d if x[0] <= thr and x[1] not in used]
            if d:
                used.add(min(d)[1])
                n += 1
        best = max(best, n)
    return best


def _robot_frame(world, pose, idx):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    xy = np.array([[world.beacons[j].x, world.beacons[j].y] for j in idx]) - pose[:2]
    return np.column_stack([c * xy[:, 0] + s * xy[:, 1], -s * xy[:, 0] + c * xy[:, 1]])


def test_hypotheses_find_the_best_pose_of_the_quadratic_reference():
    world = tiled_world(Room(16.0, 8.0, 3.0), 1.25, 5)  # 48 codes on 90 beacons: reused
    index, ids = map_index(world.codes, [[b.x, b.y] for b in world.beacons])
    rng = np.random.default_rng(4)
    for pose in _poses_in_view(world, 8, 1):
        vis = np.flatnonzero(visible_mask(world, pose)[0])
        src = _robot_frame(world, pose, vis) + rng.normal(0, 0.001, (len(vis), 2))
        codes = [world.beacons[j].code for j in vis]
        if rng.random() < 0.5:  # an outlier: a detection moved 0.5 m
            src[0] += 0.5
        det = np.array([ids[c] for c in codes])
        poses, counts, costs = hypotheses(src, det, index, 0.01)
        assert counts.max() == _brute_best(src, codes, world, 0.01)
        k = int(np.argmax(counts))
        assert counts[k] >= len(vis) - 1
        sel, mapi, _ = inliers(src, det, index, 0.01, poses[k])
        assert len(sel) == counts[k]


def test_periodic_codes_are_ambiguous_without_a_prior_and_right_with_one():
    world = tiled_world(Room(40.0, 20.0, 3.0), 1.25, 5)  # codes assigned in a regular order: the views repeat
    cam = Camera.from_params(world.camera)
    ambiguous = 0
    for k, pose in enumerate(_poses_in_view(world, 6, 2)):
        dets = synthetic_detections(world, pose, cam, rng=np.random.default_rng(k))
        free = estimate_pose(dets, world, cam)
        if free.ok:
            assert math.hypot(free.x - pose[0], free.y - pose[1]) < 0.01
        else:
            ambiguous += 1
            assert "ambiguous" in free.reason and "give a prior" in free.reason
        fix = estimate_pose(dets, world, cam, prior=(pose[0] + 0.2, pose[1] - 0.1, pose[2] + 0.05))
        assert fix.ok and math.hypot(fix.x - pose[0], fix.y - pose[1]) < 0.01
    assert ambiguous >= 1


@pytest.mark.parametrize("seed", [0, 1])
def test_random_codes_on_a_large_map_localize_without_a_prior(seed):
    world = _random_code_world(Room(40.0, 20.0, 3.0), 1.25, 5, seed)
    cam = Camera.from_params(world.camera)
    for k, pose in enumerate(_poses_in_view(world, 10, 10 + seed, at_least=4)):
        dets = synthetic_detections(world, pose, cam, rng=np.random.default_rng(k))
        fix = estimate_pose(dets, world, cam)
        assert fix.ok, fix.reason
        assert math.hypot(fix.x - pose[0], fix.y - pose[1]) < 0.01
        # a wrong prior far away does not pull the fix there: every detection fits only the true place
        far = estimate_pose(dets, world, cam, prior=(-pose[0], -pose[1], pose[2]))
        assert far.ok and math.hypot(far.x - pose[0], far.y - pose[1]) < 0.01
