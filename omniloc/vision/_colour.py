"""Pixel colour classes and the white balance they are taken under (private; see ``segmentation``).

A :class:`ColourRule` holds the classifier's thresholds and the per-channel
gains that bring the frame's illuminant to neutral: each channel is multiplied
by its gain before the tests, so a camera's white-balance cast or exposure does
not move colours across the thresholds. With gains of 1 the rule is the plain
fixed-point rule on the raw bytes (``segmentation``'s docstring).

The gains come from the ceiling (:func:`_ceiling_gains`): the most common
surface in an upward view, and neutral grey, as are the walls, so every pixel
of them has the illuminant's chromaticity whatever its brightness (vignetting,
shade). The medians of r / g and b / g over a sparse grid of pixels are that
chromaticity (pixels too dark, or with a saturated channel, left out unless
nearly every pixel has one); the
gains divide it out and scale the median brightest balanced channel to
:data:`REFERENCE_LEVEL`, so exposure does not move colours across the chroma
threshold either. A frame whose chromaticity is far from any cast a camera
leaves on grey, or with too few usable pixels, keeps gains of 1.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import njit
from ..geometry.numeric import median_inplace
from ..errors import InputError

#: Fixed-point scale of the saturation and hue thresholds.
FIXED_ONE = 1024

#: The level [8-bit] the ceiling's channels are balanced to (a lit ceiling's usual level).
REFERENCE_LEVEL = 220.0
#: Grid spacing [pixels] of the pixels that estimate the ceiling's colour.
BALANCE_STEP = 16
#: Grid pixels with a channel below this level [8-bit] (too dark) or at or above SATURATED
#: (a saturated channel does not tell the illuminant) do not tell the ceiling's colour.
BALANCE_MIN_LEVEL = 8.0
SATURATED = 250
#: Fewest grid pixels that must tell it, else the gains are 1 ...
BALANCE_MIN_SAMPLES = 16
#: ... and the fraction of the grid without a saturated channel below which saturated
#: pixels count too (a saturated channel taken as 255).
BALANCE_MIN_UNSATURATED = 0.1
#: The ceiling's colour counts only when no channel is more than this factor brighter than
#: another (a camera's gains of 0.7-1.3 give at most 1.86).
BALANCE_MAX_SPREAD = 2.5


#: Positions of the fields of a ColourRule: the kernels take it as a plain tuple of floats,
#: which numba's dispatcher types far faster than a named tuple.
MIN_CHROMA, SAT_Q, HUE_Q, GAIN_R, GAIN_G, GAIN_B, CLIP = range(7)


class ColourRule(NamedTuple):
    """The colour classifier's thresholds (the fixed-point ones of ``SegmentationParams.kernel_args``)
    and per-channel gains applied to each pixel first."""

    min_chroma: float
    sat_q: float
    hue_q: float
    gain_r: float
    gain_g: float
    gain_b: float
    clip: float  # the balanced level of a saturated channel: 255 times the smallest gain


def check_white_balance(value) -> tuple[float, float, float] | None:
    """The fixed gains of a ``white_balance`` option (ones for None), or None for "auto"."""
    if isinstance(value, str) and value == "auto":
        return None
    if value is None:
        return (1.0, 1.0, 1.0)
    try:
        gains = tuple(float(g) for g in value)
    except (TypeError, ValueError):
        gains = ()
    if isinstance(value, str) or len(gains) != 3 or not all(math.isfinite(g) and g > 0 for g in gains):
        raise InputError(f"white_balance: expected 'auto', None or three positive gains (r, g, b), got {value!r}")
    return gains


@njit(inline="always")
def _classify(r, g, b, rule):
    """Class of one RGB pixel under ``rule``: 0 none, 1 red, 2 green, 3 blue.

    The balanced channels are ``min(r * gain_r, clip)`` etc.: a channel that
    saturated (255) says only that the light was at least that bright, so every
    channel saturates at the same balanced level, as a camera clips after its
    white balance (a saturated ceiling stays white, not tinted). A pixel is coloured when their
    chroma (max - min) is at least ``min_chroma``, the saturation chroma / max at
    least ``sat_q / FIXED_ONE`` and the hue within ``hue_q / FIXED_ONE`` degrees of
    the dominant primary (in the sector of a primary the hue offset is
    60 * |other1 - other2| / chroma degrees). In float32 without branches, so
    loops over rows vectorise; with gains of 1 every product is an integer below
    2**24 (hue_q < 60 * FIXED_ONE), which float32 holds exactly, so the classes
    are those of the integer rule (tests/test_segmentation.py checks all 2**24
    colours).
    """
    clip = np.float32(rule[CLIP])
    r = min(np.float32(r) * np.float32(rule[GAIN_R]), clip)
    g = min(np.float32(g) * np.float32(rule[GAIN_G]), clip)
    b = min(np.float32(b) * np.float32(rule[GAIN_B]), clip)
    mx = max(r, max(g, b))
    c = mx - min(r, min(g, b))
    is_r = r == mx
    is_g = g == mx
    off = abs(g - b) if is_r else (abs(r - b) if is_g else abs(r - g))
    k = np.uint8(1) if is_r else (np.uint8(2) if is_g else np.uint8(3))
    ok = ((c >= np.float32(rule[MIN_CHROMA]))
          & (c * np.float32(FIXED_ONE) >= np.float32(rule[SAT_Q]) * mx)
          & (off * np.float32(60 * FIXED_ONE) <= np.float32(rule[HUE_Q]) * c))
    return k if ok else np.uint8(0)


@njit(inline="always")
def _classify_pixel(r, g, b, rule):
    """:func:`_classify` for single pixels: the same float32 tests one after the other, so
    the common neutral pixel stops after the first (the same class as :func:`_classify`)."""
    clip = np.float32(rule[CLIP])
    r = min(np.float32(r) * np.float32(rule[GAIN_R]), clip)
    g = min(np.float32(g) * np.float32(rule[GAIN_G]), clip)
    b = min(np.float32(b) * np.float32(rule[GAIN_B]), clip)
    mx = max(r, max(g, b))
    c = mx - min(r, min(g, b))
    if not c >= np.float32(rule[MIN_CHROMA]):
        return np.uint8(0)
    if not c * np.float32(FIXED_ONE) >= np.float32(rule[SAT_Q]) * mx:
        return np.uint8(0)
    if r == mx:
        k, off = np.uint8(1), abs(g - b)
    elif g == mx:
        k, off = np.uint8(2), abs(r - b)
    else:
        k, off = np.uint8(3), abs(r - g)
    if not off * np.float32(60 * FIXED_ONE) <= np.float32(rule[HUE_Q]) * c:
        return np.uint8(0)
    return k


@njit(inline="always")
def _classify_span(flat, y, xs, xe, rule, out):
    """Classes of pixels xs..xe-1 of row y of ``flat`` (H, 3 W) uint8 into ``out[xs:xe]``.

    ``flat`` is the image as rows of bytes: the constant stride of 3 and unsigned
    indices (no negative-index checks) let LLVM vectorise the loop, which it
    cannot do on ``rgb[y, x, c]`` (its strides are only known at run time).
    """
    yy = np.uint64(y)
    for x in range(np.uint64(xs), np.uint64(xe)):
        i = np.uint64(3) * x
        out[x] = _classify(flat[yy, i], flat[yy, i + np.uint64(1)], flat[yy, i + np.uint64(2)], rule)


@njit
def _segment_image(rgb, rule, out):
    """Classify every pixel of ``rgb`` (H, W, 3) uint8 into ``out`` (H, W) uint8."""
    h, w = out.shape
    flat = rgb.reshape(h, 3 * w)
    for y in range(h):
        _classify_span(flat, y, 0, w, rule, out[y])


@njit(inner=True)
def _chromaticities(rgb, step, saturated, rg, bg):
    """r / g and b / g of the grid pixels of ``step`` whose channels are all at least
    BALANCE_MIN_LEVEL and below ``saturated`` into ``rg``, ``bg``; returns how many."""
    h = rgb.shape[0]
    w = rgb.shape[1]
    off = step // 2
    n = 0
    for y in range(off, h, step):
        for x in range(off, w, step):
            r, g, b = np.float64(rgb[y, x, 0]), np.float64(rgb[y, x, 1]), np.float64(rgb[y, x, 2])
            if max(r, max(g, b)) < saturated and min(r, min(g, b)) >= BALANCE_MIN_LEVEL:
                rg[n] = r / g
                bg[n] = b / g
                n += 1
    return n


@njit
def _ceiling_gains(rgb, step):
    """Per-channel gains (3,) float64 that make the ceiling in ``rgb`` a neutral grey of
    REFERENCE_LEVEL, from the pixels of a grid of ``step`` (see the module); ones when
    the estimate is implausible."""
    h = rgb.shape[0]
    w = rgb.shape[1]
    off = step // 2
    n_all = ((h - off + step - 1) // step) * ((w - off + step - 1) // step)
    rg = np.empty(n_all)
    bg = np.empty(n_all)
    gains = np.empty(3)
    gains[0] = gains[1] = gains[2] = 1.0
    # int64 arguments, not the constants' literal types: _chromaticities is compiled once
    n = _chromaticities(rgb, step, np.int64(SATURATED), rg, bg)
    if n < BALANCE_MIN_SAMPLES or n < BALANCE_MIN_UNSATURATED * n_all:
        # most of the view saturates in some channel: take a saturated channel as 255, the
        # level it is at least; with the balanced clip that still makes the ceiling grey
        n = _chromaticities(rgb, step, np.int64(256), rg, bg)
        if n < BALANCE_MIN_SAMPLES:
            return gains
    rho_r = median_inplace(rg, n)  # rg and bg are scratch: reordered
    rho_b = median_inplace(bg, n)
    lo = 1.0 / BALANCE_MAX_SPREAD
    if not (lo <= rho_r <= BALANCE_MAX_SPREAD and lo <= rho_b <= BALANCE_MAX_SPREAD
            and lo <= rho_r / rho_b <= BALANCE_MAX_SPREAD):
        return gains
    # the level: the median brightest balanced channel over every grid pixel
    level = np.empty(n_all)
    m = np.int64(0)  # int64 from the start (see ``_arrays``): median_inplace is compiled once
    for y in range(off, h, step):
        for x in range(off, w, step):
            level[m] = max(rgb[y, x, 0] / rho_r, max(np.float64(rgb[y, x, 1]), rgb[y, x, 2] / rho_b))
            m += 1
    scale = REFERENCE_LEVEL / max(median_inplace(level, m), BALANCE_MIN_LEVEL)
    gains[0] = scale / rho_r
    gains[1] = scale
    gains[2] = scale / rho_b
    return gains
