"""estimate_pose on one frame's detections, each method beside the paper's closed form."""

import pytest


@pytest.fixture(scope="module")
def detected(frames):
    from omniloc.geometry.camera import Camera
    from omniloc.vision import detect
    from omniloc.world.model import default_world

    world = default_world()
    camera = Camera.from_params(world.camera)
    return world, camera, [detect(f.rgb, f.depth, f.camera.K) for f in frames]


@pytest.mark.benchmark(group="estimate_pose")
@pytest.mark.parametrize("method", ["paper", "lsq", "pose", "best"])
def test_estimate_pose(run, detected, method):
    from omniloc.localize.estimate import estimate_pose

    world, camera, detections = detected
    run(lambda d: estimate_pose(d, world, camera, method=method), detections)


@pytest.mark.benchmark(group="estimate_pose")
def test_estimate_pose_reference_trilaterate(run, detected):
    """The paper's closed form on three beacons' positions and ranges: the least any method does."""
    import numpy as np

    from omniloc.localize.trilateration import trilaterate

    world, _, detections = detected
    items = []
    for dets in detections:
        dets = [d for d in dets if d.range_m is not None][:3]
        b = [world.beacon(d.code) for d in dets]
        items.append((np.array([[x.x, x.y] for x in b]), np.array([d.range_m for d in dets])))
    run(lambda item: trilaterate(*item), items)
