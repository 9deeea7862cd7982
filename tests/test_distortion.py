"""Lens distortion: forward model and its inverse against OpenCV, round trips, range and errors."""

import math

import numpy as np
import pytest

from omniloc.errors import InputError
from omniloc.geometry.camera import Camera, intrinsics, mount_transform
from omniloc.geometry.distortion import (
    DistortionError,
    check_coefficients,
    distort_point_kernel,
    distort,
    undistort,
    undistort_point_kernel,
)

cv2 = pytest.importorskip("cv2")

LENSES = [
    (0.1, -0.2, 0.001, 0.001, 0.0),  # the issue's lens
    (-0.3, 0.1, 0.0, 0.0, 0.0),  # barrel
    (0.25, 0.05, -0.004, 0.003, -0.02),  # pincushion with tangential terms
    (-0.12, 0.03, 0.002, -0.001, 0.01),
]


def _grid(r_max, n=25):
    g = np.linspace(-r_max, r_max, n) / math.sqrt(2)
    return np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)


@pytest.mark.parametrize("coeffs", LENSES)
def test_distort_equals_opencv_project_points(coeffs):
    xy = _grid(0.8)
    pts = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
    K = np.array([[500.0, 0, 320.0], [0, 500.0, 240.0], [0, 0, 1]])
    uv_cv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, np.array(coeffs))
    uv_cv = uv_cv.reshape(-1, 2)
    xd = distort(xy, coeffs)
    uv = xd * 500.0 + np.array([320.0, 240.0])
    np.testing.assert_allclose(uv, uv_cv, atol=1e-9)


@pytest.mark.parametrize("coeffs", LENSES)
def test_undistort_equals_opencv_undistort_points(coeffs):
    K = np.array([[500.0, 0, 320.0], [0, 500.0, 240.0], [0, 0, 1]])
    u, v = np.meshgrid(np.linspace(0, 639, 17), np.linspace(0, 479, 13))
    uv = np.stack([u, v], axis=-1).reshape(-1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    ref = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, np.array(coeffs), None, None, None, criteria).reshape(-1, 2)
    xy = undistort((uv - [320.0, 240.0]) / 500.0, coeffs)
    # OpenCV's fixed-point iteration stops on its own step size; ours matches the point to 1e-12
    np.testing.assert_allclose(xy, ref, atol=1e-7)
    np.testing.assert_allclose(distort(xy, coeffs) * 500.0 + [320.0, 240.0], uv, atol=1e-8)


@pytest.mark.parametrize("coeffs", LENSES)
def test_round_trip_distort_then_undistort(coeffs):
    xy = _grid(0.9, 41)
    back = undistort(distort(xy, coeffs), coeffs)
    np.testing.assert_allclose(back, xy, atol=1e-11)


def test_round_trip_random_lenses_where_the_map_does_not_fold():
    rng = np.random.default_rng(3)
    for _ in range(30):
        k = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01),
             rng.uniform(-0.5, 0.5))
        xy = rng.uniform(-1.0, 1.0, size=(200, 2))
        xy = xy[np.hypot(xy[:, 0], xy[:, 1]) < 1.5]
        # keep points where the map is one-to-one: Jacobian determinant > 0 along the whole ray to the point
        ok = np.ones(len(xy), bool)
        for s in np.linspace(0.02, 1.0, 50):
            ok &= _det(xy * s, k) > 0.05
        back = undistort(distort(xy[ok], k), k, strict=False)
        np.testing.assert_allclose(back, xy[ok], atol=1e-10)


def _det(xy, k, h=1e-6):
    dx = (distort(xy + [h, 0], k) - distort(xy - [h, 0], k)) / (2 * h)
    dy = (distort(xy + [0, h], k) - distort(xy - [0, h], k)) / (2 * h)
    return dx[:, 0] * dy[:, 1] - dx[:, 1] * dy[:, 0]


def test_zero_coefficients_are_the_identity():
    xy = _grid(1.2)
    np.testing.assert_array_equal(distort(xy, (0, 0, 0, 0, 0)), xy)
    np.testing.assert_array_equal(undistort(xy, (0, 0, 0, 0, 0)), xy)


def test_shapes_are_kept():
    xy = np.zeros((3, 4, 2)) + 0.1
    assert distort(xy, LENSES[0]).shape == (3, 4, 2)
    assert undistort(xy, LENSES[0]).shape == (3, 4, 2)
    assert undistort([0.1, 0.2], LENSES[0]).shape == (2,)


def test_the_issue_example_moves_a_corner_by_about_20_pixels():
    K = intrinsics(640, 480, 60.0)
    corner = np.array([[(0 - K[0, 2]) / K[0, 0], (0 - K[1, 2]) / K[1, 1]]])
    moved = (distort(corner, (0.1, 0, 0, 0, 0)) - corner) * K[0, 0]
    assert 15 < np.hypot(*moved[0]) < 30


