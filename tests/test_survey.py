"""The beacon survey: bundle adjustment of frames taken at unknown poses against a nominal map."""

import math
from dataclasses import replace

import numpy as np
import pytest

import omniloc
from omniloc.cli import main
from omniloc.deploy.map_error import perturb_map
from omniloc.geometry.camera import Camera
from omniloc.localize.alignment import align_2d
from omniloc.localize.survey import SurveyConfig, SurveyError, survey
from omniloc.render import render
from omniloc.world.model import Beacon, Room, World, default_world, load_world, world_to_toml

WORLD = default_world()


def drive_poses(world, n, lanes=(0.0,)):
    """A drive along the room, weaving across it and turning once per lane."""
    L, W = world.room.length, world.room.width
    t = np.linspace(0, 1, n)
    per = np.array_split(np.arange(n), len(lanes))
    out = []
    for k, (y0, idx) in enumerate(zip(lanes, per)):
        s = t[idx] if k % 2 == 0 else t[idx][::-1]
        s = (s - s.min()) / max(s.max() - s.min(), 1e-9)
        x = -(L / 2 - 0.6) + (L - 1.2) * s
        y = y0 + min(0.8, W / 2 - 0.6) * np.sin(4 * np.pi * s)
        out.append(np.column_stack([x, y, np.radians(360 * s + 90 * k)]))
    return np.concatenate(out)


def detections(world, poses, seed=0, tilt=(0.0, 0.0)):
    rng = np.random.default_rng(seed)
    camera = Camera.from_params(world.camera).with_tilt(tilt)
    rings = world.ring_counts
    options = {} if rings == (3,) else {"rings": rings}
    out = []
    for p in poses:
        frame = render(world, p, noise="realistic", rng=rng, camera=camera)
        out.append(omniloc.detect(frame.rgb, frame.depth, frame.camera.K, **options))
    return out


def aligned_error(xy, truth):
    """RMS distance [m] after the best rigid alignment of ``xy`` onto ``truth``."""
    g = align_2d(xy, truth)
    c, s = math.cos(g[2]), math.sin(g[2])
    a = xy @ np.array([[c, s], [-s, c]]) + g[:2]
    return float(np.sqrt(np.mean(np.sum((a - truth) ** 2, axis=1))))


def xy_of(world):
    return np.array([[b.x, b.y] for b in world.beacons])


@pytest.fixture(scope="module")
def drive():
    poses = drive_poses(WORLD, 120)
    return poses, detections(WORLD, poses, seed=1)


@pytest.fixture(scope="module")
def nominal():
    return perturb_map(WORLD, 0.02, np.random.default_rng(7))


def test_survey_recovers_the_map_from_a_20_mm_nominal_map(drive, nominal):
    poses, frames = drive
    sv = survey(frames, nominal)
    truth = xy_of(WORLD)
    assert aligned_error(xy_of(nominal), truth) > 0.015
    assert aligned_error(sv.xy, truth) < 0.001
    assert abs(sv.ceiling_height - WORLD.room.height) < 0.001
    assert sv.moved == () and sv.unseen == () and sv.estimated.all() and sv.frames_used == len(frames)
    assert np.all(sv.std < 0.001) and sv.rms_pixel < 0.5 and sv.outliers < 0.01 * sv.observations
    # the frames' poses come out too, in the same frame as the beacons
    g = align_2d(sv.xy, truth)
    c, s = math.cos(g[2]), math.sin(g[2])
    p = sv.poses[:, :2] @ np.array([[c, s], [-s, c]]) + g[:2]
    assert np.sqrt(np.mean(np.sum((p - poses[:, :2]) ** 2, axis=1))) < 0.002
    # the surveyed world is the nominal one with the new positions and height
    w = sv.world
    assert w.codes == nominal.codes and w.room.length == nominal.room.length
    assert np.array_equal(xy_of(w), sv.xy) and w.room.height == sv.ceiling_height


def test_same_frames_same_survey(drive, nominal):
    a = survey(drive[1], nominal)
    b = survey(drive[1], nominal)
    assert np.array_equal(a.xy, b.xy) and a.ceiling_height == b.ceiling_height


def test_moved_beacons_are_flagged(drive, nominal):
    # the beacons of the true world are where they were; the nominal map says two are 0.3 m elsewhere
    moved = list(nominal.beacons)
    for i, (dx, dy) in ((2, (0.3, 0.0)), (9, (0.0, -0.3 / math.sqrt(2)))):
        b = moved[i]
        moved[i] = replace(b, x=b.x + dx, y=b.y + dy)
    off = replace(nominal, beacons=tuple(moved))
    sv = survey(drive[1], off)
    assert sv.moved == (2, 9)
    assert aligned_error(sv.xy, xy_of(WORLD)) < 0.001
    assert sv.shift_m[2] == pytest.approx(0.3, abs=0.06)
    # a stricter threshold flags beacons by the nominal map's own 20 mm errors too
    strict = survey(drive[1], off, config=SurveyConfig(nominal_std_m=0.001))
    assert set(strict.moved) > {2, 9} and set(strict.moved) == set(np.flatnonzero(strict.shift_m > 0.01))


