"""Pose from detections: rigid alignment, the three methods, outliers, failures, PoseFix."""

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import omniloc
from omniloc.localize.alignment import align_2d, alignment_residuals, refine_alignment
from omniloc.localize.estimate import LocalizerConfig, PoseFix, estimate_pose
from omniloc.errors import InputError, InputTypeError
from omniloc.geometry.camera import Camera
from omniloc.localize.trilateration import DegenerateGeometryError
from omniloc.vision.detection import Detection
from omniloc.world.model import Beacon, World, default_world

from synthetic import synthetic_detections

WORLD = default_world()
CAM = Camera.from_params(WORLD.camera)


def _ang(a):
    return abs((a + math.pi) % (2 * math.pi) - math.pi)


def _err(fix, pose):
    return math.hypot(fix.x - pose[0], fix.y - pose[1]), _ang(fix.theta - pose[2])


def _rot(th):
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s], [s, c]])


def _reference_alignment(src, dst, w):
    """Slow, obvious reference: minimise the weighted cost over theta by dense search + golden refinement."""

    def cost(th):
        R = _rot(th)
        sb = (w[:, None] * src).sum(0) / w.sum()
        qb = (w[:, None] * dst).sum(0) / w.sum()
        t = qb - R @ sb
        return float((w * ((src @ R.T + t - dst) ** 2).sum(1)).sum()), t

    grid = np.linspace(-math.pi, math.pi, 3601)
    th = grid[int(np.argmin([cost(g)[0] for g in grid]))]
    lo, hi = th - 0.002, th + 0.002
    for _ in range(100):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if cost(m1)[0] < cost(m2)[0]:
            hi = m2
        else:
            lo = m1
    th = 0.5 * (lo + hi)
    return np.array([*cost(th)[1], th])


# --------------------------------------------------------------------------- rigid alignment

heading = st.one_of(
    st.floats(-math.pi, math.pi),
    st.sampled_from([math.pi, -math.pi, math.pi - 1e-12, -math.pi + 1e-12, 0.0]),
)


@given(
    st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=2, max_size=8),
    st.floats(-10, 10), st.floats(-10, 10), heading,
)
def test_alignment_recovers_any_pose_exactly(points, x, y, th):
    src = np.asarray(points)
    assume(np.ptp(src, axis=0).max() > 0.1)
    dst = src @ _rot(th).T + [x, y]
    est = align_2d(src, dst)
    assert -math.pi < est[2] <= math.pi  # wrapped to (-pi, pi]
    assert np.allclose(est[:2], [x, y], atol=1e-9)
    assert _ang(est[2] - th) < 1e-9
    pose, cov, e = refine_alignment(src, dst, est)
    assert np.allclose(pose[:2], [x, y], atol=1e-9) and _ang(pose[2] - th) < 1e-9
    assert np.abs(e).max() < 1e-9
    assert np.all(np.linalg.eigvalsh(cov) > 0)


@given(st.floats(math.pi - 0.05, math.pi), st.sampled_from([1, -1]), st.integers(0, 1000))
def test_heading_wraps_across_180_degrees(dth, sign, seed):
    th = sign * dth
    rng = np.random.default_rng(seed)
    src = rng.uniform(-2, 2, (4, 2))
    dst = src @ _rot(th).T + [0.3, -0.2] + rng.normal(0, 1e-3, (4, 2))
    est = align_2d(src, dst)
    assert _ang(est[2] - th) < 0.01 and -math.pi < est[2] <= math.pi
    pose, _, _ = refine_alignment(src, dst, est + [0, 0, 0.05])
    assert _ang(pose[2] - est[2]) < 1e-9 and -math.pi < pose[2] <= math.pi


