"""find_blobs against a plain breadth-first reference and OpenCV's SAUF, the sparse
tile labelling of the detector against find_blobs on full masks, and the compiled
concentric grouping against the plain Python rules."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from naive_vision import PRIMARIES, group_beacons_reference, label_bfs, label_image_bfs
from omniloc.render import render
from omniloc.vision import GroupingParams, find_blobs, group_beacons, segment
from omniloc.vision import _labels as k
from omniloc.vision.segmentation import SegmentationParams
from omniloc.world.model import default_world


def assert_matches_reference(mask):
    blobs = find_blobs(mask)
    ref = label_bfs(mask)
    assert len(blobs) == len(ref)
    assert blobs.area.tolist() == [r["area"] for r in ref]
    assert blobs.bbox.tolist() == [list(map(int, r["bbox"])) for r in ref]
    np.testing.assert_array_equal(blobs.centroid, np.array([r["centroid"] for r in ref]).reshape(-1, 2))


masks = st.tuples(st.integers(1, 37), st.integers(1, 45), st.floats(0.0, 1.0)).flatmap(
    lambda t: arrays(np.float64, (t[0], t[1]), elements=st.floats(0, 1)).map(lambda a: a < t[2])
)


@given(masks)
def test_find_blobs_matches_bfs(mask):
    assert_matches_reference(mask)


@settings(max_examples=30)
@given(st.integers(0, 2**32 - 1), st.integers(1, 3), st.integers(1, 90), st.integers(1, 90))
def test_find_blobs_matches_bfs_on_sparse_structured_masks(seed, n_rects, h, w):
    rng = np.random.default_rng(seed)
    mask = np.zeros((h, w), bool)
    for _ in range(n_rects):
        y0, x0 = rng.integers(0, h), rng.integers(0, w)
        mask[y0:y0 + rng.integers(1, 12), x0:x0 + rng.integers(1, 12)] = True
    mask ^= rng.random((h, w)) < 0.01
    assert_matches_reference(mask)


@given(masks)
def test_find_blobs_matches_opencv_sauf(mask):
    cv2 = pytest.importorskip("cv2")
    n, _, stats, centroids = cv2.connectedComponentsWithStatsWithAlgorithm(
        mask.astype(np.uint8), 8, cv2.CV_32S, cv2.CCL_SAUF)
    blobs = find_blobs(mask)
    assert len(blobs) == n - 1
    np.testing.assert_array_equal(blobs.area, stats[1:, cv2.CC_STAT_AREA])
    np.testing.assert_array_equal(blobs.bbox, stats[1:, :4])
    np.testing.assert_array_equal(blobs.centroid, centroids[1:])


def test_find_blobs_simple_cases():
    empty = find_blobs(np.zeros((5, 7), bool))
    assert len(empty) == 0 and empty.centroid.shape == (0, 2) and empty.bbox.shape == (0, 4)
    full = find_blobs(np.ones((3, 9), bool))
    assert full.area.tolist() == [27] and full.bbox.tolist() == [[0, 0, 9, 3]]
    np.testing.assert_allclose(full.centroid, [[4.0, 1.0]])
    # diagonal neighbours join (8-connectivity); order is by first pixel in raster order
    m = np.zeros((4, 4), bool)
    m[0, 3] = m[1, 2] = m[2, 1] = True
    m[3, 3] = True
    b = find_blobs(m)
    assert b.area.tolist() == [3, 1]
    assert b.bbox.tolist() == [[1, 0, 3, 3], [3, 3, 1, 1]]


def test_find_blobs_accepts_views_and_integers_without_modifying():
    rng = np.random.default_rng(3)
    base = rng.random((30, 50)) < 0.3
    view = base[3:27:2, 5:45:3]  # not contiguous
    before = view.copy()
    assert_matches_reference(view)
    assert np.array_equal(view, before)
    ints = view.astype(np.int16) * 7
    a, b = find_blobs(ints), find_blobs(view)
    assert a.area.tolist() == b.area.tolist() and a.bbox.tolist() == b.bbox.tolist()


@pytest.mark.parametrize("bad", [np.zeros((3, 3, 3), bool), np.zeros(5, bool), np.zeros((4, 4), float)])
def test_find_blobs_rejects_bad_masks(bad):
    with pytest.raises(ValueError, match="mask"):
        find_blobs(bad)


# ---------------------------------------------------------------- sparse tile labelling of the detector


def class_image(classes):
    """An RGB image whose pixels are the pure primaries of ``classes`` (0: light grey)."""
    rgb = np.full(classes.shape + (3,), 200, np.uint8)
    for c, colour in PRIMARIES.items():
        rgb[classes == c] = colour
    return rgb


def full_blob_rows(classes):
    """Statistics rows of every blob of every class, by find_blobs on the full masks."""
    rows = set()
    for c in (1, 2, 3):
        b = find_blobs(classes == c)
        for area, (x, y, w, h), cen in zip(b.area, b.bbox, b.centroid):
            rows.add((int(area), int(x), int(y), int(x + w - 1), int(y + h - 1), c, round(cen[0], 9), round(cen[1], 9)))
    return rows


def sparse_blob_rows(rgb, step, tile):
    rgb = rgb.view()
    rgb.setflags(write=False)  # read-only, as detect passes frames: the kernel's one compiled signature
    stats, _ = k._detect_blobs(rgb, SegmentationParams().rule(), step, tile)
    rows = set()
    for area, sx, sy, x0, y0, x1, y1, c in stats.tolist():
        rows.add((area, x0, y0, x1, y1, c, round(sx / area, 9), round(sy / area, 9)))
    return rows, stats


class_images = st.tuples(st.integers(1, 70), st.integers(1, 70), st.integers(0, 2**32 - 1), st.floats(0, 0.6))


def random_classes(h, w, seed, density):
    rng = np.random.default_rng(seed)
    classes = np.where(rng.random((h, w)) < density, rng.integers(1, 4, (h, w)), 0).astype(np.uint8)
    for _ in range(rng.integers(0, 4)):  # some larger blobs too
        y0, x0 = rng.integers(0, h), rng.integers(0, w)
        classes[y0:y0 + rng.integers(1, 25), x0:x0 + rng.integers(1, 25)] = rng.integers(1, 4)
    return classes


@given(class_images, st.sampled_from([(1, 1), (1, 4), (1, 16), (1, 5)]))
def test_sparse_labelling_with_step_one_finds_every_blob(params, step_tile):
    h, w, seed, density = params
    classes = random_classes(h, w, seed, density)
    rgb = class_image(classes)
    assert np.array_equal(segment(rgb), classes)
    rows, stats = sparse_blob_rows(rgb, 1, step_tile[1])
    assert rows == full_blob_rows(classes)
    assert len(rows) == len(stats)


@given(class_images, st.sampled_from([(3, 8), (4, 16), (5, 16), (8, 8)]))
def test_sparse_labelling_finds_exactly_the_blobs_that_hold_a_grid_pixel(params, step_tile):
    h, w, seed, density = params
    step, tile = step_tile
    classes = random_classes(h, w, seed, density)
    rgb = class_image(classes)
    rows, _ = sparse_blob_rows(rgb, step, tile)
    assert rows <= full_blob_rows(classes)  # every blob reported is complete and exact
    grid = np.zeros(classes.shape, bool)
    grid[step // 2::step, step // 2::step] = True
    for c in (1, 2, 3):
        labels, blobs = label_image_bfs(classes == c)
        for i, b in enumerate(blobs, start=1):
            if (grid & (labels == i)).any():
                x, y, bw, bh = map(int, b["bbox"])
                assert (b["area"], x, y, x + bw - 1, y + bh - 1, c) in {r[:6] for r in rows}


# --------------------------------------------------------------------------- grouping


def _blob_row(rng, cx, cy, rx, ry, cls):
    """A statistics row of a blob with centroid near (cx, cy) and half extents (rx, ry)."""
    area = max(1, int(math.pi * rx * ry * rng.uniform(0.6, 1.2)))
    x0, x1 = int(cx - rx), int(cx + rx)
    y0, y1 = int(cy - ry), int(cy + ry)
    return [area, round(area * cx), round(area * cy), x0, y0, x1, y1, cls]


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 12), st.sampled_from([3, (2, 3), (3, 4)]))
def test_group_beacons_matches_the_plain_python_rules(seed, n_beacons, rings):
    # concentric blob sets, some perturbed until a rule rejects them, plus stray blobs,
    # in raster order: the compiled grouping gives what the plain rules give
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n_beacons):
        cx, cy = rng.uniform(0, 200, 2)
        r = rng.uniform(3, 40)
        n = int(rng.integers(2, 5))
        for k in range(n):
            rr = r * rng.uniform(0.35, 1.0) ** k
            rows.append(_blob_row(rng, cx + rng.normal(0, 0.5), cy + rng.normal(0, 0.5), rr,
                                  rr * rng.uniform(0.8, 1.25), int(rng.integers(1, 4))))
    for _ in range(int(rng.integers(0, 20))):
        rows.append(_blob_row(rng, *rng.uniform(0, 200, 2), *rng.uniform(0.5, 15, 2), int(rng.integers(1, 4))))
    rows.sort(key=lambda r: (r[4], r[3]))
    stats = np.array(rows, dtype=np.int64).reshape(-1, 8)
    params = GroupingParams(rings=rings, min_blob_pixels=int(rng.integers(1, 15)))
    for shape in ((200, 200), (120, 260)):
        assert group_beacons(stats, shape, params) == group_beacons_reference(stats, shape, params)


def test_group_beacons_on_rendered_frames_matches_the_plain_python_rules():
    world = default_world()
    rng = np.random.default_rng(3)
    found = 0
    for _ in range(12):
        pose = (rng.uniform(-3.5, 3.5), rng.uniform(-1.2, 1.2), rng.uniform(-np.pi, np.pi))
        frame = render(world, pose, noise="realistic", rng=rng)
        stats, _ = k._detect_blobs(frame.rgb, SegmentationParams().rule(), 4, 16)
        got = group_beacons(stats, frame.rgb.shape, GroupingParams())
        assert got == group_beacons_reference(stats, frame.rgb.shape, GroupingParams())
        found += len(got)
    assert found >= 24


def _target_stats():
    """find_blobs' rows of a three-disk target (red, green, red) at (100, 100) in a 200 x 200 image."""
    yy, xx = np.mgrid[0:200, 0:200]
    d = np.hypot(xx - 100, yy - 100)
    rows = []
    for r_out, r_in, cls in ((20, 13, 1), (13, 6, 2), (6, -1, 1)):
        ys, xs = np.nonzero((d <= r_out) & (d > r_in))
        rows.append([xs.size, xs.sum(), ys.sum(), xs.min(), ys.min(), xs.max(), ys.max(), cls])
    return np.array(rows, np.int64)


