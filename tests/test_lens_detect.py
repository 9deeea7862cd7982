"""detect through a distorting lens: undistorted bearings, points and normals on frames rendered through it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omniloc.errors import InputError
from omniloc.geometry.distortion import distort, undistort
from omniloc.render import Camera, render
from omniloc.vision import detect
from omniloc.vision.lens import check_distortion, undistort_detections, undistorted_coordinates
from omniloc.world.model import CameraParams, World, default_world

ISSUE_LENS = (0.1, -0.2, 0.001, 0.001, 0.0)
BARREL = (-0.25, 0.05, 0.002, -0.001, 0.0)
PINCUSHION = (0.2, 0.05, -0.003, 0.002, -0.02)
POSES = [(0.3, 0.2, 0.4), (1.0, -0.5, 2.0), (-2.5, 1.0, -1.0)]
WORLD = default_world()


def lens_world(lens):
    c = WORLD.camera
    return World(room=WORLD.room, beacons=WORLD.beacons,
                 camera=CameraParams(c.width, c.height, c.hfov_deg, c.mount_height, distortion=lens))


def truth(world, camera, pose):
    """Ceiling normal and each beacon's centre in the camera frame [m]."""
    T = camera.T_world_camera(pose)
    R, t = T[:3, :3], T[:3, 3]
    return R.T @ np.array([0.0, 0.0, 1.0]), {b.code: R.T @ (np.array([b.x, b.y, world.room.height]) - t)
                                             for b in world.beacons}


def point_errors(dets, centres):
    """Each detection's point error [m]."""
    return [np.linalg.norm(np.array(d.point_camera) - centres[d.code]) for d in dets]


def errors(dets, normal, centres):
    """Largest point error [m], bearing error [rad] and normal error [rad] of ``dets``."""
    point = max(point_errors(dets, centres))
    bearing = max(math.acos(min(1.0, float(np.dot(d.bearing, centres[d.code] / np.linalg.norm(centres[d.code])))))
                  for d in dets)
    normal_err = max(math.acos(min(1.0, float(np.dot(d.normal_camera, normal)))) for d in dets)
    return point, bearing, normal_err


@pytest.mark.parametrize("lens", [ISSUE_LENS, BARREL, PINCUSHION])
@pytest.mark.parametrize("tilt", [(0.0, 0.0), (2.0, -3.0)])
def test_exact_frames_through_a_lens_match_the_truth_as_pinhole_frames_do(lens, tilt):
    world = lens_world(lens)
    camera = Camera.from_params(world.camera).with_tilt(tilt)
    pinhole = camera.with_distortion((0.0,) * 5)
    for pose in POSES:
        normal, centres = truth(world, camera, pose)
        frame = render(world, pose, camera=camera)
        dets = detect(frame.rgb, frame.depth, camera.K, distortion=lens)
        ref = detect(*(lambda f: (f.rgb, f.depth))(render(world, pose, camera=pinhole)), pinhole.K)
        assert len(dets) >= 3 and len(ref) >= 3, pose  # a barrel lens sees more beacons, a pincushion fewer
        point, bearing, normal_err = errors(dets, normal, centres)
        ref_point, ref_bearing, _ = errors(ref, normal, centres)
        # the centre of a disk's area drawn by the lens, corrected for the lens (see
        # omniloc.vision.lens._centres), is as good as the pinhole's but near the edge
        # of a strong lens, where the disk's image is far from round
        assert point < ref_point + 0.6e-3 and point < 1.5e-3, (pose, point, ref_point)
        assert np.mean(point_errors(dets, centres)) < np.mean(point_errors(ref, centres)) + 0.15e-3
        assert bearing < ref_bearing + 1.2e-4, (pose, bearing, ref_bearing)
        assert normal_err < 1e-5, (pose, normal_err)
        for d in dets:
            assert d.range_m == pytest.approx(np.linalg.norm(d.point_camera), rel=1e-12)
        # ignoring the lens is far worse: what the layer is for
        ignored = detect(frame.rgb, frame.depth, camera.K)
        assert errors(ignored, normal, centres)[0] > 3 * point


