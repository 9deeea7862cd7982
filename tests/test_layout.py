"""Layout proposal: its kernels against plain references, its results against coverage(), the world file, the CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omniloc.cli import main
from omniloc.errors import InputError
from omniloc.world.coverage import coverage, footprint_reach, pose_grid, view_counts, visible_mask
from omniloc.io.plots import plot_layout
from omniloc.world.layout import LayoutConfig, default_radii, inner_reach, propose_layout
from omniloc.geometry.camera import Camera
from omniloc.world.model import (Beacon, CameraParams, Room, World, WorldError, code_reuse_spacing, default_world,
                           load_world, valid_codes, world_from_dict, world_to_dict, world_to_toml)
from plot_checks import assert_real_plot

FAST = LayoutConfig(step=0.3, headings=8, check_step=0.2, check_headings=8, iterations=200)


# --------------------------------------------------------------------------- kernels vs references


def test_inner_reach_bounds_the_beacons_in_view_at_every_heading():
    world = default_world()
    cam = Camera.from_params(world.camera)
    r = world.beacons[0].outer_radius
    reach = inner_reach(cam, world.room.height, r)
    assert 0 < reach < footprint_reach(cam, world.room.height)
    # beacons just inside the reach are in view at every heading, and some just outside it are not
    rng = np.random.default_rng(0)
    thetas = np.linspace(-np.pi, np.pi, 73)
    for d, all_in in ((0.99 * reach, True), (1.03 * reach, False)):
        phi = rng.uniform(-np.pi, np.pi, 40)
        centres = d * np.column_stack([np.cos(phi), np.sin(phi)])
        seen = np.array([view_counts([c], [r], [[0.0, 0.0]], thetas, cam, world.room.height)[0][0] for c in centres])
        assert seen.all() if all_in else not seen.all()


def test_view_counts_agree_with_coverage():
    world = default_world()
    cam = Camera.from_params(world.camera)
    cov = coverage(world, 0.3, 8, 0.25)
    X, Y = np.meshgrid(cov.xs, cov.ys, indexing="ij")
    xy = np.array([[b.x, b.y] for b in world.beacons])
    counts, spread = view_counts(xy, [b.outer_radius for b in world.beacons], np.column_stack([X.ravel(), Y.ravel()]),
                                 cov.thetas, cam, world.room.height)
    np.testing.assert_array_equal(counts.reshape(cov.counts.shape), cov.counts)
    np.testing.assert_array_equal(((counts >= 3) & (spread >= 0.1)).reshape(cov.good.shape), cov.good)
    with pytest.raises(InputError, match="outer"):
        view_counts(xy, [0.2], [[0.0, 0.0]], [0.0], cam, 4.0)


# --------------------------------------------------------------------------- proposals


def test_small_room_layout_covers_every_pose_and_reads_back(tmp_path):
    room = Room(3.0, 2.0, 3.0)
    layout = propose_layout(room, CameraParams(), config=FAST)
    world = layout.world
    assert layout.complete and layout.summary()["fraction_at_least_3"] == 1.0
    assert 3 <= len(world.beacons) <= layout.lattice_beacons
    # an independent check on a grid the search never saw
    cov = coverage(world, step=0.15, headings=12, margin=0.25)
    assert cov.fraction_good > 0.995
    assert all(b.code in valid_codes(3) for b in world.beacons)
    assert len(set(world.codes)) == len(world.codes)  # few beacons: one code each
    xy = np.array([[b.x, b.y] for b in world.beacons])
    gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))[np.triu_indices(len(xy), 1)]
    assert gaps.min() >= 2.5 * 0.20 - 0.002  # disks never touch
    path = tmp_path / "room.toml"
    path.write_text(world_to_toml(world))
    assert load_world(path) == world


def test_layout_guarantees_hold_by_independent_checks():
    """Coverage, codes and unique views of a layout with reused codes, checked by coverage(), visible_mask()
    and view_uniqueness() on grids the layout never used."""
    from omniloc.world.uniqueness import view_uniqueness

    layout = propose_layout(Room(6.0, 4.0, 2.6), CameraParams(), rings=None, config=FAST)
    world = layout.world
    assert len(set(world.codes)) < len(world.codes)  # codes reused
    assert 3 * 2 ** (min(world.ring_counts) - 2) < len(world.beacons)  # one ring fewer would not give one code each
    cov = coverage(world, step=0.13, headings=11, margin=0.25, min_spread=0.1)
    assert cov.fraction_good > 0.995 and cov.min_visible >= 2
    poses = pose_grid(world, 0.17, 7, 0.25)[3].reshape(-1, 3)
    vis = visible_mask(world, poses)
    codes = np.array(world.codes)
    for row in vis:  # no code twice in one view
        seen = codes[row]
        assert len(set(seen)) == len(seen)
    views = view_uniqueness(world, step=0.3, headings=8, margin=0.25)
    assert views.unique and layout.uniqueness.unique


def test_codes_are_reused_only_beyond_the_safe_spacing():
    room = Room(6.0, 1.5, 2.5)
    layout = propose_layout(room, CameraParams(), rings=3, config=FAST)
    world = layout.world
    assert layout.complete
    assert len(world.beacons) > 12
    spacing = code_reuse_spacing(world.room, world.camera)
    xy = np.array([[b.x, b.y] for b in world.beacons])
    pairs = [(i, j) for i in range(len(xy)) for j in range(i) if world.codes[i] == world.codes[j]]
    assert pairs
    assert all(math.dist(xy[i], xy[j]) > spacing + world.beacons[i].outer_radius for i, j in pairs)
    # and so two beacons with one code are never in view together anywhere on the floor
    poses = pose_grid(world, 0.2, 8, 0.0)[3]
    vis = visible_mask(world, poses.reshape(-1, 3))
    for i, j in pairs:
        assert not (vis[:, i] & vis[:, j]).any()
    assert world_from_dict(world_to_dict(world)) == world


def test_impossible_rooms_are_reported():
    with pytest.raises(ValueError, match="too little of the ceiling"):
        propose_layout(Room(3.0, 2.0, 0.5), CameraParams(hfov_deg=20.0), config=FAST)
    with pytest.raises(ValueError, match="--rings 3"):
        propose_layout(Room(7.0, 1.5, 2.5), CameraParams(), rings=2, config=FAST)
    with pytest.raises(ValueError, match="rings"):
        propose_layout(Room(), CameraParams(), rings=1, config=FAST)
    with pytest.raises(ValueError, match="radii"):
        propose_layout(Room(), CameraParams(), rings=3, radii=(0.2, 0.1), config=FAST)


def test_default_radii():
    assert default_radii(3) == (0.20, 0.13, 0.06)
    r = default_radii(4)
    assert len(r) == 4 and r[0] == 0.2 and all(a > b > 0 for a, b in zip(r, r[1:]))


# --------------------------------------------------------------------------- duplicate codes in world files


def _data(beacons):
    return {"room": {"length": 12.0, "width": 3.0, "height": 4.0},
            "beacons": [{"code": c, "x": x, "y": y} for c, x, y in beacons]}


def test_world_accepts_a_repeated_code_only_far_apart():
    spacing = code_reuse_spacing(Room(12.0, 3.0, 4.0), CameraParams())
    far = spacing + 0.2 + 0.01
    w = world_from_dict(_data([("121", -far / 2, 0.0), ("123", 0.0, 0.0), ("121", far / 2, 0.0)]))
    assert w.codes == ("121", "123", "121")
    near = spacing + 0.2 - 0.01
    with pytest.raises(WorldError, match=r"beacons\[2\]\.code: '121' is already used by beacons\[0\]") as info:
        world_from_dict(_data([("121", -near / 2, 0.0), ("123", 0.0, 0.0), ("121", near / 2, 0.0)]))
    assert "apart" in str(info.value)


def test_reuse_spacing_is_the_footprint_diagonal_and_grows_with_tilt():
    room, cam = Room(8.0, 3.0, 4.0), CameraParams()
    d = room.height - cam.mount_height
    half_w = d * math.tan(math.radians(30))
    assert code_reuse_spacing(room, cam) == pytest.approx(2 * math.hypot(half_w, half_w * 0.75))
    assert code_reuse_spacing(room, CameraParams(tilt_deg=(2.0, 0.0))) > code_reuse_spacing(room, cam)


# --------------------------------------------------------------------------- CLI


def test_cli_writes_a_world_file_and_plot(tmp_path, capsys):
    out, png = tmp_path / "w.toml", tmp_path / "w.png"
    rc = main(["layout", "--room", "3,2,3", "--camera", "640,480,60", "--mount-height", "0.1",
               "--iterations", "200", "--out", str(out), "--plot", str(png)])
    text = capsys.readouterr().out
    assert rc == 0
    world = load_world(out)
    assert world.room == Room(3.0, 2.0, 3.0) and len(world.beacons) >= 3
    assert "beacons" in text and "100.00 %" in text
    assert_real_plot(png)


@pytest.mark.parametrize("argv, text", [
    (["--room", "3,2"], "--room"),
    (["--room", "3,2,nan"], "--room"),
    (["--room", "3,2,-3"], "room.height"),
    (["--room", "3,2,3", "--camera", "640,480.5,60"], "--camera"),
    (["--room", "3,2,3", "--camera", "640,480,200"], "hfov"),
    (["--room", "3,2,3", "--mount-height", "3.5"], "--mount-height"),
    (["--room", "3,2,3", "--rings", "1"], "--rings"),
    (["--room", "3,2,3", "--rings", "7"], "--rings"),
    (["--room", "3,2,3", "--time-limit", "0"], "--time-limit"),
    (["--room", "3,2,3", "--radii", "0.2,x"], "--radii"),
    (["--room", "3,2,3", "--radii", "0.2,0.19,0.18"], "--radii: disk 2 is 0.95 of the radius"),
    (["--room", "3,2,3", "--rings", "4", "--radii", "0.2,0.1,0.05"], "--radii: 3 radii given"),
    (["--room", "3,2,3", "--lattices", "0"], "--lattices"),
])
def test_cli_bad_input_exits_2(tmp_path, argv, text, capsys):
    rc = main(["layout", *argv, "--out", str(tmp_path / "x.toml")])
    err = capsys.readouterr().err
    assert rc == 2 and text in err and err.count("\n") == 1


def test_plot_layout_marks_uncovered_poses(tmp_path):
    world = World(room=Room(3.0, 2.0, 3.0), beacons=(Beacon("121", 0.0, 0.0),))
    from omniloc.world.layout import Layout

    layout = Layout(world, coverage(world, 0.5, 4, 0.25), lattice_beacons=1)
    assert not layout.complete
    plot_layout(layout, tmp_path / "p.png")
    assert_real_plot(tmp_path / "p.png")


def test_draw_layout_draws_every_ring_and_code():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    from omniloc.io.plots import draw_layout

    world = World(room=Room(3.0, 2.0, 3.0), beacons=(Beacon("121", 0.5, 0.0), Beacon("31", -0.5, 0.2, (0.2, 0.1))))
    for labels in (True, False):
        fig, ax = plt.subplots()
        draw_layout(ax, world, labels=labels)
        disks = [p for p in ax.patches if isinstance(p, Circle)]
        assert len(disks) == 5 and sum(isinstance(p, Rectangle) for p in ax.patches) == 1
        assert sorted(d.radius for d in disks) == sorted(r for b in world.beacons for r in b.radii)
        assert sorted(t.get_text() for t in ax.texts) == (["121", "31"] if labels else [])
        assert ax.get_xlim()[0] < -1.5 and ax.get_xlim()[1] > 1.5 and ax.get_aspect() == 1.0
        plt.close(fig)


def test_rings_default_to_the_fewest_that_work():
    from omniloc.world.layout import TooFewCodes

    with pytest.raises(TooFewCodes) as info:
        propose_layout(Room(7.0, 1.5, 2.5), CameraParams(), rings=2, config=FAST)
    assert info.value.rings_needed == 3
    layout = propose_layout(Room(7.0, 1.5, 2.5), CameraParams(), rings=None, config=FAST)
    assert layout.complete and layout.summary()["rings"] == [3]


def test_time_limit_returns_the_best_complete_layout_so_far(monkeypatch):
    import omniloc.world.layout as layout_module

    clock = [0.0]
    monkeypatch.setattr(layout_module.time, "monotonic", lambda: clock[0])
    stages = []

    def progress(text):  # the limit passes as soon as the first complete layout is found
        stages.append(text)
        if "removing beacons" in text:
            clock[0] = 1e9

    room = Room(3.0, 2.0, 3.0)
    limited = propose_layout(room, CameraParams(), rings=3, config=FAST, time_limit=10.0, progress=progress)
    assert limited.complete and limited.uniqueness.unique
    assert sum("removing beacons" in s for s in stages) == 1
    assert any("lattice" in s for s in stages)


def test_cli_time_limit_without_a_layout_exits_1_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "w.toml"
    rc = main(["layout", "--room", "5,4,3", "--time-limit", "1e-9", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and "time limit" in err and err.count("\n") == 1
    assert not out.exists()


def test_time_limit_leaves_room_for_the_view_rounds_and_the_final_pass(monkeypatch):
    import omniloc.world.layout as layout_module

    clock = [0.0]

    def tick():  # every reading of the clock advances it 1 ms
        clock[0] += 1e-3
        return clock[0]

    monkeypatch.setattr(layout_module.time, "monotonic", tick)
    seen = {}
    real = layout_module.make_views_unique

    def spy(world, **kw):
        seen["deadline"] = kw["deadline"]
        seen["grid"] = (kw["step"], kw["headings"])
        return real(world, **kw)

    monkeypatch.setattr(layout_module, "make_views_unique", spy)
    limited = propose_layout(Room(3.0, 2.0, 3.0), CameraParams(), rings=3, config=FAST, time_limit=10.0)
    assert limited.complete
    assert seen["grid"] == (FAST.check_step, FAST.check_headings)  # unique views on the layout's check grid
    assert 0 < seen["deadline"] < 10.0005  # the limit (from 1 ms) less at least one pass over the check grid


def test_denser_lattices_thinned_never_give_more_beacons():
    room = Room(6.0, 2.0, 3.0)
    one = propose_layout(room, CameraParams(), rings=4, config=FAST)
    config = LayoutConfig(step=0.3, headings=8, check_step=0.2, check_headings=8, iterations=200, lattices=3)
    three = propose_layout(room, CameraParams(), rings=4, config=config)
    assert three.complete and len(three.world.beacons) <= len(one.world.beacons)
    again = propose_layout(room, CameraParams(), rings=4, config=config)  # deterministic
    assert [(b.code, b.x, b.y) for b in again.world.beacons] == [(b.code, b.x, b.y) for b in three.world.beacons]
    with pytest.raises(ValueError, match="lattices"):
        LayoutConfig(lattices=0)
