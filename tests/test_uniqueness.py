"""Unique views: the check over a pose grid, the code repair, and localization without a prior."""

import math

import numpy as np
import pytest

from omniloc.geometry.camera import Camera
from omniloc.localize.association import count_rivals
from omniloc.localize.estimate import estimate_pose
from omniloc.world.layout import tiled_world
from omniloc.world.model import Beacon, Room, World, default_world
from omniloc.world.uniqueness import make_views_unique, view_uniqueness

from synthetic import synthetic_detections


def test_unique_codes_give_unique_views_with_margin_two():
    u = view_uniqueness(default_world())
    assert u.unique and u.margin == 2 and u.views > 10


def test_count_rivals_sees_a_repeated_pair_and_not_a_single_one():
    # two copies of the pair (121 at 0, 131 one metre east), far apart; a third 121 with no partner
    codes = ["121", "131", "121", "131", "121"]
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [20.0, 5.0], [21.0, 5.0], [-20.0, -5.0]])
    assert list(count_rivals([[0, 1], [2, 3]], codes, xy)) == [1, 1]
    xy[3] = [20.0, 6.0]  # the copy now stands north: a turned copy is still a rival place
    assert list(count_rivals([[0, 1]], codes, xy)) == [1]
    xy[3] = [21.3, 5.0]  # 1.3 m apart: no longer the same view
    assert list(count_rivals([[0, 1]], codes, xy)) == [0]


def test_periodic_codes_are_repaired_until_every_view_is_unique():
    world = tiled_world(Room(24.0, 12.0, 3.0), 1.25, 5)  # codes in lattice order: the arrangement repeats
    before = view_uniqueness(world)
    assert not before.unique and before.ambiguous_poses > 0 and before.examples
    fixed, after = make_views_unique(world, seed=0, rounds=30)
    assert after.unique and after.margin is not None and after.margin <= 3
    assert [b.x for b in fixed.beacons] == [b.x for b in world.beacons]  # only codes change
    cam = Camera.from_params(fixed.camera)
    for k, pose in enumerate(before.examples):  # the formerly ambiguous poses now localize without a prior
        dets = synthetic_detections(fixed, np.array(pose), cam, rng=np.random.default_rng(k))
        if len(dets) < 2:
            continue
        fix = estimate_pose(dets, fixed, cam)
        assert fix.ok, fix.reason
        assert math.hypot(fix.x - pose[0], fix.y - pose[1]) < 0.01


def test_bad_max_k_is_an_input_error():
    from omniloc.errors import InputError

    with pytest.raises(InputError, match="max_k"):
        view_uniqueness(default_world(), max_k=1)


def test_no_repair_round_starts_after_the_deadline():
    import time

    world = tiled_world(Room(16.0, 8.0, 3.0), 1.25, 5)  # periodic codes: ambiguous views
    same, check = make_views_unique(world, seed=0, deadline=time.monotonic() - 1.0)
    assert same is world and not check.unique  # checked once, never changed
    fixed, _ = make_views_unique(world, seed=0, rounds=1)
    assert fixed is not world


def test_views_on_a_fine_grid_are_the_coarse_ones_and_more():
    """Every view of the coarse grid is on a grid with half its step and twice its headings
    (the coarse poses are among the fine ones); the fine grid finds views between them."""
    from omniloc.world.uniqueness import _views

    world = tiled_world(Room(12.0, 6.0, 3.0), 1.25, 5, seed=1)
    coarse, fine = _views(world, 0.5, 8, 0.25), _views(world, 0.25, 16, 0.25)
    as_set = lambda vs: {vs.members(v) for v in range(len(vs.lens))}  # noqa: E731
    assert as_set(coarse) < as_set(fine)
    assert fine.n_poses.sum() <= fine.poses and coarse.n_poses.sum() <= coarse.poses


def test_subsets_listed_by_chunks_are_the_same(monkeypatch):
    import omniloc.world.uniqueness as uniqueness

    world = tiled_world(Room(12.0, 6.0, 3.0), 1.25, 5, seed=1)
    vs = uniqueness._views(world, 0.5, 8, 0.25)
    whole = uniqueness._subsets(vs, 3, len(world.beacons))
    monkeypatch.setattr(uniqueness, "_SUBSETS_PER_CHUNK", 7)  # a few views per chunk
    assert np.array_equal(uniqueness._subsets(vs, 3, len(world.beacons)), whole)
    assert len(whole) == len(set(whole.tolist())) and np.all(np.diff(whole) > 0)


def test_views_listed_by_chunks_of_positions_are_the_same(monkeypatch):
    import omniloc.world.uniqueness as uniqueness

    world = tiled_world(Room(12.0, 6.0, 3.0), 1.25, 5, seed=1)
    whole = uniqueness._views(world, 0.25, 8, 0.25)
    monkeypatch.setattr(uniqueness, "_POSES_PER_CHUNK", 8 * 37)  # 37 positions per chunk
    parts = uniqueness._views(world, 0.25, 8, 0.25)

    def table(vs):
        return {vs.members(v): (int(vs.n_poses[v]), int(vs.first[v])) for v in range(len(vs.lens))}

    assert table(parts) == table(whole)
    assert 0 < whole.n_poses.sum() <= whole.poses  # each pose in one view at most (views of two or more)