@settings(max_examples=25)
@given(st.integers(0, 10**6), st.integers(2, 7))
def test_alignment_matches_a_slow_reference_with_noise_and_weights(seed, n):
    rng = np.random.default_rng(seed)
    src = rng.uniform(-3, 3, (n, 2))
    th = rng.uniform(-math.pi, math.pi)
    dst = src @ _rot(th).T + rng.uniform(-5, 5, 2) + rng.normal(0, 0.05, (n, 2))
    w = rng.uniform(0.1, 2.0, n)
    est = align_2d(src, dst, w)
    ref = _reference_alignment(src, dst, w)
    assert np.allclose(est[:2], ref[:2], atol=1e-6) and _ang(est[2] - ref[2]) < 1e-6
    # Gauss-Newton with the same isotropic weights converges to the same optimum
    pose, _, _ = refine_alignment(src, dst, est + [0.02, -0.03, 0.02], w)
    assert np.allclose(pose[:2], est[:2], atol=1e-9) and _ang(pose[2] - est[2]) < 1e-9


def test_anisotropic_refinement_covariance_matches_the_spread():
    rng = np.random.default_rng(99)
    src = np.array([[1.0, 0.2], [-0.8, 0.9], [0.1, -1.2], [1.5, 1.1]])
    pose_true = np.array([0.5, -0.4, 2.0])
    dst = src @ _rot(pose_true[2]).T + pose_true[:2]
    covs = []
    for k in range(len(src)):
        a = rng.uniform(0, math.pi)
        R = _rot(a)
        covs.append(R @ np.diag([1e-4, 1e-6 * (k + 1)]) @ R.T)
    covs = np.array(covs)
    info = np.linalg.inv(covs)
    est = []
    for _ in range(2000):
        noisy = src + np.array([rng.multivariate_normal([0, 0], c) for c in covs])
        p, P, _ = refine_alignment(noisy, dst, align_2d(noisy, dst), info)
        est.append(p)
    est = np.array(est)
    S = np.cov(est.T)
    Li = np.linalg.inv(np.linalg.cholesky(P))
    ev = np.linalg.eigvalsh(Li @ S @ Li.T)
    assert np.all(ev > 0.82) and np.all(ev < 1.18), ev


def test_alignment_bad_input():
    with pytest.raises(ValueError, match="source"):
        align_2d([[0, 0]], [[1, 1]])
    with pytest.raises(ValueError, match="same number"):
        align_2d([[0, 0], [1, 0]], [[1, 1], [2, 2], [3, 3]])
    with pytest.raises(ValueError, match="weights"):
        align_2d([[0, 0], [1, 0]], [[1, 1], [2, 2]], weights=[0, 0])
    with pytest.raises(DegenerateGeometryError):
        align_2d([[1, 1], [1, 1]], [[0, 0], [1, 0]])
    assert np.allclose(alignment_residuals([[1, 0]], [[1, 0]], [0, 0, 0]), 0)


# --------------------------------------------------------------------------- exact detections

pose_in_corridor = st.tuples(st.floats(-3.75, 3.75), st.floats(-1.25, 1.25), heading)


@settings(max_examples=40)
@given(pose_in_corridor, st.sampled_from(["pose", "lsq", "paper", "best"]))
def test_every_method_recovers_the_pose_from_exact_detections(pose, method):
    dets = synthetic_detections(WORLD, pose, CAM)
    fix = estimate_pose(dets, WORLD, CAM, method=method)
    need = 2 if method in ("pose", "best") else 3
    if len(dets) < need:
        assert not fix.ok and fix.reason
        return
    assert fix.ok, fix.reason
    dp, dth = _err(fix, pose)
    assert dp < 1e-6 and dth < 1e-6
    assert -math.pi < fix.theta <= math.pi
    assert fix.residual_m < 1e-6
    assert set(fix.codes_used) <= {d.code for d in dets}
    assert fix.method == ("pose" if method == "best" else method)
    assert fix.covariance.shape == (3, 3) and np.all(np.linalg.eigvalsh(fix.covariance) > 0)


