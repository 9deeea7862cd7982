"""``omniloc.vision.refine_centres``: the sub-pixel centres ``detect`` reports, from blob centroids."""

import numpy as np
import pytest

from naive_vision import paint_beacon
from omniloc.geometry.camera import intrinsics
from omniloc.vision import detect, refine_centres

K = intrinsics(320, 240, 60.0)
TRUE = [((100.3, 90.6), (28.0, 18.0, 8.5), "123"), ((220.7, 150.2), (26.0, 17.0, 8.0), "312")]


def _image():
    rgb = np.full((240, 320, 3), 220, np.uint8)
    for centre, radii, code in TRUE:
        paint_beacon(rgb, centre, radii, code)
    return rgb


def test_refined_centres_are_detects_and_closer_to_the_truth_than_the_centroids():
    rgb = _image()
    beacons = detect(rgb, None, K, refine_centre=False)  # the blob centroids
    assert [b.code for b in beacons] == ["123", "312"]
    centroids = np.array([(b.u, b.v) for b in beacons])
    uv = refine_centres(rgb, centroids, [b.radii_px[:2] for b in beacons])
    truth = np.array([c for c, _, _ in TRUE])
    assert uv.shape == (2, 2) and uv.dtype == np.float64
    assert np.abs(uv - truth).max() < 0.05
    assert np.abs(uv - truth).max() < np.abs(centroids - truth).max()
    found = detect(rgb, None, K)
    assert uv.tolist() == [[d.u, d.v] for d in found]  # the same kernel on the same inputs
    # a writable or read-only image, lists or arrays: the same numbers
    again = refine_centres(np.asfortranarray(rgb), centroids.tolist(), np.array([b.radii_px[:2] for b in beacons]))
    assert again.tolist() == uv.tolist()


def test_a_beacon_without_an_estimate_keeps_its_centroid_and_none_gives_an_empty_array():
    rgb = np.full((60, 60, 3), 220, np.uint8)  # no ring anywhere: the edge is not brighter in chroma
    assert refine_centres(rgb, [(30.0, 30.0)], [(10.0, 6.0)]).tolist() == [[30.0, 30.0]]
    assert refine_centres(rgb, [(30.0, 30.0)], [(10.0, 9.0)]).tolist() == [[30.0, 30.0]]  # ring too thin
    assert refine_centres(rgb, [], []).shape == (0, 2)


@pytest.mark.parametrize("centres, radii, match", [
    ([(1.0, 2.0, 3.0)], [(5.0, 3.0)], "centres: expected an \\(N, 2\\) array"),
    ([(1.0, np.nan)], [(5.0, 3.0)], "centres: expected finite"),
    ([(1.0, 2.0)], [(5.0, 3.0), (4.0, 2.0)], "radii: expected one row per centre \\(1\\), got 2"),
    ([(1.0, 2.0)], [(5.0, 0.0)], "radii: expected radii > 0"),
    ("ab", [(5.0, 3.0)], "centres: expected rows \\(u, v\\) \\[pixels\\] of numbers"),
])
def test_bad_centres_or_radii_are_named(centres, radii, match):
    with pytest.raises(ValueError, match=match):
        refine_centres(_image(), centres, radii)


def test_a_bad_image_is_named():
    with pytest.raises(ValueError, match="rgb: expected dtype uint8"):
        refine_centres(np.zeros((10, 10, 3)), [(5.0, 5.0)], [(3.0, 2.0)])