def test_beyond_the_fold_is_an_error_or_nan():
    k = (-0.3, 0.0, 0.0, 0.0, 0.0)  # r (1 - 0.3 r^2) peaks at r = 1.054 with rd = 0.702
    with pytest.raises(DistortionError, match="did not converge"):
        undistort([[0.75, 0.0]], k)  # no undistorted point maps beyond rd = 0.702
    out = undistort([[0.75, 0.0], [0.3, 0.0]], k, strict=False)
    assert np.isnan(out[0]).all() and np.isfinite(out[1]).all()
    assert issubclass(DistortionError, InputError)


def test_nan_input_gives_nan_without_error():
    out = undistort([[math.nan, 0.0], [0.1, 0.1]], LENSES[0])
    assert np.isnan(out[0]).all() and np.isfinite(out[1]).all()


def test_kernels_are_callable_from_numba_code():
    from omniloc._jit import njit

    @njit(cache=False)
    def there_and_back(x, y, k1, k2, p1, p2, k3):
        xd, yd = distort_point_kernel(x, y, k1, k2, p1, p2, k3)
        return undistort_point_kernel(xd, yd, k1, k2, p1, p2, k3)

    x, y = there_and_back(0.4, -0.3, *LENSES[0])
    assert abs(x - 0.4) < 1e-11 and abs(y + 0.3) < 1e-11


@pytest.mark.parametrize("bad", [(0.1, 0.2), "abc", (0.1, 0.0, 0.0, 0.0, math.nan), (0, 0, 0, 0, "x"), 3.0,
                                 (0, 0, 0, 0, True)])
def test_bad_coefficients_are_rejected(bad):
    with pytest.raises(DistortionError, match="distortion"):
        check_coefficients(bad)
    with pytest.raises(InputError):
        distort([[0.1, 0.1]], bad)


def test_bad_points_are_rejected():
    with pytest.raises(InputError, match="shape"):
        distort(np.zeros((4, 3)), LENSES[0])
    with pytest.raises(TypeError):
        undistort("points", LENSES[0])


# --------------------------------------------------------------------------- the camera model


def _camera(coeffs, mount=True):
    T = mount_transform(0.1) if mount else None
    return Camera(640, 480, intrinsics(640, 480, 60.0), T, distortion=coeffs)


def test_camera_distortion_defaults_to_zeros_and_is_validated():
    cam = Camera(640, 480, intrinsics(640, 480, 60.0), mount_transform(0.1))
    assert cam.distortion == (0.0,) * 5 and not cam.distorted
    assert _camera(LENSES[0]).distorted
    with pytest.raises(InputError, match="distortion"):
        _camera((0.1, 0.2, 0.3))
    with pytest.raises(InputError, match="k3 must be finite"):
        _camera((0, 0, 0, 0, math.inf))


def test_camera_project_and_back_project_go_through_the_lens():
    cam = _camera(LENSES[0])
    pts = np.array([[0.5, -0.4, 2.0], [-1.0, 0.7, 3.5], [0.0, 0.0, 1.0]])
    uv = cam.project(pts)
    rvec = np.zeros(3)
    ref, _ = cv2.projectPoints(pts, rvec, rvec, cam.K, np.array(cam.distortion))
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)
    np.testing.assert_allclose(cam.back_project(uv, pts[:, 2]), pts, atol=1e-9)


def test_camera_without_mount():
    cam = _camera(LENSES[0], mount=False)
    assert not cam.has_mount
    with pytest.raises(InputError, match="T_robot_camera"):
        cam.T_world_camera((0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="T_robot_camera"):
        cam.with_tilt((1.0, 0.0))
    full = cam.with_mount(mount_transform(0.2))
    assert full.has_mount and full.distortion == cam.distortion
    np.testing.assert_allclose(full.T_world_camera((1.0, 2.0, 0.0))[:3, 3], [1.0, 2.0, 0.2])


def test_camera_from_world_params_carries_distortion():
    from omniloc.world.model import CameraParams

    cam = Camera.from_params(CameraParams(distortion=LENSES[0]))
    assert cam.distortion == LENSES[0]


def test_world_camera_distortion_key():
    from omniloc.world.model import WorldError, world_from_dict, world_to_dict, world_to_toml
    import tomllib

    base = {"room": {"length": 8.0, "width": 3.0, "height": 4.0}, "beacons": [{"code": "121", "x": 0.0, "y": 0.0}]}
    world = world_from_dict({**base, "camera": {"distortion": [0.1, -0.2, 0.001, 0.001, 0.0]}})
    assert world.camera.distortion == (0.1, -0.2, 0.001, 0.001, 0.0)
    assert world_to_dict(world)["camera"]["distortion"] == [0.1, -0.2, 0.001, 0.001, 0.0]
    assert world_from_dict(tomllib.loads(world_to_toml(world))).camera == world.camera
    assert world_from_dict(base).camera.distortion == (0.0,) * 5
    for bad, message in [([0.1], "expected 5 numbers"), ([0, 0, 0, 0, "a"], "expected a number"),
                         (0.1, "expected a list of numbers")]:
        with pytest.raises(WorldError, match=f"w.toml: camera.distortion: {message}"):
            world_from_dict({**base, "camera": {"distortion": bad}}, source="w.toml")