def test_other_world_and_camera():
    """A bigger room, other beacon positions, a different camera."""
    from omniloc.world.model import CameraParams, Room

    room = Room(length=12.0, width=6.0, height=3.0)
    rng = np.random.default_rng(8)
    codes = omniloc.valid_codes(3)
    beacons = [Beacon(c, float(rng.uniform(-5.5, 5.5)), float(rng.uniform(-2.5, 2.5)), (0.15, 0.1, 0.05)) for c in codes]
    world = World(room=room, beacons=tuple(beacons), camera=CameraParams(width=800, height=600, hfov_deg=75.0, mount_height=0.3))
    cam = Camera.from_params(world.camera)
    hits = 0
    for _ in range(40):
        pose = (rng.uniform(-5, 5), rng.uniform(-2.5, 2.5), rng.uniform(-math.pi, math.pi))
        dets = synthetic_detections(world, pose, cam, cam.with_tilt(rng.uniform(-2, 2, 2)), pixel_std=0.1, rng=rng)
        fix = estimate_pose(dets, world, cam)
        if len(dets) >= 3:
            assert fix.ok, fix.reason
            hits += 1
            assert _err(fix, pose)[0] < 0.003
    assert hits > 10


# --------------------------------------------------------------------------- noise


def _noisy_errors(method, n=150, seed=1, tilt=(0.0, 0.0), **noise):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        pose = (rng.uniform(-3.7, 3.7), rng.uniform(-1.2, 1.2), rng.uniform(-math.pi, math.pi))
        dets = synthetic_detections(WORLD, pose, CAM, CAM.with_tilt(tilt), rng=rng, **noise)
        fix = estimate_pose(dets, WORLD, CAM, method=method)
        if fix.ok:
            dp, dth = _err(fix, pose)
            d = np.array([fix.x - pose[0], fix.y - pose[1]])
            m2 = float(d @ np.linalg.solve(fix.covariance[:2, :2], d))
            out.append((dp, dth, m2))
    return np.array(out)


def test_pose_method_is_the_most_accurate_with_noise():
    noise = dict(pixel_std=0.15, range_std=0.002)
    rms = {}
    for m in ("pose", "lsq", "paper"):
        e = _noisy_errors(m, **noise)
        rms[m] = math.sqrt((e[:, 0] ** 2).mean())
    assert rms["pose"] < rms["lsq"] < rms["paper"]
    assert rms["pose"] < 0.002  # 2 mm


def test_reported_position_covariance_is_honest():
    """Mahalanobis distances of the errors: mean 2 for a 2-D Gaussian (loose bounds, fixed seed)."""
    for m in ("pose", "lsq"):
        e = _noisy_errors(m, n=200, seed=3, pixel_std=0.15, range_std=0.002)
        assert 0.7 < e[:, 2].mean() < 4.0, (m, e[:, 2].mean())


# --------------------------------------------------------------------------- outliers


def _visible_pose():
    pose = (1.3, 0.3, 0.4)
    dets = synthetic_detections(WORLD, pose, CAM)
    assert len(dets) >= 5
    return pose, dets


@pytest.mark.parametrize("method", ["pose", "lsq", "paper"])
def test_a_moved_beacon_is_dropped(method):
    pose, dets = _visible_pose()
    moved_code = dets[1].code
    b = WORLD.beacon(moved_code)
    moved = World(
        room=WORLD.room,
        beacons=tuple(Beacon(x.code, x.x + 0.25, x.y - 0.1) if x.code == moved_code else x for x in WORLD.beacons),
        camera=WORLD.camera,
        robot=WORLD.robot,
    )
    assert b.x != moved.beacon(moved_code).x
    fix = estimate_pose(dets, moved, CAM, method=method)
    assert fix.ok, fix.reason
    assert moved_code not in fix.codes_used
    assert _err(fix, pose)[0] < 1e-6


@pytest.mark.parametrize("method", ["pose", "lsq", "paper"])
def test_a_wrong_range_is_dropped(method):
    pose, dets = _visible_pose()
    d = dets[2]
    scale = (d.range_m + 0.4) / d.range_m
    dets[2] = dataclasses.replace(d, range_m=d.range_m * scale, point_camera=tuple(c * scale for c in d.point_camera))
    fix = estimate_pose(dets, WORLD, CAM, method=method)
    assert fix.ok, fix.reason
    assert d.code not in fix.codes_used
    assert _err(fix, pose)[0] < 1e-6


def test_two_detections_sharing_a_code_do_not_corrupt_the_fix():
    pose, dets = _visible_pose()
    fake = dataclasses.replace(dets[0], u=dets[0].u + 60, bearing=tuple(np.array(dets[0].bearing) + [0.1, 0, 0]))
    fix = estimate_pose(dets + [fake], WORLD, CAM)
    assert fix.ok, fix.reason
    assert _err(fix, pose)[0] < 1e-6
    assert fix.codes_used.count(dets[0].code) == 1  # the consistent one of the two is used


