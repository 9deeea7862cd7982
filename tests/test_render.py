"""Tests of omniloc.render: the numba ray-caster against a plain reference, geometry, coverage, noise, CLI."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omniloc.cli import main
from omniloc.world.coverage import visible_mask
from omniloc.io.files import read_camera_json, read_depth, read_frame_files, read_rgb
from omniloc.render import Camera, Frame, NoiseProfile, render
from omniloc.render import _kernels
from omniloc.render.renderer import CEILING_RGB, DISK_RGB
from omniloc.world.model import Beacon, CameraParams, World, default_world

from reference_render import reference_render

WORLD = default_world()


def small_world(beacons, width=40, height=30, hfov=24.0, mount=0.10):
    return World(room=WORLD.room, beacons=tuple(beacons), camera=CameraParams(width, height, hfov, mount))


def back_project_world(frame: Frame) -> np.ndarray:
    """World points (H, W, 3) [m] of every pixel from its depth."""
    h, w = frame.depth.shape
    v, u = np.mgrid[0:h, 0:w]
    pc = frame.camera.back_project(np.stack([u, v], -1), frame.depth)
    T = frame.T_world_camera
    return pc @ T[:3, :3].T + T[:3, 3]


# --------------------------------------------------------------------------- the frame


def test_frame_contents():
    pose = (0.4, -0.2, 0.7)
    f = render(WORLD, pose)
    assert isinstance(f, Frame)
    assert f.rgb.shape == (480, 640, 3) and f.rgb.dtype == np.uint8 and f.rgb.flags.c_contiguous
    assert f.depth.shape == (480, 640) and f.depth.dtype == np.float32
    np.testing.assert_allclose(f.pose, pose)
    np.testing.assert_allclose(f.T_world_camera, f.camera.T_world_camera(pose), atol=1e-12)
    np.testing.assert_allclose(f.camera.K, Camera.from_params(WORLD.camera).K)
    assert np.all(f.depth > 0)


def test_colours_with_noise_none():
    f = render(WORLD, (0.0, 0.0, 0.0))
    colours = {tuple(c) for c in f.rgb.reshape(-1, 3)}
    for c in DISK_RGB.values():
        assert c in colours
    assert CEILING_RGB in colours
    grey = [c for c in colours if c[0] == c[1] == c[2]]
    assert len(grey) >= 2  # the ceiling and the side walls are neutral greys


# --------------------------------------------------------------------------- against the reference


@pytest.mark.parametrize(
    "pose, tilt, wall",
    [
        ((-0.05, 0.02, 0.3), (0.0, 0.0), False),  # upright: analytic rectangle coverage
        ((0.03, -0.04, -1.1), (2.0, -3.0), False),  # tilted: exact quadrilateral coverage
        ((3.75, 1.2, 0.4), (0.0, 25.0), True),  # tilted towards a corner: walls and ceiling
    ],
)
def test_kernel_matches_reference(pose, tilt, wall):
    beacons = [Beacon("213", 0.0, 0.0), Beacon("321", 3.5, 1.1)]
    world = small_world(beacons, width=40, height=30, hfov=70.0 if wall else 12.0)
    camera = Camera.from_params(world.camera).with_tilt(tilt)
    frame = render(world, pose, camera=camera)
    ref_rgb, ref_depth, ref_face = reference_render(world, pose, camera, samples=8)
    np.testing.assert_allclose(frame.depth, ref_depth, rtol=2e-6, atol=2e-6)
    diff = np.abs(frame.rgb.astype(float) - ref_rgb)
    solid = np.all(ref_rgb == np.round(ref_rgb), axis=-1) & np.all(diff < 1, axis=-1)
    edge = ~solid
    # the reference's 64 samples per pixel resolve coverage to about 1/8 of a pixel
    assert diff.max() <= 40
    assert diff[edge].mean() <= 6 if edge.any() else True
    if wall:
        assert len(np.unique(ref_face)) >= 3  # really sees walls and the ceiling
    else:
        assert edge.sum() > 20 and (solid.sum() > 100)


def test_exact_solid_pixels_match_reference():
    world = small_world([Beacon("131", 0.0, 0.0)], hfov=10.0)
    rgb, _, _ = reference_render(world, (0.01, 0.0, 0.2), samples=4)
    frame = render(world, (0.01, 0.0, 0.2))
    whole = np.all(rgb == np.round(rgb), axis=-1)  # all samples agree
    interior = whole & (np.abs(frame.rgb.astype(float) - rgb).max(-1) > 0)
    # a pixel whose samples all agree is either solid or a thin edge the 16 samples missed
    assert interior.sum() <= 0.05 * whole.sum()


# --------------------------------------------------------------------------- coverage


def _grid_area(R, poly, n=600):
    """Area of the disk inside a convex polygon by a fine midpoint grid over its bounding box."""
    poly = np.asarray(poly)
    lo, hi = poly.min(0), poly.max(0)
    xs = lo[0] + (np.arange(n) + 0.5) / n * (hi[0] - lo[0])
    ys = lo[1] + (np.arange(n) + 0.5) / n * (hi[1] - lo[1])
    X, Y = np.meshgrid(xs, ys)
    inside = X**2 + Y**2 <= R * R
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        inside &= (b[0] - a[0]) * (Y - a[1]) - (b[1] - a[1]) * (X - a[0]) >= 0
    return inside.mean() * (hi[0] - lo[0]) * (hi[1] - lo[1])


@settings(max_examples=40)
@given(
    R=st.floats(0.5, 20.0),
    cx=st.floats(-25.0, 25.0),
    cy=st.floats(-25.0, 25.0),
    w=st.floats(0.2, 3.0),
    h=st.floats(0.2, 3.0),
)
def test_disk_rect_area_matches_polygon_and_grid(R, cx, cy, w, h):
    x0, x1, y0, y1 = cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2
    rect = _kernels._disk_rect_area(R, x0, x1, y0, y1)
    quad = _kernels._disk_quad_area(R, x0, y0, x1, y0, x1, y1, x0, y1)
    assert -1e-12 <= rect <= w * h * (1 + 1e-12)
    assert rect == pytest.approx(quad, abs=1e-9 * w * h + 1e-12)
    grid = _grid_area(R, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
    assert rect == pytest.approx(grid, abs=6e-3 * w * h)


@settings(max_examples=40)
@given(R=st.floats(0.5, 20.0), x=st.floats(-25.0, 25.0), y=st.floats(-25.0, 25.0))
def test_split_quadrant_area_matches_quadrant_area(R, x, y):
    # the renderer's edge bands evaluate _quadrant_area from per-column and per-row parts
    X, sqx, ax = _kernels._chord(R, x, R + 1.0)
    Y, sqy, ay = _kernels._chord(R, y, R + 1.0)
    sgn = math.copysign(1.0, x) * math.copysign(1.0, y)
    split = _kernels._quadrant_area_split(R, sgn, X, sqx, ax, Y, sqy, ay)
    assert split == pytest.approx(_kernels._quadrant_area(R, x, y), abs=1e-9 * R * R)


@pytest.mark.parametrize("pose", [(0.02, -0.03, 0.7), (-0.11, 0.05, -2.4)])
def test_upright_coverage_matches_per_pixel_rectangle_areas(pose):
    # every pixel of an upright camera's image: the colour from the exact disk/rectangle
    # areas (_disk_rect_area), evaluated pixel by pixel here and band by band in the renderer
    world = small_world([Beacon("213", 0.0, 0.0)], width=64, height=48)
    frame = render(world, pose)
    cam, T = frame.camera, frame.T_world_camera
    ub, vb = cam.project(T[:3, :3].T @ (np.array([0.0, 0.0, world.room.height]) - T[:3, 3]))
    a = world.room.height - T[2, 3]
    sx, sy = a / cam.K[0, 0], a / cam.K[1, 1]
    beacon = world.beacons[0]
    colours = [np.array(CEILING_RGB, float)] + [np.array(DISK_RGB[d], float) for d in beacon.colours]
    expected = np.zeros(frame.rgb.shape)
    for v in range(frame.rgb.shape[0]):
        for u in range(frame.rgb.shape[1]):
            x0, x1 = (u - 0.5 - ub) * sx, (u + 0.5 - ub) * sx
            y0, y1 = (v - 0.5 - vb) * sy, (v + 0.5 - vb) * sy
            cov = [1.0] + [min(max(_kernels._disk_rect_area(R, x0, x1, y0, y1) / (sx * sy), 0.0), 1.0)
                           for R in beacon.radii] + [0.0]
            expected[v, u] = sum((cov[k] - cov[k + 1]) * colours[k] for k in range(len(colours)))
    diff = np.abs(frame.rgb - expected)
    partial = np.any(np.abs(expected - np.round(expected)) > 1e-6, axis=-1)
    assert partial.sum() > 50  # the disk edges cross many pixels
    assert diff.max() <= 0.5 + 1e-6


@settings(max_examples=40)
@given(R=st.floats(0.5, 5.0), cx=st.floats(-6, 6), cy=st.floats(-6, 6), angle=st.floats(0, math.pi),
       shear=st.floats(-0.4, 0.4), size=st.floats(0.3, 2.0))
def test_disk_quad_area_on_skewed_quads(R, cx, cy, angle, shear, size):
    c, s = math.cos(angle), math.sin(angle)
    corners = [(-1, -1), (1, -1), (1, 1 + shear), (-1, 1 - shear)]
    poly = [(cx + size * (c * x - s * y), cy + size * (s * x + c * y)) for x, y in corners]
    area = _kernels._disk_quad_area(R, *[v for p in poly for v in p])
    full = abs(_kernels._disk_quad_area(1e9, *[v for p in poly for v in p]))
    assert area == pytest.approx(_grid_area(R, poly), abs=6e-3 * full)
    assert area == pytest.approx(_kernels._disk_quad_area(R, *[v for p in poly[::-1] for v in p]), abs=1e-12)


def _weighted_centroid(weight):
    v, u = np.mgrid[0 : weight.shape[0], 0 : weight.shape[1]]
    return np.array([(u * weight).sum(), (v * weight).sum()]) / weight.sum()


@pytest.mark.parametrize("tilt", [(0.0, 0.0), (1.0, -0.7)])
def test_disk_centroids_are_unbiased(tilt):
    # code 213: green ring, red middle, blue inner disk; inside the green ring the blue
    # channel is 255 x inner-disk coverage and the red channel 255 x middle-annulus coverage.
    gen = np.random.default_rng(5)
    errors = []
    for _ in range(8):
        x, y = gen.uniform(-0.4, 0.4, 2)
        th = gen.uniform(-math.pi, math.pi)
        world = World(room=WORLD.room, beacons=(Beacon("213", 0.0, 0.0),), camera=WORLD.camera)
        camera = Camera.from_params(world.camera).with_tilt(tilt)
        f = render(world, (x, y, th), camera=camera)
        T = f.T_world_camera
        centre = camera.project(T[:3, :3].T @ (np.array([0.0, 0.0, world.room.height]) - T[:3, 3]))
        u0, v0 = np.round(centre).astype(int)
        win = np.s_[v0 - 24 : v0 + 25, u0 - 24 : u0 + 25]
        rgb = f.rgb[win].astype(float)
        dv, du = np.mgrid[-24:25, -24:25]
        in_green = du**2 + dv**2 <= 23**2  # radii: 8.5, 18.5 and 28 px
        offset = np.array([u0 - 24, v0 - 24])
        for channel in (2, 0):
            c = _weighted_centroid(rgb[..., channel] * in_green) + offset
            errors.append(c - centre)
    errors = np.array(errors)
    rms = float(np.sqrt(np.mean(errors**2)))
    assert rms < 0.01, errors


# --------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (1.3, -0.6, 2.0), (-3.0, 0.7, -0.4)])
def test_beacon_centre_pixel_has_inner_colour(pose):
    frame = render(WORLD, pose)
    visible = visible_mask(WORLD, pose)[0]
    assert visible.sum() >= 3
    T = frame.T_world_camera
    for b, seen in zip(WORLD.beacons, visible):
        if not seen:
            continue
        p = T[:3, :3].T @ (np.array([b.x, b.y, WORLD.room.height]) - T[:3, 3])
        u, v = np.round(frame.camera.project(p)).astype(int)
        assert tuple(frame.rgb[v, u]) == DISK_RGB[b.colours[-1]], b.code


def test_ceiling_depth_is_exact():
    frame = render(WORLD, (0.2, 0.1, 0.3))
    ceiling = np.all(frame.rgb == CEILING_RGB, axis=-1)
    expected = WORLD.room.height - WORLD.camera.mount_height
    assert ceiling.mean() > 0.3
    assert np.abs(frame.depth[ceiling] - expected).max() < 1e-3


def test_tilted_camera_sees_every_surface_once():
    world = small_world(WORLD.beacons, width=160, height=120, hfov=90.0)
    camera = Camera.from_params(world.camera).with_tilt((15.0, 30.0))
    pose = (3.6, -1.2, 0.2)
    frame = render(world, pose, camera=camera)
    p = back_project_world(frame)
    room = world.room
    gap = np.stack([room.length / 2 - np.abs(p[..., 0]), room.width / 2 - np.abs(p[..., 1]),
                    room.height - p[..., 2], p[..., 2]], -1)
    # every point lies on the box (one of the gaps is 0) and inside it (none negative)
    assert np.abs(gap.min(-1)).max() < 2e-4
    on_x_wall = np.abs(p[..., 0] - room.length / 2) < 2e-4
    assert on_x_wall.mean() > 0.05  # the tilt towards +x makes the end wall visible
    wall_rgb = frame.rgb[on_x_wall & (np.abs(gap[..., 1:]).min(-1) > 1e-2)]
    assert np.all(wall_rgb == wall_rgb[0]) and wall_rgb[0, 0] == wall_rgb[0, 1] == wall_rgb[0, 2]


def test_wall_depth_for_tilted_camera_near_wall():
    world = small_world((), width=64, height=48, hfov=60.0)
    camera = Camera.from_params(world.camera).with_tilt((0.0, 35.0))
    pose = (3.7, 0.0, 0.0)  # 0.3 m from the x = +4 wall, facing it
    frame = render(world, pose, camera=camera)
    T = frame.T_world_camera
    K = camera.K
    hits = 0
    for v in range(0, 48, 7):
        for u in range(0, 64, 9):
            d = T[:3, :3] @ np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
            if d[0] <= 0:
                continue
            t_wall = (world.room.length / 2 - T[0, 3]) / d[0]
            t_ceiling = (world.room.height - T[2, 3]) / d[2] if d[2] > 0 else np.inf
            if t_wall < t_ceiling:
                hits += 1
                assert frame.depth[v, u] == pytest.approx(t_wall, abs=1e-4)
    assert hits >= 5


def test_beacons_out_of_view_do_not_appear():
    world = World(room=WORLD.room, beacons=(Beacon("123", 3.5, 1.0), Beacon("321", -3.5, -1.0)), camera=WORLD.camera)
    frame = render(world, (0.0, 0.0, 0.0))
    rgb = frame.rgb.astype(int)
    assert np.all(rgb[..., 0] == rgb[..., 1]) and np.all(rgb[..., 1] == rgb[..., 2])
    near = render(world, (3.0, 0.8, 0.0))
    assert np.any(np.all(near.rgb == DISK_RGB[3], axis=-1))


def test_world_without_beacons():
    world = World(room=WORLD.room, beacons=(), camera=WORLD.camera)
    frame = render(world, (0.0, 0.0, 1.0))
    assert np.all(frame.rgb[240, 320] == CEILING_RGB)


# --------------------------------------------------------------------------- noise


def test_same_seed_same_frame_other_seed_different():
    pose = (0.5, 0.2, 0.1)
    a = render(WORLD, pose, "realistic", np.random.default_rng(11))
    b = render(WORLD, pose, "realistic", np.random.default_rng(11))
    c = render(WORLD, pose, "realistic", np.random.default_rng(12))
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    assert not np.array_equal(a.rgb, c.rgb) and not np.array_equal(a.depth, c.depth)
    clean = render(WORLD, pose)
    assert np.array_equal(clean.rgb, render(WORLD, pose).rgb)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has one thread: no second path to compare")
def test_threaded_and_serial_kernels_agree():
    pose = (-1.2, 0.4, 2.5)
    camera = Camera.from_params(WORLD.camera).with_tilt((1.0, -2.0))
    for noise, seed in (("none", None), ("realistic", 3)):
        for cam in (None, camera):
            a = render(WORLD, pose, noise, None if seed is None else np.random.default_rng(seed), camera=cam,
                       parallel=True)
            b = render(WORLD, pose, noise, None if seed is None else np.random.default_rng(seed), camera=cam,
                       parallel=False)
            assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    with pytest.raises(ValueError, match="parallel"):
        render(WORLD, pose, parallel="yes")


@pytest.mark.parametrize("H, n", [(7, 1), (7, 3), (3, 8), (480, 8)])
def test_row_claims_give_every_row_once(H, n):
    """Threads taking turns at _claim_row get every row of the frame exactly once, sets past the
    last row count as done, and a waiting thread returns only when every set is done."""
    work = np.zeros(2, np.int64)
    sets = (work, n, False, 2)
    rows = {0: [], 1: []}
    current = {0: int(_kernels._NONE), 1: int(_kernels._NONE)}
    live = [0, 1]
    turn = 0
    while live:
        t = live[turn % len(live)]
        v = _kernels._claim_row(sets, H, current[t])
        if v == H:
            live.remove(t)
        else:
            rows[t].append(v)
            current[t] = v
        turn += 1
    assert sorted(rows[0] + rows[1]) == list(range(H))
    for t in (0, 1):  # a thread walks each of its sets in steps of n
        assert all(b - a == n or b % n != a % n for a, b in zip(rows[t], rows[t][1:]))
    assert work[0] >= n and work[1] == n
    # the calling thread's call (wait=True) on a finished frame returns at once
    assert _kernels._claim_row((work, n, True, 1), H, int(_kernels._NONE)) == H


def test_noise_profile_derived_flags_follow_its_fields():
    from dataclasses import fields, replace

    from omniloc.render.noise import HARSH, NONE, REALISTIC

    for profile in (NONE, REALISTIC, HARSH, replace(REALISTIC, gain=0.5), replace(NONE, name="other")):
        assert hash(profile) == hash(tuple(getattr(profile, f.name) for f in fields(profile)))
        assert profile.is_exact == all(getattr(profile, f.name) == f.default for f in fields(profile)
                                       if f.name != "name")
    assert NONE.is_exact and replace(NONE, name="other").is_exact and not replace(NONE, gain=0.5).is_exact
    assert HARSH.has_effects and not REALISTIC.has_effects and replace(REALISTIC, jpeg_quality=80).has_effects
    assert replace(REALISTIC, gain=0.92) == REALISTIC and hash(replace(REALISTIC, gain=0.92)) == hash(REALISTIC)


def test_default_thread_policy(monkeypatch):
    from omniloc import _jit
    from omniloc.render import renderer

    many = numba.get_num_threads() > 1
    for stealing in (True, False):
        monkeypatch.setattr(_jit, "work_stealing_threads", lambda: stealing)
        assert renderer._use_threads(64 * 48, None) is False  # waking threads costs more than the frame
        assert renderer._use_threads(640 * 480, None) is (many and stealing)
        assert renderer._use_threads(renderer.PARALLEL_MIN_PIXELS, None) is many
        assert renderer._use_threads(64 * 48, True) is many and renderer._use_threads(640 * 480, False) is False


def test_realistic_noise_statistics():
    pose = (0.0, 0.0, 0.0)
    clean = render(WORLD, pose)
    frames = [render(WORLD, pose, "realistic", np.random.default_rng(s)) for s in range(3)]
    ceiling = np.all(clean.rgb == CEILING_RGB, axis=-1)
    z = float(WORLD.room.height - WORLD.camera.mount_height)
    for f in frames:
        d = f.depth[ceiling]
        valid = d > 0
        assert 0.003 < 1 - valid.mean() < 0.007  # invalid fraction 0.5 %
        err = d[valid] - z
        assert abs(err.mean()) < 1e-3
        assert np.std(err) == pytest.approx(0.003 * z**2, rel=0.05)  # sd grows with z squared
        mm = d[valid] / 1e-3
        assert np.abs(mm - np.round(mm)).max() < 1e-3  # quantised to 1 mm
    f = frames[0]
    red = np.all(clean.rgb == DISK_RGB[1], axis=-1)
    assert red.sum() > 100
    assert not np.any(np.all(f.rgb[red] == DISK_RGB[1], axis=-1))
    assert f.rgb[red][:, 0].mean() > 150 and f.rgb[red][:, 1].mean() < 60
    # uneven illumination: vignetting darkens the ceiling towards the top and bottom edges
    grey = f.rgb[..., 1].astype(float)
    mid = np.s_[200:280, 200:440]
    centre = grey[mid][ceiling[mid]].mean()
    edges = 0.5 * (grey[:20, 300:340].mean() + grey[-20:, 300:340].mean())
    assert ceiling[:20, 300:340].all() and ceiling[-20:, 300:340].all()
    assert edges < centre - 8
    # per-pixel noise
    patch = np.s_[180:200, 200:220]  # plain ceiling: the spread is the colour noise
    assert ceiling[patch].all()
    assert 2.0 < f.rgb[patch][..., 1].astype(float).std() < 12.0


def test_noise_is_uncorrelated_across_pixels_channels_and_frames():
    # Colour and depth noise only, so noisy - clean is the noise itself (rounded to levels / 1 mm).
    # The deviates come from a fixed table read in windows placed at random per row and frame
    # (noise.py): neighbouring pixels, rows, channels and frames must still be uncorrelated.
    # With n pixels the sampling sd of a correlation is 1 / sqrt(n) (n >= 2e5 here: 0.002).
    profile = NoiseProfile(colour_sd=4.0, depth_sd_coeff=0.01, depth_quantum=0.0)
    pose = (0.3, -0.2, 0.4)
    clean = render(WORLD, pose)
    a, b = (render(WORLD, pose, profile, np.random.default_rng(s)) for s in (21, 22))
    res = [f.rgb.astype(float) - clean.rgb for f in (a, b)]
    dz = [f.depth.astype(float) - clean.depth for f in (a, b)]
    inside = (clean.rgb > 20).all(-1) & (clean.rgb < 235).all(-1)  # no clipping at 0 or 255
    assert inside.mean() > 0.9

    def corr(x, y, mask):
        x, y = x[mask], y[mask]
        return np.corrcoef(x, y)[0, 1]

    r, g = res[0][..., 0], res[0][..., 1]
    assert np.std(r[inside]) == pytest.approx(4.0, rel=0.03)
    pairs = [
        (r[:, :-1], r[:, 1:], inside[:, :-1] & inside[:, 1:]),  # horizontal neighbours
        (r[:-1], r[1:], inside[:-1] & inside[1:]),  # vertical neighbours
        (r, g, inside),  # channels of one pixel
        (r, res[1][..., 0], inside),  # the same pixel in two frames
        (dz[0], res[0][..., 2], np.ones_like(inside)),  # depth and colour noise
        (dz[0], dz[1], np.ones_like(inside)),  # depth in two frames
        (dz[0][:-1], dz[0][1:], np.ones_like(inside[1:])),  # depth, vertical neighbours
    ]
    for x, y, mask in pairs:
        assert abs(corr(x, y, mask)) < 0.01


def test_custom_noise_profile_and_none_object():
    gen = np.random.default_rng(0)
    exact = NoiseProfile(name="exact")
    assert exact.is_exact
    assert np.array_equal(render(WORLD, (0, 0, 0), exact).rgb, render(WORLD, (0, 0, 0)).rgb)
    depth_only = NoiseProfile(depth_sd_coeff=0.01)
    f = render(WORLD, (0, 0, 0), depth_only, gen)
    assert np.array_equal(f.rgb, render(WORLD, (0, 0, 0)).rgb)
    assert not np.array_equal(f.depth, render(WORLD, (0, 0, 0)).depth)
    with pytest.raises(ValueError, match="invalid_fraction"):
        NoiseProfile(invalid_fraction=1.5)


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "pose, message",
    [((5.0, 0.0, 0.0), "outside"), ((0.0, -1.6, 0.0), "outside"), ((0.0, float("nan"), 0.0), "finite"),
     ((0.0, 0.0), "expected"), ("abc", "expected")],
)
def test_bad_poses(pose, message):
    with pytest.raises(ValueError, match=message):
        render(WORLD, pose)


def test_bad_arguments():
    with pytest.raises(ValueError, match="noise"):
        render(WORLD, (0, 0, 0), noise="gaussian")
    with pytest.raises(ValueError, match="rng"):
        render(WORLD, (0, 0, 0), noise="realistic")
    with pytest.raises(ValueError, match="rng"):
        render(WORLD, (0, 0, 0), noise="realistic", rng=3)
    with pytest.raises(ValueError, match="camera"):
        render(WORLD, (0, 0, 0), camera="camera")
    high = Camera.from_params(WORLD.camera)
    T = np.array(high.T_robot_camera)
    T[2, 3] = 4.5
    with pytest.raises(ValueError, match="ceiling"):
        render(WORLD, (0, 0, 0), camera=Camera(high.width, high.height, high.K, T))


# --------------------------------------------------------------------------- command line


def test_cli_render_writes_files(tmp_path, capsys):
    out = tmp_path / "frame"
    preview = tmp_path / "preview.png"
    code = main(["render", "--pose", "0.5,0.2,30", "--noise", "realistic", "--seed", "4",
                 "--out", str(out), "--preview", str(preview)])
    assert code == 0
    assert "rgb.png" in capsys.readouterr().out
    rgb, depth, camera = read_frame_files(out / "rgb.png", out / "depth.png", out / "camera.json")
    frame = render(WORLD, (0.5, 0.2, math.radians(30)), "realistic", np.random.default_rng(4))
    assert np.array_equal(rgb, frame.rgb)
    np.testing.assert_allclose(depth, frame.depth, atol=1e-6)
    np.testing.assert_array_equal(read_depth(out / "depth.npy"), frame.depth)
    _, T = read_camera_json(out / "camera.json")
    np.testing.assert_allclose(T, frame.T_world_camera)
    assert camera.width == 640
    pic = read_rgb(preview)
    assert pic.shape[1] > 800 and pic.shape[2] == 3


@pytest.mark.parametrize(
    "argv, message",
    [(["--pose", "9,0,0"], "outside"), (["--pose", "4,0,0"], "--pose: at (4, 0) m the camera's optical centre"),
     (["--pose", "0,0"], "--pose"), (["--pose", "0,0,0", "--noise", "bad"], "noise"),
     (["--pose", "0,0,0", "--preview", "x.jpg"], "--preview")],
)
def test_cli_render_errors(tmp_path, capsys, argv, message):
    code = main(["render", *argv, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1


def test_the_lens_renderer_is_loaded_only_when_used():
    """A default world (no distortion, no objects) renders without importing or compiling the lens kernels."""
    import subprocess
    import sys

    code = ("import sys, numpy as np; from omniloc.render import render; from omniloc.world import default_world; "
            "render(default_world(), (0.5, 0.2, 0.1), 'realistic', np.random.default_rng(0)); "
            "render(default_world(), (0.5, 0.2, 0.1), parallel=True); "
            "print('omniloc.render._lens' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False"]