def test_unknown_tilt_is_estimated():
    poses = drive_poses(WORLD, 90)
    frames = detections(WORLD, poses, seed=2, tilt=(1.5, -1.0))
    nominal = perturb_map(WORLD, 0.02, np.random.default_rng(3))
    sv = survey(frames, nominal)
    assert sv.tilt_deg == pytest.approx((1.5, -1.0), abs=0.02)
    assert aligned_error(sv.xy, xy_of(WORLD)) < 0.001
    assert sv.world.camera.tilt_deg == pytest.approx((1.5, -1.0), abs=0.02)
    held = survey(frames, nominal, config=SurveyConfig(estimate_tilt=False))
    assert math.isnan(held.tilt_std_deg[0])
    assert aligned_error(held.xy, xy_of(WORLD)) > 3 * aligned_error(sv.xy, xy_of(WORLD))


def test_anchors_fix_the_gauge(drive, nominal):
    truth = xy_of(WORLD)
    two = survey(drive[1], nominal, anchors={0: tuple(truth[0]), 6: tuple(truth[6])})
    assert np.sqrt(np.mean(np.sum((two.xy - truth) ** 2, axis=1))) < 0.001  # no alignment needed
    one = survey(drive[1], nominal, anchors={5: (0.19, 0.24)})
    assert one.xy[5] == pytest.approx((0.19, 0.24), abs=1e-9)
    assert aligned_error(one.xy, truth) < 0.001


def test_repeated_codes_are_told_apart_by_the_nominal_map():
    # two copies of six codes, each pair far apart along a 16 m hall
    codes = ["121", "123", "131", "132", "212", "213"]
    beacons = [Beacon(c, -7.2 + 1.2 * k, 0.4 * (-1) ** k) for k, c in enumerate(codes)]
    beacons += [Beacon(c, 0.6 + 1.2 * k, -0.4 * (-1) ** k) for k, c in enumerate(codes)]
    world = World(room=Room(16.0, 3.0, 4.0), beacons=tuple(beacons))
    poses = drive_poses(world, 140)
    frames = detections(world, poses, seed=4)
    nominal = perturb_map(world, 0.02, np.random.default_rng(5))
    sv = survey(frames, nominal)
    assert sv.estimated.all() and sv.moved == ()
    assert aligned_error(sv.xy, xy_of(world)) < 0.001


def test_unseen_and_rarely_seen_beacons_keep_their_nominal_place(drive, nominal):
    extra = replace(nominal, room=replace(nominal.room, length=12.0),
                    beacons=nominal.beacons + (Beacon("121", 5.7, 1.0),))
    sv = survey(drive[1], extra)
    assert sv.unseen == (12,) and not sv.estimated[12]
    assert tuple(sv.xy[12]) == (5.7, 1.0) and np.isnan(sv.std[12]).all()
    few = survey(drive[1], nominal, config=SurveyConfig(min_views=50))
    rare = list(few.rarely_seen)
    assert {i for i in range(12) if few.views[i] < 50} <= set(rare) and few.estimated.sum() >= 2
    assert np.isnan(few.std[rare]).all() and np.array_equal(few.xy[rare], xy_of(nominal)[rare])


def test_bad_input_is_a_survey_error(drive, nominal):
    frames = drive[1]
    with pytest.raises(SurveyError, match="no frames"):
        survey([], nominal)
    with pytest.raises(SurveyError, match="none of the 3 frames"):
        survey([[], [], []], nominal)
    with pytest.raises(SurveyError, match="anchor 40"):
        survey(frames, nominal, anchors={40: (0, 0)})
    with pytest.raises(SurveyError, match="anchor 1"):
        survey(frames, nominal, anchors={1: (0, "x")})
    with pytest.raises(SurveyError, match="min_views"):
        SurveyConfig(min_views=0)
    with pytest.raises(SurveyError, match="loss"):
        SurveyConfig(loss="l3")