def test_image_measurements_stay_in_the_distorted_image():
    world = lens_world(ISSUE_LENS)
    camera = Camera.from_params(world.camera)
    frame = render(world, POSES[1], camera=camera)
    dets = detect(frame.rgb, frame.depth, camera.K, distortion=ISSUE_LENS)
    plain = detect(frame.rgb, frame.depth, camera.K)
    _, centres = truth(world, camera, POSES[1])
    for d, p in zip(dets, plain):
        assert (d.code, d.u, d.v, d.radii_px, d.n_pixels) == (p.code, p.u, p.v, p.radii_px, p.n_pixels)
        # the centre is where the lens draws the beacon, not its pinhole projection
        assert np.hypot(*(camera.project(centres[d.code]) - (d.u, d.v))) < 0.3
    assert max(np.hypot(*(camera.project(centres[d.code]) - pinhole_uv))
               for d in dets for pinhole_uv in [camera.with_distortion((0.0,) * 5).project(centres[d.code])]) > 3


def test_bearings_round_trip_to_the_centres_and_match_opencv():
    world = lens_world(PINCUSHION)
    camera = Camera.from_params(world.camera).with_tilt((1.0, 1.0))
    frame = render(world, POSES[0], camera=camera)
    dets = detect(frame.rgb, frame.depth, camera.K, distortion=PINCUSHION)
    _, centres = truth(world, camera, POSES[0])
    uv = np.array([(d.u, d.v) for d in dets])
    b = np.array([d.bearing for d in dets])
    xy = b[:, :2] / b[:, 2:]
    # forward through the lens and K: the detected centre, less the tenths of a pixel
    # by which a lens moves a disk's area centre off the image of its centre
    back = distort(xy, PINCUSHION) * np.diag(camera.K)[:2] + camera.K[:2, 2]
    assert np.abs(back - uv).max() < 0.3
    truth_uv = np.array([camera.project(centres[d.code]) for d in dets])
    assert np.abs(back - truth_uv).max() < 0.05  # the 1 degree tilt's perspective, as for a pinhole
    assert np.abs(uv - truth_uv).max() > np.abs(back - truth_uv).max()
    cv2 = pytest.importorskip("cv2")
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    ref = cv2.undistortPoints(back.reshape(-1, 1, 2), camera.K, np.array(PINCUSHION), None, None, None,
                              criteria).reshape(-1, 2)
    np.testing.assert_allclose(xy, ref, atol=1e-7)


def test_pixel_map_matches_opencv_undistort_points():
    cv2 = pytest.importorskip("cv2")
    K = np.array([[520.0, 0, 319.5], [0, 515.0, 239.5], [0, 0, 1]])
    xs, ys = undistorted_coordinates(640, 480, K, ISSUE_LENS)
    v, u = np.mgrid[0:480:7, 0:640:9]
    uv = np.stack([u, v], axis=-1).reshape(-1, 1, 2).astype(float)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    ref = cv2.undistortPoints(uv, K, np.array(ISSUE_LENS), None, None, None, criteria).reshape(-1, 2)
    np.testing.assert_allclose(xs[v, u].ravel(), ref[:, 0], atol=1e-7)
    np.testing.assert_allclose(ys[v, u].ravel(), ref[:, 1], atol=1e-7)


def test_no_lens_is_the_pinhole_path_bit_for_bit():
    world = lens_world(ISSUE_LENS)
    camera = Camera.from_params(world.camera)
    frame = render(world, POSES[2], camera=camera, noise="realistic", rng=np.random.default_rng(3))
    plain = detect(frame.rgb, frame.depth, camera.K)
    assert plain == detect(frame.rgb, frame.depth, camera.K, distortion=None)
    assert plain == detect(frame.rgb, frame.depth, camera.K, distortion=(0.0, 0, 0, 0, 0.0))
    assert plain == detect(frame.rgb, frame.depth, camera.K, distortion=np.zeros(5))
    assert check_distortion([0, 0, 0, 0, 0]) is None
    assert check_distortion(np.array(ISSUE_LENS)) == ISSUE_LENS


