"""detect(): decoding, rejection of non-beacons, accuracy on rendered frames, robustness, validation."""

import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from naive_vision import paint_beacon
from omniloc.errors import InputError
from omniloc.world.coverage import visible_mask
from omniloc.geometry.camera import intrinsics
from omniloc.vision import DetectOptions, detect, fit_ceiling_plane
from omniloc.world.model import Beacon, CameraParams, Room, World, default_world, valid_codes

K = intrinsics(640, 480, 60.0)
RADII = (28.4, 18.5, 8.5)


def blank(h=480, w=640, grey=220):
    return np.full((h, w, 3), grey, np.uint8)


def flat_depth(z=3.9, h=480, w=640):
    return np.full((h, w), z, np.float32)


# ---------------------------------------------------------------- decoding on painted beacons


def test_every_code_decodes_with_subpixel_centre():
    img = blank()
    truth = {}
    rng = np.random.default_rng(5)
    for i, code in enumerate(valid_codes(3)):
        c = (60 + 100 * (i % 6) + rng.uniform(-0.5, 0.5), 80 + 150 * (i // 6) + rng.uniform(-0.5, 0.5))
        paint_beacon(img, c, RADII, code, supersample=8)
        truth[code] = c
    dets = detect(img, flat_depth(), K)
    assert sorted(d.code for d in dets) == sorted(truth)
    for d in dets:
        assert math.hypot(d.u - truth[d.code][0], d.v - truth[d.code][1]) < 0.03
        assert d.radii_px[0] > d.radii_px[1] > d.radii_px[2]
        assert abs(d.radii_px[0] - RADII[0]) < 1.0 and abs(d.radii_px[2] - RADII[2]) < 1.0
        # range to a point on the flat ceiling at planar depth 3.9 m
        xn, yn = (d.u - K[0, 2]) / K[0, 0], (d.v - K[1, 2]) / K[1, 1]
        assert d.range_m == pytest.approx(3.9 * math.sqrt(1 + xn * xn + yn * yn), rel=1e-6)
        assert d.point_camera[2] == pytest.approx(3.9, rel=1e-6)
        assert np.allclose(d.normal_camera, (0, 0, 1), atol=1e-6)
        assert np.allclose(np.linalg.norm(d.bearing), 1.0)
        assert d.n_pixels == pytest.approx(math.pi * RADII[0] ** 2, rel=0.08)


def test_dim_and_impure_colours_still_decode():
    colours = {1: (150, 20, 10), 2: (40, 170, 60), 3: (30, 40, 160)}
    img = blank(grey=120)
    paint_beacon(img, (320.3, 240.6), RADII, "213", colours=colours)
    (d,) = detect(img, None, K)
    assert d.code == "213" and abs(d.u - 320.3) < 0.1 and abs(d.v - 240.6) < 0.1


def test_no_depth_uses_ceiling_distance_or_reports_no_range():
    img = paint_beacon(blank(), (200.0, 150.0), RADII, "131")
    (d,) = detect(img, None, K)
    assert d.point_camera is None and d.range_m is None and d.normal_camera is None
    (d,) = detect(img, None, K, ceiling_distance_m=3.5)
    assert d.point_camera[2] == pytest.approx(3.5) and d.normal_camera is None
    # an all-invalid depth image falls back the same way
    (d,) = detect(img, np.zeros((480, 640), np.float32), K, ceiling_distance_m=3.5)
    assert d.range_m == pytest.approx(np.linalg.norm(d.point_camera))
    assert d.point_camera[2] == pytest.approx(3.5)


@pytest.mark.parametrize(
    "paint",
    [
        lambda img: paint_beacon(img, (300, 200), RADII, "113"),  # adjacent rings alike: merge into 2 blobs
        lambda img: paint_beacon(img, (10, 200), RADII, "123"),  # cut by the left border
        lambda img: paint_beacon(img, (300, 470), RADII, "123"),  # cut by the bottom border
        lambda img: paint_beacon(img, (300, 200), (28, 27, 8), "123"),  # implausible ratio 27 / 28
        lambda img: paint_beacon(img, (300, 200), (28, 18, 8), "12"),  # only two disks
        lambda img: paint_beacon(img, (300, 200), (28, 3.0, 1.5), "123"),  # inner disks below min size
    ],
)
def test_what_is_not_a_whole_beacon_is_rejected(paint):
    # in a three-ring search: "113" merges into the valid two-ring image "13", a drawing no detector can tell apart
    img = blank()
    paint(img)
    assert detect(img, flat_depth(), K, rings=3) == []


def test_nested_rectangles_and_offset_disks_are_rejected():
    img = blank()
    img[100:160, 100:160] = (255, 0, 0)
    img[110:150, 110:150] = (0, 255, 0)
    img[122:138, 122:138] = (0, 0, 255)
    paint_beacon(img, (400, 300), (28,), "1")
    paint_beacon(img, (408, 300), (17,), "2")  # not concentric
    paint_beacon(img, (400, 300), (7,), "3")
    assert detect(img, flat_depth(), K) == []


def test_every_ring_count_by_default_and_only_those_asked_for():
    from omniloc.world.model import RING_COUNTS

    assert DetectOptions().rings == RING_COUNTS and DetectOptions().grouping.rings == RING_COUNTS
    img = blank()
    truth = {"31": (100.0, 100.0), "1232": (300.0, 120.0), "21321": (500.0, 130.0), "312312": (200.0, 330.0),
             "213": (470.0, 350.0)}
    for code, c in truth.items():
        n = len(code)
        paint_beacon(img, c, tuple(60.0 * (0.72 ** i) if n == 6 else 50.0 * (0.7 ** i) for i in range(n)), code)
    found = {d.code: (d.u, d.v) for d in detect(img, None, K)}
    assert set(found) == set(truth)
    for code, (u, v) in found.items():
        assert math.hypot(u - truth[code][0], v - truth[code][1]) < 0.5
    assert [d.code for d in detect(img, None, K, rings=(2, 3))] == ["31", "213"]
    assert [d.code for d in detect(img, None, K, rings=4)] == ["1232"]


# ---------------------------------------------------------------- never raises, finds nothing on non-beacons


@settings(max_examples=25)
@given(
    st.integers(1, 60),
    st.integers(1, 60),
    st.integers(0, 2**32 - 1),
    st.sampled_from(["zeros", "nan", "random", "negative"]),
)
def test_never_raises_on_any_image(h, w, seed, depth_kind):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    if rng.random() < 0.5:  # large areas of pure colour too
        img[: h // 2] = np.array([(255, 0, 0), (0, 255, 0), (0, 0, 255)])[rng.integers(0, 3, (h // 2, w))]
    depth = {
        "zeros": np.zeros((h, w), np.float32),
        "nan": np.where(rng.random((h, w)) < 0.5, np.nan, np.inf).astype(np.float32),
        "random": rng.uniform(-1, 10, (h, w)).astype(np.float32),
        "negative": -np.ones((h, w), np.float64),
    }[depth_kind]
    if (depth < 0).any():  # negative depth is bad input, as for the depth readers (issue 14)
        with pytest.raises(InputError, match="depth"):
            detect(img, depth, K, ceiling_distance_m=2.0 if seed % 2 else None)
        return
    dets = detect(img, depth, K, ceiling_distance_m=2.0 if seed % 2 else None)
    assert isinstance(dets, list)
    for d in dets:
        assert d.range_m is None or math.isfinite(d.range_m)


@settings(max_examples=40)
@given(
    st.integers(0, 255),
    st.lists(
        st.tuples(
            st.integers(0, 639), st.integers(0, 479), st.integers(1, 200), st.integers(1, 200),
            st.sampled_from([(255, 0, 0), (0, 255, 0), (0, 0, 255), (180, 40, 30), (255, 255, 0)]),
        ),
        max_size=8,
    ),
    st.lists(
        st.tuples(st.floats(0, 639), st.floats(0, 479), st.floats(2, 60), st.sampled_from("123")),
        max_size=2,
    ),
    st.integers(0, 2**32 - 1),
    st.booleans(),
)
def test_finds_nothing_without_beacons(grey, rects, disks, seed, noisy):
    img = blank(grey=grey)
    for x, y, w, h, colour in rects:
        img[y:y + h, x:x + w] = colour
    for x, y, r, code in disks:
        paint_beacon(img, (x, y), (r,), code)
    if noisy:
        rng = np.random.default_rng(seed)
        img = np.clip(img + rng.normal(0, 8, img.shape), 0, 255).astype(np.uint8)
    assert detect(img, flat_depth(), K) == []


def test_finds_nothing_in_noise_and_uniform_colour():
    rng = np.random.default_rng(0)
    assert detect(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8), flat_depth(), K) == []
    for colour in [(255, 0, 0), (0, 255, 0), (10, 10, 200), (220, 220, 220)]:
        img = np.empty((480, 640, 3), np.uint8)
        img[:] = colour
        assert detect(img, flat_depth(), K) == []


# ---------------------------------------------------------------- validation


def test_inputs_are_validated_and_never_modified():
    img = paint_beacon(blank(), (200.0, 150.0), RADII, "131")
    depth = flat_depth()
    img0, depth0, K0 = img.copy(), depth.copy(), K.copy()
    detect(img, depth, K)
    assert np.array_equal(img, img0) and np.array_equal(depth, depth0) and np.array_equal(K, K0)
    with pytest.raises(ValueError, match="rgb"):
        detect(img[..., 0], depth, K)
    with pytest.raises(ValueError, match="uint8"):
        detect(img.astype(np.float32), depth, K)
    with pytest.raises(ValueError, match="does not match"):
        detect(img, depth[:-1], K)
    with pytest.raises(ValueError, match="floating"):
        detect(img, (depth * 1000).astype(np.uint16), K)
    with pytest.raises(ValueError, match="K"):
        detect(img, depth, np.eye(2))
    with pytest.raises(ValueError, match="K"):
        detect(img, depth, [[0, 0, 1], [0, 1, 1], [0, 0, 1]])
    with pytest.raises(TypeError, match="unknown option"):
        detect(img, depth, K, min_sat=0.2)
    with pytest.raises(ValueError, match="ceiling_distance_m"):
        detect(img, depth, K, ceiling_distance_m=-1.0)
    with pytest.raises(ValueError, match="sample_step"):
        DetectOptions(sample_step=0)


# ---------------------------------------------------------------- rendered frames

render = pytest.importorskip("omniloc.render.renderer").render


def other_world():
    codes = valid_codes(3)
    beacons = [Beacon(codes[i * 3 + j], x, y, (0.16, 0.09, 0.04))
               for i, x in enumerate((-2.2, -0.75, 0.75, 2.2)) for j, y in enumerate((-1.2, 0.0, 1.2))]
    return World(room=Room(6.0, 4.0, 3.0), beacons=tuple(beacons),
                 camera=CameraParams(width=848, height=480, hfov_deg=87.0, mount_height=0.25, tilt_deg=(0.8, -0.5)))


def score(world, noise, n, seed):
    rng = np.random.default_rng(seed)
    hx, hy = world.room.length / 2 - 0.3, world.room.width / 2 - 0.3
    codes = [b.code for b in world.beacons]
    centres = np.array([[b.x, b.y, world.room.height] for b in world.beacons])
    expected = found = wrong = 0
    ce, re = [], []
    for _ in range(n):
        pose = (rng.uniform(-hx, hx), rng.uniform(-hy, hy), rng.uniform(-np.pi, np.pi))
        frame = render(world, pose, noise=noise, rng=rng)
        T_cw = np.linalg.inv(frame.T_world_camera)
        p_cam = centres @ T_cw[:3, :3].T + T_cw[:3, 3]
        uv = frame.camera.project(p_cam)
        visible = visible_mask(world, frame.pose, frame.camera)[0]
        matched = np.zeros(len(codes), bool)
        for d in detect(frame.rgb, frame.depth, frame.camera.K):
            dist = np.hypot(uv[:, 0] - d.u, uv[:, 1] - d.v)
            i = int(np.argmin(dist))
            if dist[i] > 2 or codes[i] != d.code:
                wrong += 1
                continue
            matched[i] = True
            ce.append(dist[i])
            re.append(d.range_m - np.linalg.norm(p_cam[i]))
        expected += visible.sum()
        found += (matched & visible).sum()
    return found / expected, wrong, np.sqrt(np.mean(np.square(ce))), np.sqrt(np.mean(np.square(re)))


@pytest.mark.parametrize("world", [default_world(), other_world()], ids=["default", "other"])
@pytest.mark.parametrize("noise, centre_px, range_m", [("none", 0.05, 0.0005), ("realistic", 0.15, 0.002)])
def test_accuracy_on_rendered_frames(world, noise, centre_px, range_m):
    recall, wrong, centre_rms, range_rms = score(world, noise, 25, seed=11)
    assert recall == 1.0
    assert wrong == 0
    assert centre_rms <= centre_px
    assert range_rms <= range_m


def test_ceiling_plane_is_exact_without_noise_even_beside_walls():
    from omniloc.geometry.camera import Camera

    world = default_world()
    rng = np.random.default_rng(8)
    # the first two once defeated a robust start that stopped before converging
    poses = [(-2.84259447, 0.18407932, 0.23230243), (-3.23861311, 0.00085543, -2.99948127),
             (3.75, 1.25, 0.2), (-3.7, 0.0, 1.6), (0.0, -1.2, -2.5), (0.3, 0.1, 0.0)]
    poses += [(rng.uniform(-3.75, 3.75), rng.uniform(-1.25, 1.25), rng.uniform(-3, 3)) for _ in range(12)]
    for i, pose in enumerate(poses):
        tilt = (0.0, 0.0) if i < 2 else rng.uniform(-2, 2, 2)
        camera = Camera.from_params(world.camera).with_tilt(tilt)
        frame = render(world, pose, camera=camera)
        plane = fit_ceiling_plane(frame.depth, camera.K)
        T_cw = np.linalg.inv(frame.T_world_camera)
        true_normal = T_cw[:3, :3] @ np.array([0.0, 0.0, 1.0])
        assert np.linalg.norm(np.array(plane.normal) - true_normal) < 1e-5, pose
        assert plane.distance_m == pytest.approx(world.room.height - frame.T_world_camera[2, 3], abs=2e-5), pose


def test_ceiling_normal_and_range_near_walls_with_tilt():
    world = default_world()
    rng = np.random.default_rng(2)
    for pose, tilt in [((3.7, 1.2, 0.3), (1.5, -1.0)), ((-3.75, -1.25, 2.0), (-2.0, 0.5)), ((0.0, 1.25, 1.0), (0.0, 2.0))]:
        from omniloc.geometry.camera import Camera

        camera = Camera.from_params(world.camera).with_tilt(tilt)
        frame = render(world, pose, noise="realistic", rng=rng, camera=camera)
        plane = fit_ceiling_plane(frame.depth, camera.K)
        T_cw = np.linalg.inv(frame.T_world_camera)
        true_normal = T_cw[:3, :3] @ np.array([0.0, 0.0, 1.0])
        true_distance = world.room.height - frame.T_world_camera[2, 3]
        angle = math.acos(min(1.0, float(np.dot(plane.normal, true_normal))))
        # noise-limited: about 1e-4 rad per axis in open view, 2.6e-4 with half the view on walls
        assert angle < 7e-4, (pose, angle)
        assert plane.distance_m == pytest.approx(true_distance, abs=1.5e-3)
        for d in detect(frame.rgb, frame.depth, camera.K):
            p = T_cw[:3, :3] @ np.array([*[(b.x, b.y) for b in world.beacons if b.code == d.code][0],
                                          world.room.height]) + T_cw[:3, 3]
            assert d.range_m == pytest.approx(np.linalg.norm(p), abs=3e-3)


# ---------------------------------------------------------------- walls filling the view
#
# An end wall that fills a large part of the view once pulled the unseeded
# robust plane fit 9.5-18 degrees off (x = +-2.75 ... 3.05 m, y = 0, facing or
# away from the wall): every range was wrong and estimate_pose reported a
# ~9.6 degree tilt and a fix 0.1-0.6 m off, or dropped all beacons. detect now
# starts the fit from the depth on the beacons' disks.

WALL_POSES = [
    ((-2.75, -0.05, 0.0), (0.0, 0.0)),  # the reported frame
    ((2.75, 0.0, math.pi), (0.0, 0.0)),
    ((-2.75, 0.0, math.pi), (0.0, 0.0)),
    ((-3.05, 0.0, math.pi), (0.0, 0.0)),  # all beacons once dropped for a wrong range
    ((2.9, 0.0, 0.0), (0.0, 0.0)),
    ((3.7, 0.0, 0.0), (0.0, 0.0)),  # end wall 0.3 m ahead
    ((3.75, 1.25, math.radians(45)), (0.0, 0.0)),  # corners
    ((-3.75, -1.25, math.radians(-135)), (0.0, 0.0)),
    ((-2.75, -0.05, 0.0), (1.5, -2.0)),  # tilted camera
    ((2.9, 0.1, math.pi), (-2.0, 1.5)),
    ((3.7, -1.2, 2.4), (1.5, -2.0)),
    ((-3.7, 1.2, -0.7), (2.0, 2.0)),
]


def true_ceiling(world, frame):
    """Ceiling normal in the camera frame, and each beacon's centre there [m]."""
    T_cw = np.linalg.inv(frame.T_world_camera)
    normal = T_cw[:3, :3] @ np.array([0.0, 0.0, 1.0])
    centres = {b.code: T_cw[:3, :3] @ np.array([b.x, b.y, world.room.height]) + T_cw[:3, 3]
               for b in world.beacons}
    return normal, centres


@pytest.mark.parametrize("pose, tilt", WALL_POSES)
def test_walls_filling_the_view_leave_normal_ranges_and_pose_exact(pose, tilt):
    from omniloc.localize.estimate import estimate_pose
    from omniloc.geometry.camera import Camera

    world = default_world()
    camera = Camera.from_params(world.camera).with_tilt(tilt)
    frame = render(world, pose, camera=camera)
    normal, centres = true_ceiling(world, frame)
    dets = detect(frame.rgb, frame.depth, camera.K)
    assert len(dets) >= 2
    for d in dets:
        angle = math.degrees(math.acos(min(1.0, float(np.dot(d.normal_camera, normal)))))
        assert angle < 0.05, (pose, tilt, d.code, angle)
        assert d.range_m == pytest.approx(np.linalg.norm(centres[d.code]), abs=1e-3), (pose, tilt, d.code)
    # the localizer knows only the nominal mount and measures the tilt from the normals
    fix = estimate_pose(dets, world, Camera.from_params(world.camera))
    assert fix.ok, fix.reason
    assert math.hypot(fix.x - pose[0], fix.y - pose[1]) < 2e-3, (pose, tilt, fix)
    assert abs(math.remainder(fix.theta - pose[2], 2 * math.pi)) < 1e-4
    assert np.allclose(fix.tilt_deg, tilt, atol=0.01), (pose, tilt, fix.tilt_deg)


def test_walls_filling_the_view_with_realistic_noise():
    from omniloc.localize.estimate import estimate_pose
    from omniloc.geometry.camera import Camera

    world = default_world()
    rng = np.random.default_rng(12)
    for pose, tilt in WALL_POSES[:6] + WALL_POSES[8:]:
        camera = Camera.from_params(world.camera).with_tilt(tilt)
        frame = render(world, pose, noise="realistic", rng=rng, camera=camera)
        normal, centres = true_ceiling(world, frame)
        dets = detect(frame.rgb, frame.depth, camera.K)
        # noise-limited: ~3e-4 rad RMS, up to ~1.2e-3 with 60 % of the view on walls (was up to 0.3 rad)
        angle = math.acos(min(1.0, float(np.dot(dets[0].normal_camera, normal))))
        assert angle < 2.5e-3, (pose, tilt, angle)
        for d in dets:
            assert d.range_m == pytest.approx(np.linalg.norm(centres[d.code]), abs=8e-3), (pose, tilt, d.code)
        fix = estimate_pose(dets, world, Camera.from_params(world.camera))
        assert fix.ok, fix.reason
        assert math.hypot(fix.x - pose[0], fix.y - pose[1]) < 0.02, (pose, tilt, fix)
        assert np.allclose(fix.tilt_deg, tilt, atol=0.15), (pose, tilt, fix.tilt_deg)


def naive_disk_plane(depth, K, disks):
    """Least squares of 1 / z = a xn + b yn + c over the valid pixels within each disk
    (a pixel in two disks counts twice), with numpy."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    valid = (depth > 0) & np.isfinite(depth)
    rows, iz = [], []
    for du, dv, r in disks:
        ok = valid & ((u - du) ** 2 + (v - dv) ** 2 <= r * r)
        rows.append(np.column_stack([(u[ok] - K[0, 2]) / K[0, 0], (v[ok] - K[1, 2]) / K[1, 1], np.ones(ok.sum())]))
        iz.append(1.0 / depth[ok].astype(float))
    A, iz = np.concatenate(rows), np.concatenate(iz)
    if len(iz) < 3:
        return None, None, None, len(iz)
    coef = np.linalg.lstsq(A, iz, rcond=None)[0]
    sigma = math.sqrt(np.sum((iz - A @ coef) ** 2) / (len(iz) - 3))
    return coef, sigma, np.linalg.inv(A.T @ A), len(iz)


@settings(max_examples=20)
@given(st.integers(0, 2**32 - 1), st.sampled_from([(48, 64), (61, 83), (17, 16)]), st.integers(1, 3),
       st.sampled_from([16, 7]))
def test_block_sums_kernel_matches_numpy(seed, shape, row_step, block):
    """Per-block sums of the valid pixels, for sizes that are not multiples of the
    block, odd numbers of rows per block and invalid depth (0, -0, -1, inf, NaN)."""
    from omniloc.vision.measure import _pixel_coordinates, block_sums

    rng = np.random.default_rng(seed)
    h, w = shape
    Kq = intrinsics(w, h, 60.0)
    xs, xs32, ys = _pixel_coordinates(w, h, Kq[0, 0], Kq[1, 1], Kq[0, 2], Kq[1, 2])
    coef = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.25])
    yn, xn = np.meshgrid(ys, xs32.astype(float), indexing="ij")
    iz = coef[0] * xn + coef[1] * yn + coef[2] + rng.normal(0, 0.004, (h, w))
    iz[rng.random((h, w)) < 0.05] += 0.05  # a wall, say: counted like the rest
    depth = (1.0 / iz).astype(np.float32)
    bad = rng.random((h, w))
    depth[bad < 0.03] = 0.0
    depth[(bad >= 0.03) & (bad < 0.04)] = -1.0
    depth[(bad >= 0.04) & (bad < 0.05)] = np.inf
    depth[(bad >= 0.05) & (bad < 0.06)] = np.nan
    depth[(bad >= 0.06) & (bad < 0.07)] = -0.0
    sums = block_sums(depth, xs32, ys, row_step, block)

    with np.errstate(divide="ignore", invalid="ignore"):
        v = 1.0 / depth.astype(float)
    take = (depth > 0) & np.isfinite(depth)
    v = np.where(take, v, 0.0)
    take[(np.arange(h) % row_step) != row_step // 2] = False
    want = np.zeros_like(sums)
    for j, q in enumerate((np.ones_like(xn), xn, yn, xn * xn, xn * yn, yn * yn, v, xn * v, yn * v)):
        q = np.where(take, q, 0.0)
        for by in range(sums.shape[0]):
            for bx in range(sums.shape[1]):
                want[by, bx, j] = q[by * block:(by + 1) * block, bx * block:(bx + 1) * block].sum()
    assert np.array_equal(sums[..., 0], want[..., 0])
    assert np.allclose(sums, want, rtol=1e-5, atol=1e-5)


def test_block_sums_keep_each_blocks_own_plane():
    """The plane of one block's sums matches numpy's least squares over its pixels. The
    float32 sums are taken about each block's centre: raw sums lost the block's small
    spread to rounding (slopes off by 9e-5, and a fit grown from one small seed on
    noise-free depth stopped there)."""
    from omniloc.vision.measure import _pixel_coordinates, block_sums

    h, w = 120, 160
    Kq = intrinsics(w, h, 60.0)
    xs, xs32, ys = _pixel_coordinates(w, h, Kq[0, 0], Kq[1, 1], Kq[0, 2], Kq[1, 2])
    yn, xn = np.meshgrid(ys, xs32.astype(float), indexing="ij")
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(3):
        iz = rng.uniform(-0.05, 0.05) * xn + rng.uniform(-0.05, 0.05) * yn + 0.25
        depth = (1.0 / iz).astype(np.float32)
        v = 1.0 / depth.astype(float)
        sums = block_sums(depth, xs32, ys, 1, 16)
        for by in range(sums.shape[0]):
            for bx in range(sums.shape[1]):
                n, sx, sy, sxx, sxy, syy, sv, sxv, syv = sums[by, bx]
                got = np.linalg.solve([[sxx, sxy, sx], [sxy, syy, sy], [sx, sy, n]], [sxv, syv, sv])
                sl = np.s_[by * 16:(by + 1) * 16, bx * 16:(bx + 1) * 16]
                A = np.stack([xn[sl].ravel(), yn[sl].ravel(), np.ones(xn[sl].size)], 1)
                want = np.linalg.lstsq(A, v[sl].ravel(), rcond=None)[0]
                worst = max(worst, float(np.abs(got[:2] - want[:2]).max()))
    assert worst < 2e-5


@settings(max_examples=20)
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.sampled_from([0.0, 0.02]))
def test_seed_plane_kernel_matches_numpy(seed, n_disks, invalid):
    from omniloc.vision import _plane as kern
    from omniloc.vision.measure import _pixel_coordinates

    rng = np.random.default_rng(seed)
    h, w = 60, 80
    Kq = intrinsics(w, h, 60.0)
    v, u = np.mgrid[0:h, 0:w]
    xn, yn = (u - Kq[0, 2]) / Kq[0, 0], (v - Kq[1, 2]) / Kq[1, 1]
    iz = 0.25 + rng.uniform(-0.05, 0.05) * xn + rng.uniform(-0.05, 0.05) * yn + rng.normal(0, 0.003, (h, w))
    depth = (1.0 / iz).astype(np.float32)
    depth[rng.random((h, w)) < invalid] = 0.0
    disks = np.column_stack([rng.uniform(-5, w + 5, n_disks), rng.uniform(-5, h + 5, n_disks),
                             rng.uniform(3, 15, n_disks)])
    xs, _, ys = _pixel_coordinates(w, h, Kq[0, 0], Kq[1, 1], Kq[0, 2], Kq[1, 2])
    coef, sigma, se, minv, n, ok = kern._disk_plane_kernel(depth, xs, ys, disks)
    want_coef, want_sigma, want_minv, want_n = naive_disk_plane(depth, Kq, disks)
    assert n == want_n
    if n < 30:
        return
    assert ok
    assert np.allclose(coef, want_coef, rtol=0, atol=1e-9)
    assert sigma == pytest.approx(want_sigma, rel=1e-6)
    assert np.allclose(minv, want_minv, rtol=1e-6, atol=1e-12)
    corners = [(xs[0], ys[0]), (xs[-1], ys[0]), (xs[0], ys[-1]), (xs[-1], ys[-1])]
    want_se = want_sigma * math.sqrt(max(np.array([x, y, 1.0]) @ want_minv @ np.array([x, y, 1.0])
                                         for x, y in corners))
    assert se == pytest.approx(want_se, rel=1e-6)


def test_fit_ceiling_plane_seeds():
    from omniloc.geometry.camera import Camera

    world = default_world()
    camera = Camera.from_params(world.camera)
    frame = render(world, (-2.75, -0.05, 0.0), noise="realistic", rng=np.random.default_rng(3), camera=camera)
    normal, _ = true_ceiling(world, frame)
    dets = detect(frame.rgb, frame.depth, camera.K)
    disks = [(d.u, d.v, d.radii_px[0]) for d in dets]

    def angle(plane):
        return math.acos(min(1.0, float(np.dot(plane.normal, normal))))

    # Without seeds the wall pulls the fit off (on exact depth; with noise it depends on the
    # draw). With all disks, one, or one small disk it is exact on exact depth and
    # noise-limited with noise.
    clean = render(world, (-2.75, -0.05, 0.0), camera=camera)
    assert angle(fit_ceiling_plane(clean.depth, camera.K)) > 0.05
    for seeds in (disks, disks[:1], [(d[0], d[1], 6.0) for d in disks[-1:]], [(d[0], d[1], 6.0) for d in disks[:1]]):
        for depth, tol in ((clean.depth, 1e-6), (frame.depth, 1e-3)):
            plane = fit_ceiling_plane(depth, camera.K, seeds=seeds)
            assert angle(plane) < tol, seeds
            assert plane.distance_m == pytest.approx(world.room.height - frame.T_world_camera[2, 3], abs=2e-3)
    # seeds that give no ceiling-like plane (no valid depth there) fall back to the unseeded fit
    depth = frame.depth.copy()
    depth[:60, :60] = 0.0
    fallback = fit_ceiling_plane(depth, camera.K, seeds=[(30.0, 30.0, 20.0)])
    assert fallback == fit_ceiling_plane(depth, camera.K)
    assert fit_ceiling_plane(frame.depth, camera.K, seeds=[]) == fit_ceiling_plane(frame.depth, camera.K)
    for bad, match in (([(1.0, 2.0)], "shape"), ([(1.0, 2.0, 0.0)], "radius > 0"),
                       ([(np.nan, 2.0, 3.0)], "finite"), ("abc", "rows")):
        with pytest.raises(ValueError, match=f"seeds.*{match}"):
            fit_ceiling_plane(frame.depth, camera.K, seeds=bad)


# ---------------------------------------------------------------- command line


@pytest.fixture
def frame_files(tmp_path):
    imageio = pytest.importorskip("omniloc.io.files")
    world = default_world()
    frame = render(world, (0.5, 0.2, math.radians(30)), noise="realistic", rng=np.random.default_rng(4))
    imageio.write_rgb(tmp_path / "rgb.png", frame.rgb)
    imageio.write_depth(tmp_path / "depth.png", frame.depth)
    np.save(tmp_path / "depth.npy", frame.depth)
    imageio.write_camera_json(tmp_path / "camera.json", frame.camera, frame.T_world_camera)
    return tmp_path, frame


def test_cli_detect_json_matches_the_api(frame_files, capsys):
    import json

    from omniloc.cli import main

    d, frame = frame_files
    rc = main(["detect", "--rgb", str(d / "rgb.png"), "--depth", str(d / "depth.npy"),
               "--camera", str(d / "camera.json"), "--json", "-", "--overlay", str(d / "overlay.png")])
    out = capsys.readouterr().out
    assert rc == 0
    data = json.loads(out)
    want = detect(frame.rgb, frame.depth, frame.camera.K)
    assert [b["code"] for b in data["beacons"]] == [w.code for w in want] and len(want) >= 3
    for b, w in zip(data["beacons"], want):
        assert set(b) >= {"code", "u", "v", "radii_px", "point_camera", "range_m", "n_pixels"}
        assert b["u"] == pytest.approx(w.u) and b["range_m"] == pytest.approx(w.range_m)
    overlay = pytest.importorskip("omniloc.io.files").read_rgb(d / "overlay.png")
    assert overlay.shape == frame.rgb.shape and not np.array_equal(overlay, frame.rgb)


def test_cli_detect_text_png_depth_and_no_depth(frame_files, capsys):
    from omniloc.cli import main

    d, frame = frame_files
    assert main(["detect", "--rgb", str(d / "rgb.png"), "--depth", str(d / "depth.png"),
                 "--camera", str(d / "camera.json")]) == 0
    text = capsys.readouterr().out
    want = detect(frame.rgb, frame.depth, frame.camera.K)
    assert text.startswith(f"{len(want)} beacon(s):") and all(w.code in text for w in want)
    assert main(["detect", "--rgb", str(d / "rgb.png"), "--camera", str(d / "camera.json"),
                 "--ceiling-distance", "3.9"]) == 0
    assert "beacon(s)" in capsys.readouterr().out


@pytest.mark.parametrize("change", ["missing_rgb", "missing_camera", "bad_depth", "size", "bad_option"])
def test_cli_detect_bad_input_exits_2_with_one_line(frame_files, capsys, change):
    from omniloc.cli import main

    d, frame = frame_files
    args = {"--rgb": d / "rgb.png", "--depth": d / "depth.npy", "--camera": d / "camera.json"}
    extra = []
    if change == "missing_rgb":
        args["--rgb"] = d / "nope.png"
    elif change == "missing_camera":
        args["--camera"] = d / "nope.json"
    elif change == "bad_depth":
        (d / "junk.npy").write_bytes(b"not numpy")
        args["--depth"] = d / "junk.npy"
    elif change == "size":
        np.save(d / "small.npy", frame.depth[:-2])
        args["--depth"] = d / "small.npy"
    else:
        extra = ["--min-saturation", "nan"]
    argv = ["detect"] + [str(x) for kv in args.items() for x in kv] + extra
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("omniloc detect: error:") and "\n" not in err


def _random_frames(seed, n):
    """``n`` realistic frames of the default world at random poses."""
    world = default_world()
    rng = np.random.default_rng(seed)
    for _ in range(n):
        pose = (rng.uniform(-3.5, 3.5), rng.uniform(-1.2, 1.2), rng.uniform(-np.pi, np.pi))
        yield render(world, pose, noise="realistic", rng=rng)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has one thread: no second path to compare")
def test_threads_and_calling_thread_give_the_same_detections():
    # one compiled kernel for both ways, strict floating point inside it
    for frame in _random_frames(21, 6):
        K = frame.camera.K
        on_threads = detect(frame.rgb, frame.depth, K, parallel=True)
        assert on_threads and on_threads == detect(frame.rgb, frame.depth, K, parallel=False)
        assert on_threads == detect(frame.rgb, frame.depth, K)
    with pytest.raises(ValueError, match="parallel"):
        detect(frame.rgb, frame.depth, K, parallel="yes")


def test_more_beacons_than_the_pass_buffers_hold():
    # 12 x 12 small beacons: more than _passes.MAX_BEACONS, so the blobs are grouped again
    from omniloc.vision import _passes

    n_side = 12
    assert n_side * n_side > _passes.MAX_BEACONS
    img = blank(h=n_side * 44, w=n_side * 44)
    for i in range(n_side):
        for j in range(n_side):
            paint_beacon(img, (22.3 + 44 * j, 22.6 + 44 * i), (18.0, 11.0, 5.5), "123", supersample=2)
    K = intrinsics(img.shape[1], img.shape[0], 70.0)
    found = detect(img, flat_depth(h=img.shape[0], w=img.shape[1]), K)
    assert len(found) == n_side * n_side and {d.code for d in found} == {"123"}
    assert found == detect(img, flat_depth(h=img.shape[0], w=img.shape[1]), K, parallel=False)


def test_ceiling_plane_is_the_plane_detect_uses():
    from omniloc.vision.detect import ceiling_plane

    for frame in _random_frames(5, 3):
        found = detect(frame.rgb, frame.depth, frame.camera.K)
        plane = ceiling_plane(frame.depth, frame.camera.K, seeds=_blob_seeds(frame))
        assert found and all(d.normal_camera == plane.normal for d in found)


def _blob_seeds(frame):
    """The beacons' disks as detect seeds the plane fit: blob centroid and outer radius."""
    from omniloc.vision import DetectOptions, _labels, grouping

    opts = DetectOptions()
    stats, _ = _labels._detect_blobs(frame.rgb, opts.colour_rule(frame.rgb), opts.sample_step, opts.tile_px)
    return [(b.u, b.v, b.radii_px[0]) for b in grouping.group_beacons(stats, frame.rgb.shape, opts.grouping)]


@pytest.mark.parametrize("lens", [None, (-0.25, 0.05, 0.002, -0.001, 0.0)])
def test_wrong_depth_returns_inside_the_disks_move_no_range(lens):
    # Speckle (a valid but wrong depth: a stereo mismatch) on a few pixels of one beacon's disk:
    # the start plane of the ceiling fit is robust to it, so every range stays as it was and the
    # fix stays exact; a plain least-squares start was moved 15 mm by 3 pixels of 2,000.
    from omniloc.geometry.camera import Camera
    from omniloc.localize.estimate import estimate_pose
    from omniloc.render import render

    world = default_world()
    camera = Camera.from_params(world.camera)
    if lens is not None:
        camera = camera.with_distortion(lens)
    pose = (1.2, 0.4, math.radians(30))
    frame = render(world, pose, noise="none", camera=camera)
    clean = detect(frame.rgb, frame.depth, camera.K, distortion=lens)
    assert len(clean) >= 4
    first = clean[0]
    for pixels in (1, 3, 10, 30):
        for wrong in (0.5, 8.0):
            depth = np.array(frame.depth)
            angles = np.linspace(0.0, 2.0 * np.pi, pixels, endpoint=False)
            r = 0.5 * first.radii_px[0]
            depth[np.round(first.v + r * np.sin(angles)).astype(int),
                  np.round(first.u + r * np.cos(angles)).astype(int)] = wrong
            dets = detect(frame.rgb, depth, camera.K, distortion=lens)
            assert [d.code for d in dets] == [d.code for d in clean]
            for d, c in zip(dets, clean):
                assert abs(d.range_m - c.range_m) < 1e-6, (pixels, wrong, d.code)
            fix = estimate_pose(dets, world, camera)
            assert fix.ok and math.hypot(fix.x - pose[0], fix.y - pose[1]) < 1e-4
