"""Rendering through lens distortion: against a plain numpy reference, geometry of depth, and the pinhole path."""

from __future__ import annotations

import numpy as np
import pytest

from omniloc.errors import InputError
from omniloc.geometry.distortion import distort
from omniloc.render import Camera, render
from omniloc.world.model import Beacon, CameraParams, World, default_world

from reference_render import reference_render, reference_render_np

WORLD = default_world()
ISSUE_LENS = (0.1, -0.2, 0.001, 0.001, 0.0)
PINCUSHION = (0.3, 0.05, -0.004, 0.003, 0.0)
BARREL = (-0.25, 0.05, 0.002, -0.001, 0.0)


def lens_world(beacons, width=80, height=60, hfov=40.0, lens=ISSUE_LENS):
    return World(room=WORLD.room, beacons=tuple(beacons),
                 camera=CameraParams(width, height, hfov, 0.10, distortion=lens))


def test_numpy_reference_equals_loop_reference():
    """The array reference is the loop reference (pinhole and distorted) before it is trusted on bigger images."""
    world = lens_world([Beacon("213", 0.0, 0.0), Beacon("321", 0.9, 0.5)], width=20, height=15, lens=PINCUSHION)
    for lens in ((0.0,) * 5, PINCUSHION):
        camera = Camera.from_params(world.camera).with_distortion(lens).with_tilt((1.0, -2.0))
        a = reference_render(world, (0.05, 0.0, 0.3), camera, samples=4)
        b = reference_render_np(world, (0.05, 0.0, 0.3), camera, samples=4)
        np.testing.assert_allclose(a[0], b[0], atol=1e-9)
        np.testing.assert_allclose(a[1], b[1], rtol=1e-12)
        np.testing.assert_array_equal(a[2], b[2])


@pytest.mark.parametrize(
    "lens, pose, tilt, hfov, wall",
    [
        (ISSUE_LENS, (-0.05, 0.02, 0.3), (0.0, 0.0), 40.0, False),
        (PINCUSHION, (0.03, -0.04, -1.1), (2.0, -3.0), 40.0, False),
        (BARREL, (0.2, 0.1, 0.7), (-1.0, 1.5), 40.0, False),
        (BARREL, (3.75, 1.2, 0.4), (0.0, 25.0), 80.0, True),  # towards a corner: walls and ceiling
    ],
)
def test_lens_render_matches_numpy_reference(lens, pose, tilt, hfov, wall):
    beacons = [Beacon("213", 0.0, 0.0), Beacon("321", 1.25, 0.95), Beacon("12", -1.2, -0.8, (0.2, 0.1)), Beacon("3121", 3.5, 1.1, (0.2, 0.15, 0.1, 0.05))]
    world = lens_world(beacons, hfov=hfov, lens=lens)
    camera = Camera.from_params(world.camera).with_tilt(tilt)
    assert camera.distortion == lens
    frame = render(world, pose, camera=camera)
    ref_rgb, ref_depth, ref_face = reference_render_np(world, pose, camera, samples=12)
    np.testing.assert_allclose(frame.depth, ref_depth, rtol=2e-6, atol=2e-6)
    diff = np.abs(frame.rgb.astype(float) - ref_rgb)
    solid = np.all(ref_rgb == np.round(ref_rgb), axis=-1) & np.all(diff < 1, axis=-1)
    edge = ~solid
    # 144 samples per pixel resolve coverage to about 1/12 of a pixel
    assert diff.max() <= 30
    assert diff[edge].mean() <= 4
    if wall:
        assert len(np.unique(ref_face)) >= 3
    else:
        assert edge.sum() > 50 and solid.sum() > 1000


def test_distortion_moves_beacons_where_the_lens_says():
    """A beacon's colour centroid moves from its pinhole projection to the distorted projection."""
    beacon = Beacon("131", 0.75, 1.05)
    world = lens_world([beacon], width=160, height=120, hfov=40.0, lens=PINCUSHION)
    camera = Camera.from_params(world.camera)
    pose = (0.0, 0.0, 0.0)
    T = camera.T_world_camera(pose)
    p_cam = T[:3, :3].T @ (np.array([beacon.x, beacon.y, WORLD.room.height]) - T[:3, 3])
    expected = camera.project(p_cam)
    pinhole = camera.with_distortion((0.0,) * 5).project(p_cam)
    assert np.hypot(*(expected - pinhole)) > 2  # the lens really moves it
    rgb = render(world, pose, camera=camera).rgb.astype(float)
    blue = np.clip(rgb[..., 2] - rgb[..., 0], 0, None)  # the inner blue disk against red and grey
    v, u = np.mgrid[0 : rgb.shape[0], 0 : rgb.shape[1]]
    centroid = np.array([(u * blue).sum(), (v * blue).sum()]) / blue.sum()
    # the small disk's image is not a disk through the lens: its centroid sits within a fraction of a pixel
    assert np.hypot(*(centroid - expected)) < 0.3


