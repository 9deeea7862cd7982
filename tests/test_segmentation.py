"""Colour segmentation: real-camera colours, neutral surfaces, mixed edge pixels, thresholds."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from naive_vision import classify_hsv
from numba import njit
from omniloc.vision import SegmentationParams, colour_masks, segment
from omniloc.vision import _colour as kernels


def classes_of(pixels, **kw):
    return segment(np.array([pixels], np.uint8), **kw)[0].tolist()


def test_real_camera_colours_are_classified():
    red = [(255, 0, 0), (150, 0, 0), (200, 60, 50), (70, 12, 10), (255, 120, 110)]
    green = [(0, 255, 0), (40, 180, 60), (20, 90, 30), (140, 250, 150)]
    blue = [(0, 0, 255), (30, 40, 180), (15, 20, 90), (110, 130, 255)]
    assert classes_of(red) == [1] * len(red)
    assert classes_of(green) == [2] * len(green)
    assert classes_of(blue) == [3] * len(blue)


def test_neutral_dark_and_secondary_colours_are_none():
    pixels = [
        (220, 220, 220), (255, 255, 255), (0, 0, 0), (150, 150, 150), (230, 215, 225),  # neutral, noisy
        (20, 5, 5), (30, 10, 40),  # too dark to tell
        (255, 255, 0), (0, 255, 255), (255, 0, 255),  # yellow, cyan, magenta
        (128, 128, 0), (200, 150, 0),  # the mixed pixel between a red and a green ring
        (250, 210, 205),  # pale tint
    ]
    assert classes_of(pixels) == [0] * len(pixels)


def test_illumination_does_not_change_the_class():
    base = np.array([200, 50, 40], float)
    for gain in (0.35, 0.6, 1.0, 1.2):
        px = tuple(int(v) for v in np.clip(base * gain + 6, 0, 255))
        assert classes_of([px]) == [1], px


pixels = st.tuples(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255))


@given(st.lists(pixels, min_size=1, max_size=64))
def test_matches_hsv_reference(pix):
    got = classes_of(pix)
    for (r, g, b), c in zip(pix, got):
        want, hue_off, sat = classify_hsv(r, g, b)
        if abs(hue_off - 40.0) < 1e-6 or abs(sat - 0.3) < 1e-3:
            continue  # on a threshold: fixed-point and float may round differently
        assert c == want, (r, g, b, hue_off, sat)


@given(st.lists(pixels, min_size=1, max_size=32), st.integers(1, 255), st.floats(0, 1), st.floats(1, 59))
def test_tunable_thresholds_match_reference(pix, chroma, sat_min, hue_tol):
    got = classes_of(pix, min_chroma=chroma, min_saturation=sat_min, hue_tolerance_deg=hue_tol)
    for (r, g, b), c in zip(pix, got):
        want, hue_off, sat = classify_hsv(r, g, b, chroma, sat_min, hue_tol)
        if abs(hue_off - hue_tol) < 0.01 or abs(sat - sat_min) < 2e-3:
            continue
        assert c == want


def test_colour_masks_agree_with_segment_and_input_is_untouched():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    before = img.copy()
    labels = segment(img)
    masks = colour_masks(img)
    assert masks.shape == (3, 20, 30)
    for c in (1, 2, 3):
        assert np.array_equal(masks[c - 1], labels == c)
    assert not (masks.sum(axis=0) > 1).any()
    assert np.array_equal(img, before)
    # a non-contiguous view gives the same as its copy
    view = img[::2, ::3]
    assert np.array_equal(segment(view), segment(view.copy()))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"min_chroma": 0}, "min_chroma"),
        ({"min_chroma": 300}, "min_chroma"),
        ({"min_chroma": 2.5}, "min_chroma"),
        ({"min_saturation": 1.5}, "min_saturation"),
        ({"min_saturation": float("nan")}, "min_saturation"),
        ({"hue_tolerance_deg": 60}, "hue_tolerance_deg"),
        ({"hue_tolerance_deg": 0}, "hue_tolerance_deg"),
    ],
)
def test_bad_thresholds_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SegmentationParams(**kwargs)


@pytest.mark.parametrize(
    "img, match",
    [
        (np.zeros((4, 4), np.uint8), "rgb"),
        (np.zeros((4, 4, 4), np.uint8), "rgb"),
        (np.zeros((4, 4, 3), np.float32), "uint8"),
        (np.zeros((0, 4, 3), np.uint8), "empty"),
    ],
)
def test_bad_images_are_rejected(img, match):
    with pytest.raises(ValueError, match=match):
        segment(img)


@njit(cache=False)
def _scalar_classes(rgb, rule, out):
    """Every pixel through the single-pixel classifier of the detector's tile search."""
    for y in range(rgb.shape[0]):
        for x in range(rgb.shape[1]):
            out[y, x] = kernels._classify_pixel(rgb[y, x, 0], rgb[y, x, 1], rgb[y, x, 2], rule)


def _fixed_point_classes(rgb, min_chroma, sat_q, hue_q):
    """The integer rule of the kernels (``_colour._classify``), written with numpy."""
    r, g, b = (rgb[..., i].astype(np.int32) for i in range(3))
    mx = np.maximum(r, np.maximum(g, b))
    c = mx - np.minimum(r, np.minimum(g, b))
    is_r, is_g = r == mx, g == mx
    off = np.where(is_r, np.abs(g - b), np.where(is_g, np.abs(r - b), np.abs(r - g)))
    k = np.where(is_r, 1, np.where(is_g, 2, 3))
    ok = (c >= min_chroma) & (c * 1024 >= sat_q * mx) & (off * (60 * 1024) <= hue_q * c)
    return np.where(ok, k, 0).astype(np.uint8)


@pytest.mark.parametrize("params", [SegmentationParams(), SegmentationParams(1, 1.0, 59.99),
                                    SegmentationParams(255, 0.0, 0.01), SegmentationParams(17, 0.61, 12.3)])
def test_every_24_bit_colour_gets_the_integer_rule(params):
    # the row loops classify in float32 without branches (so they vectorise), single
    # pixels with integer branches: both must be the same rule on every colour
    cube = np.stack(np.meshgrid(np.arange(256), np.arange(256), np.arange(256), indexing="ij"), -1)
    cube = cube.reshape(4096, 4096, 3).astype(np.uint8)
    want = _fixed_point_classes(cube, *params.kernel_args())
    assert np.array_equal(segment(cube, params), want)
    scalar = np.empty_like(want)
    _scalar_classes(cube, params.rule(), scalar)
    assert np.array_equal(scalar, want)