@pytest.mark.parametrize("change, match", [
    (lambda s: s[:, :7], r"\(N, 8\) array .* shape \(3, 7\)"),
    (lambda s: s[0], r"shape \(8,\)"),
    (lambda s: np.where(np.arange(8) == 7, 7, s), "row 0 .* class 1-3"),
    (lambda s: s + np.array([0, 0, 0, 50, 0, 0, 0, 0]), "row 0 .* x_min <= x_max"),
    (lambda s: s.astype(float), "expected integers"),
])
def test_group_beacons_refuses_rows_that_are_not_blobs_of_the_image(change, match):
    from omniloc.errors import InputError, InputTypeError

    stats = _target_stats()
    assert [b.code for b in group_beacons(stats, (200, 200))] == ["121"]
    with pytest.raises((InputError, InputTypeError), match=match):
        group_beacons(change(stats), (200, 200))


def test_grouping_tolerances_take_numpy_scalars():
    params = GroupingParams(centre_tolerance=np.float32(0.25), centre_tolerance_px=np.int64(2))
    assert (params.centre_tolerance, params.centre_tolerance_px) == (float(np.float32(0.25)), 2.0)
    with pytest.raises(ValueError, match="centre_tolerance"):
        GroupingParams(centre_tolerance=-0.1)