def test_depth_stays_planar_through_the_lens():
    """Back-projecting each pixel's planar depth through the lens lands every pixel on a face of the room."""
    world = lens_world([Beacon("213", 0.0, 0.0)], width=64, height=48, hfov=60.0, lens=BARREL)
    camera = Camera.from_params(world.camera).with_tilt((2.0, -1.0))
    frame = render(world, (0.1, 0.0, 0.4), camera=camera)
    v, u = np.mgrid[0:48, 0:64]
    pc = camera.back_project(np.stack([u, v], -1), frame.depth)
    pw = pc @ frame.T_world_camera[:3, :3].T + frame.T_world_camera[:3, 3]
    room = WORLD.room
    half = np.array([room.length / 2, room.width / 2])
    gap = np.minimum.reduce([np.abs(np.abs(pw[..., 0]) - half[0]), np.abs(np.abs(pw[..., 1]) - half[1]),
                             np.abs(pw[..., 2] - room.height), np.abs(pw[..., 2])])
    assert gap.max() < 1e-4
    assert np.all(np.abs(pw[..., :2]) <= half + 1e-4)
    assert 0.2 < (np.abs(pw[..., 2] - room.height) < 1e-4).mean() < 0.95  # the ceiling and walls both in view


def test_zero_distortion_takes_the_pinhole_path_bit_for_bit():
    world = lens_world([Beacon("213", 0.0, 0.0)], lens=(0.0,) * 5)
    a = render(world, (0.0, 0.1, 0.2))
    # an almost-zero lens goes through the per-pixel path and gives the same picture within rounding
    cam = Camera.from_params(world.camera).with_distortion((1e-12, 0.0, 0.0, 0.0, 0.0))
    b = render(world, (0.0, 0.1, 0.2), camera=cam)
    assert np.abs(a.rgb.astype(int) - b.rgb.astype(int)).max() <= 1
    np.testing.assert_allclose(a.depth, b.depth, rtol=1e-6)


def test_lens_noise_threads_and_seed():
    world = lens_world([Beacon("213", 0.0, 0.0)], width=96, height=72)
    f1 = render(world, (0.0, 0.0, 0.1), noise="realistic", rng=np.random.default_rng(5), parallel=False)
    f2 = render(world, (0.0, 0.0, 0.1), noise="realistic", rng=np.random.default_rng(5), parallel=True)
    np.testing.assert_array_equal(f1.rgb, f2.rgb)
    np.testing.assert_array_equal(f1.depth, f2.depth)
    f3 = render(world, (0.0, 0.0, 0.1), noise="realistic", rng=np.random.default_rng(6))
    assert np.any(f1.rgb != f3.rgb)
    # the camera model is the pinhole renderer's: a lens of 1e-12 gives its noisy frame within rounding
    pin = Camera.from_params(world.camera).with_distortion((0.0,) * 5)
    tiny = pin.with_distortion((1e-12, 0.0, 0.0, 0.0, 0.0))
    a = render(world, (0.0, 0.0, 0.1), noise="realistic", rng=np.random.default_rng(5), camera=pin)
    b = render(world, (0.0, 0.0, 0.1), noise="realistic", rng=np.random.default_rng(5), camera=tiny)
    assert np.abs(a.rgb.astype(int) - b.rgb.astype(int)).max() <= 2
    assert np.abs(a.rgb.astype(int) - b.rgb.astype(int)).mean() < 0.01
    assert np.mean(a.depth == b.depth) > 0.99


def test_lens_that_folds_inside_the_image_is_refused():
    world = lens_world([Beacon("213", 0.0, 0.0)], hfov=100.0, lens=(-0.5, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="folds over inside the image"):
        render(world, (0.0, 0.0, 0.0))


def test_camera_without_mount_is_refused():
    cam = Camera.from_params(WORLD.camera).with_mount(None)
    with pytest.raises(InputError, match="T_robot_camera"):
        render(WORLD, (0.0, 0.0, 0.0), camera=cam)


def test_forward_model_agrees_with_the_geometry_module():
    """The renderer's lens is the camera model's: a pixel centre's ray re-projects onto the pixel."""
    from omniloc.render._lens import lens_rays

    cam = Camera.from_params(CameraParams(32, 24, 60.0, distortion=BARREL))
    K = cam.K
    rays = lens_rays(K[0, 0], K[1, 1], K[0, 2], K[1, 2], 32, 24, cam.distortion)
    xd = distort(rays.centres, cam.distortion)
    v, u = np.mgrid[0:24, 0:32]
    np.testing.assert_allclose(xd[..., 0] * K[0, 0] + K[0, 2], u, atol=1e-8)
    np.testing.assert_allclose(xd[..., 1] * K[1, 1] + K[1, 2], v, atol=1e-8)
