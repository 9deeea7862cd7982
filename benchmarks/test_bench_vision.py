"""The detector's stages, each beside its OpenCV or numpy counterpart on the same frames."""

import numpy as np
import pytest

import common


@pytest.mark.benchmark(group="segmentation")
def test_segment(run, frames):
    from omniloc.vision import segment

    run(lambda f: segment(f.rgb), frames)


@pytest.mark.benchmark(group="segmentation")
def test_segment_reference_opencv_in_range(run, frames, cv2):
    run(common.opencv_in_range(cv2), frames)


@pytest.mark.benchmark(group="find_blobs")
def test_find_blobs(run, frames):
    from omniloc.vision import find_blobs

    run(find_blobs, [common.coloured_mask(f) != 0 for f in frames])


@pytest.mark.benchmark(group="find_blobs")
@pytest.mark.parametrize("threads", [1, 2])
def test_find_blobs_reference_opencv_connected_components(run, frames, cv2, threads):
    before = cv2.getNumThreads()
    cv2.setNumThreads(threads)
    try:
        run(lambda m: cv2.connectedComponentsWithStats(m, connectivity=8), [common.coloured_mask(f) for f in frames])
    finally:
        cv2.setNumThreads(before)


@pytest.mark.benchmark(group="grouping and decoding")
def test_group_beacons(run, frames):
    from omniloc.vision import group_beacons

    items = [(common.blob_stats(f), f.rgb.shape) for f in frames]
    run(lambda item: group_beacons(*item), items)


@pytest.mark.benchmark(group="measurement")
def test_fit_ceiling_plane(run, frames):
    from omniloc.vision import fit_ceiling_plane

    run(lambda f: fit_ceiling_plane(f.depth, f.camera.K), frames)


@pytest.mark.benchmark(group="measurement")
def test_fit_ceiling_plane_reference_numpy_lstsq(run, frames):
    run(common.numpy_plane_fit, frames)


@pytest.mark.benchmark(group="detect")
@pytest.mark.parametrize("parallel", [None, True], ids=["default-calling-thread", "helper-thread"])
def test_detect(run, frames, parallel):
    from omniloc.vision import detect

    run(lambda f: detect(f.rgb, f.depth, f.camera.K, parallel=parallel), frames)


@pytest.mark.benchmark(group="detect")
def test_detect_no_depth(run, frames):
    from omniloc.vision import detect

    run(lambda f: detect(f.rgb, None, f.camera.K), frames)


@pytest.mark.benchmark(group="detect")
def test_detect_reference_opencv_pipeline(run, frames, cv2):
    run(common.opencv_pipeline(cv2), frames)


@pytest.mark.benchmark(group="detect")
def test_detect_reference_scipy_pipeline(run, frames):
    run(common.scipy_pipeline, frames, rounds=10)


def test_the_frames_hold_beacons(frames):
    from omniloc.vision import detect

    assert np.mean([len(detect(f.rgb, f.depth, f.camera.K)) for f in frames]) >= 3