def test_without_depth_the_point_lies_on_the_assumed_ceiling():
    world = lens_world(BARREL)
    camera = Camera.from_params(world.camera)
    frame = render(world, POSES[0], camera=camera)
    _, centres = truth(world, camera, POSES[0])
    ceiling = world.room.height - camera.T_world_camera(POSES[0])[2, 3]
    dets = detect(frame.rgb, None, camera.K, distortion=BARREL, ceiling_distance_m=ceiling)
    assert len(dets) >= 3
    for d in dets:
        assert d.point_camera[2] == pytest.approx(ceiling, rel=1e-12)
        assert d.normal_camera is None
        assert np.linalg.norm(np.array(d.point_camera) - centres[d.code]) < 1.5e-3
    assert all(d.point_camera is None for d in detect(frame.rgb, None, camera.K, distortion=BARREL))


@pytest.mark.parametrize("pose, tilt", [((3.7, 1.2, 0.3), (1.5, -1.0)), ((-3.75, -1.25, 2.0), (-2.0, 0.5))])
def test_walls_beside_the_ceiling_through_a_lens(pose, tilt):
    world = lens_world(ISSUE_LENS)
    camera = Camera.from_params(world.camera).with_tilt(tilt)
    frame = render(world, pose, camera=camera)
    normal, centres = truth(world, camera, pose)
    dets = detect(frame.rgb, frame.depth, camera.K, distortion=ISSUE_LENS)
    assert len(dets) >= 2
    point, _, normal_err = errors(dets, normal, centres)
    assert point < 1.5e-3 and normal_err < 1e-4, (point, normal_err)


def test_noisy_depth_through_a_lens_measures_as_well_as_a_pinhole():
    world = lens_world(ISSUE_LENS)
    camera = Camera.from_params(world.camera).with_tilt((1.0, -1.0))
    pinhole = camera.with_distortion((0.0,) * 5)
    worst = {}
    for name, cam, lens in (("lens", camera, ISSUE_LENS), ("pinhole", pinhole, None)):
        rng = np.random.default_rng(5)
        errs = []
        for pose in POSES:
            normal, centres = truth(world, cam, pose)
            frame = render(world, pose, camera=cam, noise="realistic", rng=rng)
            dets = detect(frame.rgb, frame.depth, cam.K, distortion=lens)
            errs += [abs(d.range_m - np.linalg.norm(centres[d.code])) for d in dets]
        worst[name] = float(np.sqrt(np.mean(np.square(errs))))
    assert worst["lens"] < 1.5 * worst["pinhole"] + 1e-3, worst


def test_undistorted_coordinates_are_the_inverse_lens_at_every_pixel():
    K = np.array([[300.0, 0, 39.5], [0, 300.0, 29.5], [0, 0, 1]])
    xs, ys = undistorted_coordinates(80, 60, K, PINCUSHION)
    v, u = np.mgrid[0:60, 0:80]
    ref = undistort(np.stack([(u - 39.5) / 300.0, (v - 29.5) / 300.0], axis=-1), PINCUSHION)
    np.testing.assert_allclose(xs, ref[..., 0], atol=1e-12)
    np.testing.assert_allclose(ys, ref[..., 1], atol=1e-12)
    assert not xs.flags.writeable
    assert undistorted_coordinates(80, 60, K, PINCUSHION)[0] is xs  # made once per camera


def test_bad_distortion_is_refused_with_its_name():
    rgb = np.full((40, 50, 3), 200, np.uint8)
    K = np.array([[50.0, 0, 24.5], [0, 50.0, 19.5], [0, 0, 1]])
    for bad in ([0.1, 0.2], "0.1,0,0,0,0", [0.1, 0, 0, 0, float("nan")], [0.1, None, 0, 0, 0]):
        with pytest.raises(InputError, match="distortion"):
            detect(rgb, None, K, distortion=bad)
    with pytest.raises(InputError, match="distortion"):
        undistort_detections([], None, K, [1, 2], None)