def test_duplicate_codes_in_the_map_are_resolved_by_consistency_or_prior():
    pose, dets = _visible_pose()
    dup = dets[0].code
    far = Beacon(dup, -WORLD.beacon(dup).x, -WORLD.beacon(dup).y)  # a second beacon with that code elsewhere
    world = World(room=WORLD.room, beacons=WORLD.beacons + (far,), camera=WORLD.camera, robot=WORLD.robot)
    fix = estimate_pose(dets, world, CAM)
    assert fix.ok and _err(fix, pose)[0] < 1e-6 and dup in fix.codes_used
    # only two beacons, both codes ambiguous and the layout symmetric: needs the prior
    two = dets[:2]
    sym = World(
        room=WORLD.room,
        beacons=tuple(WORLD.beacon(d.code) for d in two)
        + tuple(Beacon(d.code, -WORLD.beacon(d.code).x, -WORLD.beacon(d.code).y) for d in two),
        camera=WORLD.camera,
        robot=WORLD.robot,
    )
    no_prior = estimate_pose(two, sym, CAM)
    assert not no_prior.ok and "ambiguous" in no_prior.reason
    with_prior = estimate_pose(two, sym, CAM, prior=(pose[0] + 0.1, pose[1] - 0.1, pose[2]))
    assert with_prior.ok and _err(with_prior, pose)[0] < 1e-6
    wrong_prior = estimate_pose(two, sym, CAM, prior=PoseFix(ok=True, x=-pose[0], y=-pose[1], theta=pose[2] + math.pi))
    assert wrong_prior.ok and math.hypot(wrong_prior.x + pose[0], wrong_prior.y + pose[1]) < 1e-6


# --------------------------------------------------------------------------- no fix, bad input


def test_no_fix_is_a_result_not_an_exception():
    pose, dets = _visible_pose()
    cases = {
        "no beacons": [],
        "not in the map": [dataclasses.replace(d, code="1212") for d in dets],
        "one": dets[:1],
    }
    for label, ds in cases.items():
        for method in ("best", "pose", "lsq", "paper"):
            fix = estimate_pose(ds, WORLD, CAM, method=method)
            assert not fix.ok and fix.reason, label
            assert math.isnan(fix.x) and fix.codes_used == ()
    two = estimate_pose(dets[:2], WORLD, CAM, method="paper")
    assert not two.ok and "3" in two.reason
    assert estimate_pose(dets[:2], WORLD, CAM).ok  # pose needs only two
    no_range = [dataclasses.replace(d, range_m=None, point_camera=None) for d in dets]
    assert estimate_pose(no_range, WORLD, CAM, method="pose").ok
    r = estimate_pose(no_range, WORLD, CAM, method="lsq")
    assert not r.ok and "range" in r.reason


def test_unknown_codes_are_ignored():
    pose, dets = _visible_pose()
    extra = dataclasses.replace(dets[0], code="32121", u=10.0)
    fix = estimate_pose(dets + [extra], WORLD, CAM)
    assert fix.ok and "32121" not in fix.codes_used and _err(fix, pose)[0] < 1e-6


def test_bad_input_raises():
    pose, dets = _visible_pose()
    with pytest.raises(ValueError, match="method"):
        estimate_pose(dets, WORLD, CAM, method="magic")
    bad = list(dets)
    bad[1] = dataclasses.replace(bad[1], bearing=(0.0, float("nan"), 1.0))
    with pytest.raises(ValueError, match=r"detections\[1\].bearing"):
        estimate_pose(bad, WORLD, CAM)
    bad[1] = dataclasses.replace(dets[1], range_m=-1.0)
    with pytest.raises(ValueError, match=r"detections\[1\].range_m"):
        estimate_pose(bad, WORLD, CAM)
    with pytest.raises(ValueError, match="prior"):
        estimate_pose(dets, WORLD, CAM, prior=(1.0, 2.0))
    with pytest.raises(ValueError, match="camera"):
        estimate_pose(dets, WORLD, object())
    with pytest.raises(ValueError, match="LocalizerConfig.pixel_std"):
        LocalizerConfig(pixel_std=0)