def test_survey_config_takes_numpy_scalars():
    """numpy scalars count as the numbers they hold (omniloc.validate): np.float32 and np.int64 were refused."""
    from omniloc.errors import InputTypeError

    cfg = SurveyConfig(pixel_std=np.float32(0.25), gate_m=np.int64(1), min_views=np.int64(3), estimate_tilt=np.bool_(False))
    assert (cfg.pixel_std, cfg.gate_m, cfg.min_views, cfg.estimate_tilt) == (0.25, 1.0, 3, False)
    assert type(cfg.min_views) is int and type(cfg.estimate_tilt) is bool
    with pytest.raises(SurveyError, match="SurveyConfig.gate_m: must be > 0"):
        SurveyConfig(gate_m=np.float64(0))
    with pytest.raises(InputTypeError, match="SurveyConfig.pixel_std: expected a number, got str"):
        SurveyConfig(pixel_std="0.1")


def test_cli_survey_of_a_recorded_sequence(tmp_path, nominal, capsys):
    from omniloc.io.files import write_camera_json
    from omniloc.io.sequence import write_frame

    seq = tmp_path / "run"
    seq.mkdir()
    rng = np.random.default_rng(8)
    for i, pose in enumerate(drive_poses(WORLD, 60)):
        frame = render(WORLD, pose, noise="realistic", rng=rng)
        write_frame(seq, i, frame.rgb, frame.depth)
    write_camera_json(seq / "camera.json", Camera.from_params(WORLD.camera))
    nom = tmp_path / "nominal.toml"
    nom.write_text(world_to_toml(nominal))
    out = tmp_path / "surveyed.toml"
    assert main(["survey", "--frames", str(seq), "--world", str(nom), "--out", str(out), "--json",
                 str(tmp_path / "s.json")]) == 0
    text = capsys.readouterr().out
    assert "ceiling height" in text and "moved: none" in text
    surveyed = load_world(out)
    assert aligned_error(xy_of(surveyed), xy_of(WORLD)) < 0.001
    assert abs(surveyed.room.height - WORLD.room.height) < 0.001
    for argv, word in ((["--anchor", "3"], "--anchor"), (["--anchor", "99=0,0"], "--anchor"),
                       (["--moved", "10"], "--moved"), (["--out", str(tmp_path / "x.json")], "--out")):
        base = ["survey", "--frames", str(seq), "--world", str(nom), "--out", str(out)]
        assert main(base + argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and word in err
    assert main(["survey", "--frames", str(tmp_path / "none"), "--world", str(nom), "--out", str(out)]) == 2
    assert "no such directory" in capsys.readouterr().err


def test_analytic_jacobian_matches_finite_differences(drive, nominal):
    from scipy.optimize._numdiff import approx_derivative

    from omniloc.localize import survey as s

    cfg = SurveyConfig()
    frames, camera, _ = s._check_inputs(drive[1][:25], nominal, None, None)
    poses, tilt = s._initial_poses(frames, nominal, camera, cfg)
    obs, _ = s._associate(frames, poses, nominal, camera, tilt, cfg.gate_m)
    pb, x0, _ = s._build(obs, poses, sorted({j for _, j, _ in obs}), nominal, camera, cfg, (0.4, -0.3))
    x = x0 + np.random.default_rng(0).normal(0, 1e-3, x0.shape)
    x[-2:] = np.radians([0.5, -0.2])  # a tilt away from zero
    analytic = s._jacobian(x, pb).toarray()
    numeric = approx_derivative(lambda p: s._residuals(p, pb), x, method="3-point",
                                sparsity=s._sparsity(pb)).toarray()
    assert np.abs(analytic - numeric).max() < 1e-5 * np.abs(numeric).max()
    assert not analytic[s._sparsity(pb).toarray() == 0].any()


def test_cli_survey_takes_the_world_mount_for_an_intrinsics_only_camera(tmp_path, capsys):
    """camera.json without T_robot_camera (it is optional): the world's [camera] mount, as locate --frames."""
    import json

    from omniloc.io.files import write_camera_json
    from omniloc.io.sequence import write_frame

    seq = tmp_path / "run"
    seq.mkdir()
    for i, pose in enumerate(drive_poses(WORLD, 40)):
        frame = render(WORLD, pose)
        write_frame(seq, i, frame.rgb, frame.depth)
    write_camera_json(seq / "camera.json", Camera.from_params(WORLD.camera))
    nom = tmp_path / "nominal.toml"
    nom.write_text(world_to_toml(WORLD))
    assert main(["survey", "--frames", str(seq), "--world", str(nom), "--out", str(tmp_path / "full.toml")]) == 0
    full = json.loads((seq / "camera.json").read_text())
    (seq / "camera.json").write_text(json.dumps({k: full[k] for k in ("width", "height", "K")}))
    capsys.readouterr()
    assert main(["survey", "--frames", str(seq), "--world", str(nom), "--out", str(tmp_path / "bare.toml")]) == 0, \
        capsys.readouterr().err
    assert (tmp_path / "bare.toml").read_text() == (tmp_path / "full.toml").read_text()