# ----------------------------------------------------------------------------- consumers


SMALL_LENS = World(room=WORLD.room, beacons=WORLD.beacons,
                   camera=CameraParams(320, 240, 60.0, WORLD.camera.mount_height, distortion=ISSUE_LENS))


def write_world(tmp_path, world, name="lens.toml"):
    from omniloc.world.model import world_to_toml

    p = tmp_path / name
    p.write_text(world_to_toml(world))
    return str(p)


def test_a_world_with_a_lens_simulates_to_the_target(tmp_path, capsys):
    import json

    from omniloc.cli import main

    world = write_world(tmp_path, SMALL_LENS)
    assert main(["simulate", "--world", world, "--target", "1,0.5,30", "--controller", "holonomic",
                 "--seed", "3", "--json", "-"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reached"] and out["final_distance_error_m"] < 3e-3, out["final_distance_error_m"]
    assert out["localization_rms_m"] < 3e-3


def test_locate_and_detect_on_frames_rendered_through_a_lens(tmp_path, capsys):
    import json

    from omniloc.cli import main
    from omniloc.io.sequence import open_sequence

    world = write_world(tmp_path, SMALL_LENS)
    path = tmp_path / "path.csv"
    poses = [(0.0, 0.0, 0.0, 0.2), (0.1, 0.5, -0.3, 1.0), (0.2, -1.0, 0.4, -2.0)]
    path.write_text("t_s,x_m,y_m,theta_rad\n" + "".join(f"{t},{x},{y},{th}\n" for t, x, y, th in poses))
    seq_dir = tmp_path / "seq"
    assert main(["render", "--world", world, "--path", str(path), "--out", str(seq_dir)]) == 0
    seq = open_sequence(seq_dir)
    assert seq.camera.distortion == ISSUE_LENS  # the camera file carries the lens
    out = tmp_path / "traj.csv"
    assert main(["locate", "--world", world, "--frames", str(seq_dir), "--out", str(out)]) == 0
    rows = [line.split(",") for line in out.read_text().splitlines()[1:]]
    for row, (_, x, y, th) in zip(rows, poses):
        assert row[7] == "1"
        assert math.hypot(float(row[1]) - x, float(row[2]) - y) < 2e-3, row
        assert abs(math.remainder(float(row[3]) - th, 2 * math.pi)) < 2e-3
    # one frame, and detect's JSON: bearings undistorted, pixels as drawn
    rgb, depth = (seq_dir / "rgb_000001.png"), (seq_dir / "depth_000001.png")
    capsys.readouterr()
    assert main(["locate", "--world", world, "--rgb", str(rgb), "--depth", str(depth), "--camera",
                 str(seq_dir / "camera.json"), "--json", "-"]) == 0
    fix = json.loads(capsys.readouterr().out)
    assert math.hypot(fix["x"] - 0.5, fix["y"] + 0.3) < 2e-3, fix
    assert main(["detect", "--rgb", str(rgb), "--depth", str(depth), "--camera", str(seq_dir / "camera.json"),
                 "--json", "-"]) == 0
    beacons = json.loads(capsys.readouterr().out)["beacons"]
    camera = seq.camera
    for b in beacons:
        xy = np.array(b["bearing"][:2]) / b["bearing"][2]
        back = distort(xy, ISSUE_LENS) * np.diag(camera.K)[:2] + camera.K[:2, 2]
        assert np.hypot(*(back - (b["u"], b["v"]))) < 0.3


def test_evaluate_a_lens_known_and_ignored():
    import dataclasses

    from omniloc.sim.evaluate import EvalConfig, evaluate

    config = EvalConfig(step=1.5, headings=2, margin=0.5, noise="none")
    known = evaluate(SMALL_LENS, config, workers=1)
    pinhole_world = dataclasses.replace(SMALL_LENS, camera=dataclasses.replace(SMALL_LENS.camera,
                                                                               distortion=(0.0,) * 5))
    ignored = evaluate(pinhole_world, dataclasses.replace(config, render_distortion=ISSUE_LENS), workers=1)
    assert known.position_max_m < 2e-3, known.summary()
    assert ignored.position_rms_m > 5 * known.position_rms_m, (known.summary(), ignored.summary())
    with pytest.raises(InputError, match="render_distortion"):
        EvalConfig(render_distortion=(0.1, 0.2))


def test_simulate_and_evaluate_take_a_render_lens_on_the_command_line(tmp_path, capsys):
    from omniloc.cli import main

    assert main(["simulate", "--target", "1,0,0", "--render-distortion", "0.1,0"]) == 2
    assert "--render-distortion" in capsys.readouterr().err
    assert main(["evaluate", "--render-distortion", "a,b,c,d,e"]) == 2
    assert "--render-distortion" in capsys.readouterr().err


@pytest.mark.parametrize("lens, pose", [(ISSUE_LENS, (0.3, 0.2, 0.4)), (BARREL, (3.7, 1.2, 0.3))])
def test_lens_plane_from_the_pinhole_fit_alone(lens, pose):
    """Without seeds the fit starts from the pinhole plane (degrees off through a strong lens) and
    still finds the ceiling, walls in view or not."""
    from omniloc.vision import fit_ceiling_plane
    from omniloc.vision.lens import lens_ceiling_plane

    world = lens_world(lens)
    camera = Camera.from_params(world.camera).with_tilt((2.0, -3.0))
    normal, _ = truth(world, camera, pose)
    frame = render(world, pose, camera=camera)
    start = fit_ceiling_plane(frame.depth, camera.K)
    plane = lens_ceiling_plane(frame.depth, camera.K, lens, start)
    assert math.acos(min(1.0, float(np.dot(start.normal, normal)))) > 5e-4  # the pinhole fit is off
    assert math.acos(min(1.0, float(np.dot(plane.normal, normal)))) < 2e-6
    # the optical centre's distance from the ceiling
    assert plane.distance_m == pytest.approx(world.room.height - camera.T_world_camera(pose)[2, 3], abs=2e-5)
    empty = np.zeros_like(frame.depth)
    empty.setflags(write=False)  # read-only, as rendered and read frames are: the kernels' one signature
    assert lens_ceiling_plane(empty, camera.K, lens, start) is None


def test_never_raises_through_a_strong_lens_on_any_image():
    """Noise, uniform colour, painted beacons at the border and holes in depth: a list, never an exception,
    also for a barrel lens that folds over inside the image's corners (those pixels have no bearing)."""
    from naive_vision import paint_beacon

    rng = np.random.default_rng(4)
    K = np.array([[200.0, 0, 79.5], [0, 200.0, 59.5], [0, 0, 1]])
    folding = (-0.6, 0.0, 0.0, 0.0, 0.0)  # folds at r = 0.75, inside the corners (r = 0.5 ... 0.49)
    for lens in (ISSUE_LENS, BARREL, folding):
        for _ in range(6):
            rgb = rng.integers(0, 256, (120, 160, 3)).astype(np.uint8)
            if rng.uniform() < 0.5:
                rgb[:] = 210
                paint_beacon(rgb, (rng.uniform(0, 160), rng.uniform(0, 120)), (14.0, 9.0, 4.0), "213")
            depth = rng.uniform(0, 5, (120, 160)).astype(np.float32)
            depth[rng.uniform(size=depth.shape) < 0.3] = 0.0
            for d in (depth, None, np.full_like(depth, 3.0)):
                dets = detect(rgb, d, K, distortion=lens, ceiling_distance_m=3.0)
                assert isinstance(dets, list)
                for det in dets:
                    assert all(math.isfinite(v) for v in det.bearing)
