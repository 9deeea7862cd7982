"""Colour segmentation: each pixel is red, green, blue or none.

A pixel is coloured when it is both vivid and close in hue to a primary:

- chroma ``max(r, g, b) - min(r, g, b)`` at least ``min_chroma`` (rejects dark,
  noisy pixels, whose hue means nothing);
- saturation ``chroma / max`` at least ``min_saturation`` (rejects the neutral
  ceiling and walls under any illumination, and pale tints);
- hue within ``hue_tolerance_deg`` of pure red (0 deg), green (120 deg) or
  blue (240 deg), so yellow, cyan and magenta, including the mixed pixels on the
  edge between two rings, are not taken for either neighbour.

These are ratios of the channels, so a red disk that a real camera sees as
(150, 0, 0) or (200, 60, 50), in dim or bright light, is still red. A camera's
white-balance cast changes the ratios, so :func:`~omniloc.vision.detect` first
balances each frame by its ceiling's colour (``white_balance="auto"``, see
``omniloc.vision._colour``); :func:`segment` does when asked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._arrays import read_only
from ._colour import BALANCE_STEP, FIXED_ONE, ColourRule, _ceiling_gains, _segment_image, check_white_balance
from ..errors import InputError

__all__ = ["SegmentationParams", "segment", "colour_masks", "NONE", "RED", "GREEN", "BLUE"]

#: Pixel classes returned by :func:`segment`; the code digit of a colour is its class.
NONE, RED, GREEN, BLUE = 0, 1, 2, 3


@dataclass(frozen=True)
class SegmentationParams:
    """Thresholds of the colour classifier.

    Attributes
    ----------
    min_chroma : int
        Least ``max - min`` of the channels of a coloured pixel, in [1, 255] [8-bit levels].
    min_saturation : float
        Least ``(max - min) / max``, in [0, 1].
    hue_tolerance_deg : float
        Largest hue distance from the pure primary, in (0, 60) [degrees].
    """

    min_chroma: int = 40
    min_saturation: float = 0.3
    hue_tolerance_deg: float = 40.0

    def __post_init__(self):
        c = self.min_chroma
        if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or not 1 <= c <= 255:
            raise InputError(f"min_chroma: expected an integer in [1, 255], got {c!r}")
        object.__setattr__(self, "min_chroma", int(c))
        s = _number("min_saturation", self.min_saturation)
        if not 0.0 <= s <= 1.0:
            raise InputError(f"min_saturation: expected a number in [0, 1], got {s!r}")
        object.__setattr__(self, "min_saturation", s)
        h = _number("hue_tolerance_deg", self.hue_tolerance_deg)
        if not 0.0 < h < 60.0:
            raise InputError(f"hue_tolerance_deg: expected degrees in (0, 60), got {h!r}")
        object.__setattr__(self, "hue_tolerance_deg", h)

    def kernel_args(self) -> tuple[int, int, int]:
        """(min_chroma, saturation, hue tolerance) as the fixed-point integers of the kernels."""
        return (
            self.min_chroma,
            int(round(self.min_saturation * FIXED_ONE)),
            int(round(self.hue_tolerance_deg * FIXED_ONE)),
        )

    def rule(self, gains=(1.0, 1.0, 1.0)) -> ColourRule:
        """The kernels' classifier: these thresholds after per-channel ``gains`` (r, g, b) [dimensionless]."""
        gr, gg, gb = (float(g) for g in gains)
        return ColourRule(*(float(a) for a in self.kernel_args()), gr, gg, gb, 255.0 * min(gr, gg, gb))


def _number(name, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{name}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{name}: expected a finite number, got {value!r}")
    return value


def check_rgb(rgb) -> np.ndarray:
    """``rgb`` as a read-only C-contiguous (H, W, 3) uint8 array (a copy only when needed, else
    a read-only view); ValueError otherwise.

    Read-only, as every image the kernels get (see ``omniloc.vision._arrays``).
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise InputError(f"rgb: expected an (H, W, 3) image, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise InputError(f"rgb: expected dtype uint8, got {rgb.dtype}")
    if rgb.shape[0] == 0 or rgb.shape[1] == 0:
        raise InputError(f"rgb: image is empty, shape {rgb.shape}")
    return read_only(np.ascontiguousarray(rgb))


def segment(rgb, params: SegmentationParams | None = None, white_balance=None, **thresholds) -> np.ndarray:
    """Classify every pixel of an RGB image.

    Parameters
    ----------
    rgb : ndarray (H, W, 3) uint8
        Image in RGB order. Not modified.
    params : SegmentationParams, optional
        Thresholds; the defaults work on ``realistic`` renders.
    white_balance : None, "auto" or tuple of 3 float
        None (default): the raw channels. "auto": balanced by the frame's
        ceiling colour as :func:`~omniloc.vision.detect` does by default; three
        numbers: fixed per-channel gains (r, g, b) [dimensionless].
    **thresholds
        Fields of :class:`SegmentationParams` overriding ``params``.

    Returns
    -------
    ndarray (H, W) uint8
        0 none, 1 red, 2 green, 3 blue (the code digit of the colour).

    Examples
    --------
    >>> import numpy as np
    >>> img = np.array([[[150, 0, 0], [200, 60, 50], [40, 200, 60], [30, 40, 180], [220, 220, 215]]], np.uint8)
    >>> segment(img).tolist()
    [[1, 1, 2, 3, 0]]
    """
    rgb = check_rgb(rgb)
    params = _params(params, thresholds)
    if isinstance(white_balance, str) and white_balance == "auto":
        gains = _ceiling_gains(rgb, BALANCE_STEP)
    else:
        gains = check_white_balance(white_balance)
    out = np.empty(rgb.shape[:2], np.uint8)
    _segment_image(rgb, tuple(params.rule(gains)), out)
    return out


def colour_masks(rgb, params: SegmentationParams | None = None, white_balance=None, **thresholds) -> np.ndarray:
    """Boolean masks (3, H, W) of the red, green and blue pixels of ``rgb`` (see :func:`segment`)."""
    labels = segment(rgb, params, white_balance, **thresholds)
    return np.stack([labels == RED, labels == GREEN, labels == BLUE])


def _params(params, overrides) -> SegmentationParams:
    if params is None:
        return SegmentationParams(**overrides)
    if not isinstance(params, SegmentationParams):
        raise InputError(f"params: expected a SegmentationParams, got {type(params).__name__}")
    if overrides:
        from dataclasses import replace

        return replace(params, **overrides)
    return params