def test_a_none_among_the_detections_is_a_type_error():
    """A bad element that is None itself is reported, not an AttributeError further on."""
    pose, dets = _visible_pose()
    with pytest.raises(InputTypeError, match=r"detections\[%d\]: expected a Detection.*NoneType" % len(dets)):
        estimate_pose(dets + [None], WORLD, CAM)
    with pytest.raises(InputTypeError, match=r"detections\[0\]: expected a Detection.*int"):
        estimate_pose([3] + dets, WORLD, CAM)


def test_a_camera_without_a_mount_is_refused_with_how_to_give_it():
    pose, dets = _visible_pose()
    with pytest.raises(InputError, match=r"needs the camera's mount T_robot_camera.*with_mount"):
        estimate_pose(dets, WORLD, Camera(CAM.width, CAM.height, CAM.K))
    assert estimate_pose(dets, WORLD, Camera(CAM.width, CAM.height, CAM.K).with_mount(CAM.T_robot_camera)).ok


@pytest.mark.parametrize("normal", [(0.0, 0.0, 0.0), (1e-200, 0.0, 0.0)])
def test_a_zero_length_normal_is_refused_not_averaged_into_the_tilt(normal):
    """A normal of zero (or underflowing) length is no direction: InputError naming it, as for a range of 0,
    instead of a NaN up direction that left every beacon unusable."""
    pose, dets = _visible_pose()
    assert any(d.normal_camera is not None for d in dets)
    bad = list(dets)
    bad[1] = dataclasses.replace(dets[1], normal_camera=normal)
    with pytest.raises(InputError, match=r"detections\[1\].normal_camera: expected a direction"):
        estimate_pose(bad, WORLD, CAM)
    bad[1] = dataclasses.replace(dets[1], normal_camera=None)  # no normal: the others give the tilt
    assert estimate_pose(bad, WORLD, CAM).ok


@pytest.mark.parametrize("name", ["pixel_std", "range_std", "max_tilt_deg", "prior_gate"])
@pytest.mark.parametrize("make", [np.float32, np.float64, np.int64, np.int32, int, float])
def test_localizer_config_takes_numpy_scalars(name, make):
    """numpy scalars count as the numbers they hold (omniloc.validate): np.float32(0.1) was refused."""
    value = make(2) if make in (np.int64, np.int32, int) else make(0.25)
    cfg = LocalizerConfig(**{name: value})
    assert type(getattr(cfg, name)) is float and getattr(cfg, name) == float(value)


@pytest.mark.parametrize("kw, error, match", [
    ({"max_tilt_deg": 200}, InputError, r"max_tilt_deg: must be in \(0, 90\] degrees.*got 200"),
    ({"max_tilt_deg": 90.5}, InputError, r"max_tilt_deg: must be in \(0, 90\]"),
    ({"max_tilt_deg": 0}, InputError, r"max_tilt_deg: must be > 0"),
    ({"pixel_std": np.float32("nan")}, InputError, r"pixel_std: expected a finite number"),
    ({"range_std": "0.1"}, InputTypeError, r"range_std: expected a number, got str"),
    ({"prior_gate": True}, InputTypeError, r"prior_gate: expected a number, got bool"),
])
def test_localizer_config_ranges(kw, error, match):
    with pytest.raises(error, match="LocalizerConfig." + match):
        LocalizerConfig(**kw)
    assert LocalizerConfig(max_tilt_deg=90).max_tilt_deg == 90.0


# --------------------------------------------------------------------------- PoseFix


