"""estimate_pose keeps what does not change per frame (mount, levelling constants, map index) per
(world, camera, config): the kept path gives the same fix, bit for bit, as a fresh one, and the
checks of every call still run."""

import dataclasses
import math

import numpy as np
import pytest

from omniloc.errors import InputError
from omniloc.geometry.camera import Camera
from omniloc.localize import estimate as est
from omniloc.localize.estimate import LocalizerConfig, estimate_pose
from omniloc.world.model import default_world

from synthetic import synthetic_detections

WORLD = default_world()
CAM = Camera.from_params(WORLD.camera)
POSES = [(0.3, -0.2, 0.4), (1.7, 0.6, -2.5), (-2.1, 0.9, 3.0)]


class _PlainCamera:
    """A camera-like object that is no Camera: its mount may change between calls."""

    def __init__(self, camera):
        self.K = camera.K
        self.T_robot_camera = camera.T_robot_camera


def _same(a, b) -> bool:
    """Every field of two PoseFix equal, bit for bit (NaN equal to NaN)."""
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            if not np.array_equal(x, y, equal_nan=True):
                return False
        elif isinstance(x, float) and math.isnan(x):
            if not (isinstance(y, float) and math.isnan(y)):
                return False
        elif x != y:
            return False
    return True


def _fresh(*args, **kwargs):
    """estimate_pose with nothing kept from earlier calls."""
    est._SETUP_CACHE.clear()
    est._MAP_CACHE.clear()
    return estimate_pose(*args, **kwargs)


@pytest.mark.parametrize("method", ["best", "lsq", "paper"])
@pytest.mark.parametrize("pose", POSES)
def test_kept_setup_gives_the_fix_of_a_fresh_one_bit_for_bit(pose, method):
    true = CAM.with_tilt((0.7, -0.4))
    rng = np.random.default_rng(3)
    dets = synthetic_detections(WORLD, pose, CAM, true, pixel_std=0.1, range_std=0.002, normal_std=0.002, rng=rng)
    first = _fresh(dets, WORLD, CAM, method=method)
    kept = estimate_pose(dets, WORLD, CAM, method=method)  # the setup of the call before
    assert first.ok and _same(first, kept)
    # a camera that is not a Camera is never kept: the same numbers give the same fix
    assert _same(first, estimate_pose(dets, WORLD, _PlainCamera(CAM), method=method))


def test_without_normals_the_plane_through_the_points_levels_as_before():
    true = CAM.with_tilt((1.5, 0.5))
    dets = synthetic_detections(WORLD, (0.4, 0.1, 0.2), CAM, true, with_normal=False)
    fix = _fresh(dets, WORLD, CAM)
    assert fix.ok and fix.tilt_deg == pytest.approx((1.5, 0.5), abs=0.01)
    assert _same(fix, estimate_pose(dets, WORLD, CAM))
    no_depth = [dataclasses.replace(d, range_m=None, point_camera=None) for d in dets]
    blind = estimate_pose(no_depth, WORLD, CAM)  # nothing measures the tilt: the nominal mount
    assert blind.tilt_deg == (0.0, 0.0)


def test_each_camera_world_and_config_gets_its_own_setup():
    pose = (0.9, -0.4, 1.1)
    dets = synthetic_detections(WORLD, pose, CAM)
    base = estimate_pose(dets, WORLD, CAM)
    # the same detections read with a camera mounted 5 cm higher: a different ceiling distance
    T = CAM.T_robot_camera.copy()
    T[2, 3] += 0.05
    higher = CAM.with_mount(T)
    assert not _same(base, estimate_pose(dets, WORLD, higher))
    assert _same(estimate_pose(dets, WORLD, higher), _fresh(dets, WORLD, higher))
    strict = LocalizerConfig(max_tilt_deg=0.001)  # every measured normal rejected: the nominal mount
    tilted = synthetic_detections(WORLD, pose, CAM, CAM.with_tilt((1.0, 0.0)))
    assert estimate_pose(tilted, WORLD, CAM).tilt_deg[0] == pytest.approx(1.0, abs=0.01)
    assert estimate_pose(tilted, WORLD, CAM, config=strict).tilt_deg == (0.0, 0.0)
    # a mutable camera-like object is read again at every call
    plain = _PlainCamera(CAM)
    assert _same(estimate_pose(dets, WORLD, plain), base)
    plain.T_robot_camera = T
    assert _same(estimate_pose(dets, WORLD, plain), _fresh(dets, WORLD, higher))


def test_checks_still_run_at_every_call_after_a_kept_setup():
    dets = synthetic_detections(WORLD, (0.0, 0.0, 0.0), CAM)
    assert estimate_pose(dets, WORLD, CAM).ok
    T = CAM.T_robot_camera.copy()
    T[2, 3] = WORLD.room.height + 0.5
    with pytest.raises(InputError, match="not below the ceiling"):
        estimate_pose(dets, WORLD, CAM.with_mount(T))
    with pytest.raises(InputError, match="camera"):
        estimate_pose(dets, WORLD, object())
    with pytest.raises(InputError, match="method"):
        estimate_pose(dets, WORLD, CAM, method="fast")
    bad = [dataclasses.replace(dets[0], bearing=(math.nan, 0.0, 1.0))] + dets[1:]
    with pytest.raises(InputError, match=r"detections\[0\].bearing"):
        estimate_pose(bad, WORLD, CAM)
    with pytest.raises(InputError, match="range_m"):
        estimate_pose([dataclasses.replace(dets[0], range_m=-1.0)] + dets[1:], WORLD, CAM)
    with pytest.raises(InputError, match="prior"):
        estimate_pose(dets, WORLD, CAM, prior=(0.0, math.inf, 0.0))
    assert estimate_pose(dets, WORLD, CAM).ok
