"""Camera tilt from the ceiling-plane normal, and what it is worth to the pose."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omniloc.localize.estimate import estimate_pose
from omniloc.geometry.camera import Camera
from omniloc.localize.tilt import estimate_up, levelling_rotation, plane_normal, tilt_from_up
from omniloc.world.model import CameraParams, World, default_world

from synthetic import synthetic_detections

tilt_deg = st.floats(-10.0, 10.0)


def _up_in_camera(camera):
    """World up in the camera frame for a level robot."""
    return camera.T_robot_camera[:3, :3].T @ np.array([0.0, 0.0, 1.0])


@given(tilt_deg, tilt_deg, st.sampled_from([(0.0, 0.0), (3.0, -4.0)]))
def test_tilt_from_up_inverts_with_tilt(roll, pitch, mount_tilt):
    nominal = Camera.from_params(CameraParams(tilt_deg=mount_tilt))
    actual = nominal.with_tilt((roll, pitch))
    r, p = tilt_from_up(_up_in_camera(actual), nominal.T_robot_camera[:3, :3])
    assert math.degrees(r) == pytest.approx(roll, abs=1e-9)
    assert math.degrees(p) == pytest.approx(pitch, abs=1e-9)
    R = levelling_rotation(_up_in_camera(actual), nominal.T_robot_camera[:3, :3])
    assert np.allclose(R, actual.T_robot_camera[:3, :3], atol=1e-12)


@given(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.2, 1)), st.sampled_from([0.0, 90.0, 180.0]))
def test_levelling_rotation_makes_up_vertical(up, yaw_deg):
    T = np.eye(4)
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    T[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    up = np.asarray(up) / np.linalg.norm(up)
    R = levelling_rotation(up, T[:3, :3])
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(R @ up, [0, 0, 1], atol=1e-12)


def test_estimate_up_weights_rejects_and_reports_spread():
    rng = np.random.default_rng(11)
    true = np.array([0.02, -0.01, 1.0])
    true /= np.linalg.norm(true)
    sd = 0.002
    stds, errs = [], []
    for _ in range(400):
        n = true + rng.normal(0, sd, (6, 3))
        n /= np.linalg.norm(n, axis=1)[:, None]
        wild = np.array([[0.5, 0.0, 0.87]])  # 30 degrees off: a wall, rejected
        up, std, used = estimate_up(np.vstack([n, wild]), reference=[0, 0, 1.0])
        assert used.tolist() == [True] * 6 + [False]
        stds.append(std)
        errs.append(up - true)
    errs = np.array(errs)
    per_axis = math.sqrt((errs[:, :2] ** 2).mean())
    # the reported standard error agrees with the real spread of the mean
    assert np.median(stds) == pytest.approx(per_axis, rel=0.25)
    assert per_axis == pytest.approx(sd / math.sqrt(6), rel=0.2)
    # weights: a heavily weighted normal pulls the mean
    a = np.array([[0, 0, 1.0], [0.05, 0, 1.0]])
    up, _, _ = estimate_up(a, weights=[1, 3])
    assert up[0] / up[2] == pytest.approx(0.75 * 0.05, rel=1e-2)
    none, std, used = estimate_up(np.array([[1.0, 0, 0]]), reference=[0, 0, 1])
    assert none is None and not used.any()


def test_estimate_up_bad_input():
    with pytest.raises(ValueError, match="normals_camera"):
        estimate_up(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="normals_camera"):
        estimate_up([[0, 0, 0.0]])
    with pytest.raises(ValueError, match="weights"):
        estimate_up([[0, 0, 1.0]], weights=[-1])
    with pytest.raises(ValueError, match="max_angle_deg"):
        estimate_up([[0, 0, 1.0]], max_angle_deg=0)
    with pytest.raises(ValueError, match="up_camera"):
        tilt_from_up([0, 0, 0.0], np.eye(3))
    with pytest.raises(ValueError, match="R_robot_camera"):
        levelling_rotation([0, 0, 1.0], np.eye(2))


def test_estimate_up_max_angle_takes_numpy_scalars():
    up, _, used = estimate_up([[0, 0, 1.0]], max_angle_deg=np.float32(5.0))
    assert used.all() and estimate_up([[0, 0, 1.0]], max_angle_deg=np.int64(90))[2].all()
    with pytest.raises(TypeError, match="max_angle_deg: expected a number, got str"):
        estimate_up([[0, 0, 1.0]], max_angle_deg="5")
    with pytest.raises(ValueError, match=r"max_angle_deg: must be in \(0, 90\]"):
        estimate_up([[0, 0, 1.0]], max_angle_deg=np.float64(91))


@given(st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3)), st.floats(1.0, 10.0), st.integers(0, 1000))
def test_plane_normal_of_points_on_a_plane(slope, dist, seed):
    n = np.array([slope[0], slope[1], 1.0])
    n /= np.linalg.norm(n)
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-2, 2, (5, 2))
    # points P with n . P = dist
    z = (dist - n[0] * xy[:, 0] - n[1] * xy[:, 1]) / n[2]
    pts = np.c_[xy, z]
    assert np.allclose(plane_normal(pts), n, atol=1e-9)
    assert np.allclose(plane_normal(pts[::-1]), n, atol=1e-9)  # orientation is towards the plane
    with pytest.raises(ValueError, match="collinear"):
        plane_normal(np.outer(np.arange(4), [1.0, 2.0, 3.0]))


# --------------------------------------------------------------------------- in the pose


@settings(max_examples=30)
@given(
    st.floats(-3.5, 3.5), st.floats(-1.0, 1.0), st.floats(-math.pi, math.pi),
    st.floats(-2.0, 2.0), st.floats(-2.0, 2.0),
)
def test_unknown_tilt_up_to_2_degrees_costs_nothing_with_exact_normals(x, y, th, roll, pitch):
    world = default_world()
    cam = Camera.from_params(world.camera)
    dets = synthetic_detections(world, (x, y, th), cam, cam.with_tilt((roll, pitch)))
    fix = estimate_pose(dets, world, cam)
    if len(dets) < 2:
        assert not fix.ok
        return
    assert fix.ok, fix.reason
    assert math.hypot(fix.x - x, fix.y - y) < 1e-6
    assert abs((fix.theta - th + math.pi) % (2 * math.pi) - math.pi) < 1e-6
    assert fix.tilt_deg == pytest.approx((roll, pitch), abs=1e-6)


def test_tilt_costs_centimetres_without_the_correction_and_microns_with_it():
    world = default_world()
    cam = Camera.from_params(world.camera)
    pose = (0.4, 0.2, 0.3)
    true = cam.with_tilt((1.0, -1.0))
    blind = synthetic_detections(world, pose, cam, true, with_range=False, with_normal=False)
    seeing = synthetic_detections(world, pose, cam, true)
    f_blind = estimate_pose(blind, world, cam)
    f_seeing = estimate_pose(seeing, world, cam)
    assert f_blind.ok and f_seeing.ok
    assert math.hypot(f_blind.x - pose[0], f_blind.y - pose[1]) > 0.05  # ~7 cm per degree at 4 m
    assert math.hypot(f_seeing.x - pose[0], f_seeing.y - pose[1]) < 1e-6


def test_tilt_from_the_plane_of_the_beacon_points_when_there_are_no_normals():
    world = default_world()
    cam = Camera.from_params(world.camera)
    pose = (0.0, 0.0, 0.7)
    dets = synthetic_detections(world, pose, cam, cam.with_tilt((1.5, 0.5)), with_normal=False)
    assert len(dets) >= 3
    fix = estimate_pose(dets, world, cam)
    assert fix.ok and math.hypot(fix.x, fix.y) < 1e-6
    assert fix.tilt_deg == pytest.approx((1.5, 0.5), abs=1e-6)


def test_noisy_normals_are_averaged_like_estimate_up():
    """The compiled attitude step agrees with the plain functions in omniloc.tilt."""
    world = default_world()
    cam = Camera.from_params(world.camera)
    rng = np.random.default_rng(5)
    for _ in range(20):
        pose = (rng.uniform(-3, 3), rng.uniform(-1, 1), rng.uniform(-3, 3))
        dets = synthetic_detections(world, pose, cam, cam.with_tilt((0.7, -1.2)), normal_std=0.003, rng=rng)
        if len(dets) < 2:
            continue
        normals = np.array([d.normal_camera for d in dets])
        up, _, _ = estimate_up(normals, [d.n_pixels for d in dets], _up_in_camera(cam))
        r, p = tilt_from_up(up, cam.T_robot_camera[:3, :3])
        fix = estimate_pose(dets, world, cam)
        assert fix.tilt_deg == pytest.approx((math.degrees(r), math.degrees(p)), abs=1e-12)
        R = levelling_rotation(up, cam.T_robot_camera[:3, :3])
        assert fix.tilt_deg == pytest.approx(tuple(math.degrees(a) for a in _angles_of(R, cam)), abs=1e-9)


def _angles_of(R, cam):
    """(roll, pitch) [rad] of the levelling rotation R = Rx(roll) Ry(pitch) R_nominal."""
    M = R @ cam.T_robot_camera[:3, :3].T
    return math.atan2(M[2, 1], M[1, 1]), math.atan2(M[0, 2], M[0, 0])


def _reference_up(n, w, ref, max_angle_deg):
    """Two gated weighted means, plain numpy: the definition estimate_up implements."""
    n = n / np.linalg.norm(n, axis=1)[:, None]
    cos_max = math.cos(math.radians(max_angle_deg))
    used = np.zeros(len(n), dtype=bool)
    up = None
    for _ in range(2):
        now = (n @ (ref / np.linalg.norm(ref)) >= cos_max) & (w > 0)
        if not now.any():
            break
        used = now
        ref = (w[used, None] * n[used]).sum(axis=0)
        up = ref / np.linalg.norm(ref)
    return up, used


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 12), st.floats(2.0, 30.0))
def test_estimate_up_matches_the_plain_definition(seed, n, max_angle_deg):
    rng = np.random.default_rng(seed)
    normals = np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.2, (n, 3))
    weights = rng.choice([0.0, 1.0, 7.5, 300.0], n)
    ref = np.array([0.0, 0.05, 1.0])
    up, std, used = estimate_up(normals, weights, ref, max_angle_deg)
    want, want_used = _reference_up(normals, weights, ref, max_angle_deg)
    assert used.tolist() == want_used.tolist()
    if want is None:
        assert up is None and math.isnan(std)
    else:
        assert np.allclose(up, want, atol=1e-14)
        assert math.isnan(std) == (used.sum() < 2)


def test_a_rotated_nominal_mount_is_handled():
    """Image top towards the robot's left instead of its front, and an offset from the centre."""
    base = default_world()
    world = World(room=base.room, beacons=base.beacons, camera=base.camera, robot=base.robot)
    cam = Camera.from_params(world.camera)
    T = np.array(cam.T_robot_camera)
    yaw = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    T[:3, :3] = yaw @ T[:3, :3]
    T[:2, 3] = [0.05, -0.03]
    cam2 = Camera(cam.width, cam.height, cam.K, T)
    pose = (1.0, -0.4, 2.5)
    dets = synthetic_detections(world, pose, cam2, cam2.with_tilt((-1.0, 1.8)))
    for method in ("pose", "lsq", "paper"):
        fix = estimate_pose(dets, world, cam2, method=method)
        assert fix.ok, fix.reason
        assert math.hypot(fix.x - pose[0], fix.y - pose[1]) < 1e-6, method
        assert abs(fix.theta - pose[2]) < 1e-6