def test_posefix_to_dict_has_the_cli_keys_and_is_json():
    keys = {"ok", "x", "y", "theta_deg", "std_x_m", "std_y_m", "std_theta_deg", "codes_used", "method", "residual_m", "reason"}
    pose, dets = _visible_pose()
    fix = estimate_pose(dets, WORLD, CAM)
    d = fix.to_dict()
    assert set(d) == keys
    assert d["theta_deg"] == pytest.approx(math.degrees(pose[2]))
    assert d["std_x_m"] == pytest.approx(math.sqrt(fix.covariance[0, 0]))
    json.dumps(d, allow_nan=False)
    bad = estimate_pose([], WORLD, CAM).to_dict()
    assert set(bad) == keys and bad["ok"] is False and bad["x"] is None and bad["reason"]
    json.dumps(bad, allow_nan=False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fix.x = 0.0


def test_package_exports():
    assert omniloc.estimate_pose is estimate_pose
    assert omniloc.PoseFix is PoseFix
    assert omniloc.trilaterate(np.array([[0, 0], [4, 0], [0, 3]]), [5**0.5, 13**0.5, 2**0.5]) == pytest.approx([1, 2])
    assert omniloc.Detection is Detection


# --------------------------------------------------------------------------- omniloc locate


def _write_frame(tmp_path, pose, tilt=(0.0, 0.0)):
    from PIL import Image

    from omniloc.render.renderer import render

    cam = CAM.with_tilt(tilt)
    frame = render(WORLD, pose, camera=cam)
    Image.fromarray(np.asarray(frame.rgb)).save(tmp_path / "rgb.png")
    np.save(tmp_path / "depth.npy", np.asarray(frame.depth, dtype=np.float32))
    (tmp_path / "camera.json").write_text(json.dumps({
        "width": CAM.width, "height": CAM.height, "K": CAM.K.tolist(), "depth_scale": 0.001,
        "T_robot_camera": CAM.T_robot_camera.tolist(),  # the nominal mount: the tilt is unknown
        "T_world_camera": frame.T_world_camera.tolist(),
    }))
    return [str(tmp_path / n) for n in ("rgb.png", "depth.npy", "camera.json")]


def test_cli_locate_prints_the_pose_and_writes_json(tmp_path, capsys):
    pytest.importorskip("omniloc.io.files")
    from omniloc.cli import main

    pose = (1.3, 0.3, math.radians(-11.6))
    rgb, depth, camjs = _write_frame(tmp_path, pose, tilt=(1.0, -0.5))
    assert main(["locate", "--rgb", rgb, "--depth", depth, "--camera", camjs, "--json", "-"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"ok", "x", "y", "theta_deg", "std_x_m", "std_y_m", "std_theta_deg",
                         "codes_used", "method", "residual_m", "reason"}
    assert data["ok"] and data["method"] == "pose" and len(data["codes_used"]) >= 3
    assert math.hypot(data["x"] - pose[0], data["y"] - pose[1]) < 0.002
    assert abs(data["theta_deg"] + 11.6) < 0.05
    for method in ("paper", "lsq"):
        assert main(["locate", "--rgb", rgb, "--depth", depth, "--camera", camjs, "--method", method]) == 0
        out = capsys.readouterr().out
        assert "theta" in out and f"method {method}" in out


def test_cli_locate_no_fix_and_bad_input(tmp_path, capsys):
    pytest.importorskip("omniloc.io.files")
    from omniloc.cli import main

    rgb, depth, camjs = _write_frame(tmp_path, (1.3, 0.3, 0.4))
    # a world whose beacons have other codes: no fix, exit 1, reason printed and in the JSON
    other = tmp_path / "other.toml"
    other.write_text('[room]\nlength = 8.0\nwidth = 3.0\nheight = 4.0\n\n[[beacons]]\ncode = "1212"\nx = 0.0\ny = 0.0\n'
                     'radii = [0.2, 0.15, 0.1, 0.05]\n')
    assert main(["locate", "--rgb", rgb, "--depth", depth, "--camera", camjs, "--world", str(other), "--json", "-"]) == 1
    data = json.loads(capsys.readouterr().out)
    # the detector looks for the world's ring counts (4 here), so the 3-disk beacons are not seen at all
    assert data["ok"] is False and data["x"] is None and "no beacons detected" in data["reason"]
    for argv in (
        ["locate", "--rgb", str(tmp_path / "missing.png"), "--depth", depth, "--camera", camjs],
        ["locate", "--rgb", rgb, "--depth", depth, "--camera", camjs, "--method", "magic"],
        ["locate", "--rgb", rgb, "--depth", depth, "--camera", camjs, "--world", str(tmp_path / "nope.toml")],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error" in err
