"""Draw beacon detections on an image, for a person to check them."""

from __future__ import annotations

import numpy as np
from ..errors import InputError

__all__ = ["draw_detections"]

_RING_COLOURS = ((255, 255, 0), (255, 255, 255), (0, 0, 0))


def draw_detections(rgb, detections) -> np.ndarray:
    """A copy of ``rgb`` with each detection's rings, centre and code drawn on it.

    Parameters
    ----------
    rgb : ndarray (H, W, 3) uint8
        Image the detections came from (RGB order). Not modified.
    detections : iterable of Detection
        Each is drawn as circles of its ``radii_px`` [pixels] around (u, v),
        a cross at the centre and its code (and range in metres when known).

    Returns
    -------
    ndarray (H, W, 3) uint8
    """
    from PIL import Image, ImageDraw

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(f"rgb: expected an (H, W, 3) uint8 image, got shape {rgb.shape} dtype {rgb.dtype}")
    image = Image.fromarray(np.ascontiguousarray(rgb), mode="RGB")
    draw = ImageDraw.Draw(image)
    for d in detections:
        u, v = d.u, d.v
        for i, r in enumerate(d.radii_px):
            colour = _RING_COLOURS[i % len(_RING_COLOURS)]
            draw.ellipse([u - r, v - r, u + r, v + r], outline=colour, width=1)
        s = 4
        draw.line([u - s, v, u + s, v], fill=(255, 255, 255), width=1)
        draw.line([u, v - s, u, v + s], fill=(255, 255, 255), width=1)
        label = d.code if d.range_m is None else f"{d.code} {d.range_m:.3f} m"
        x = u + (d.radii_px[0] if d.radii_px else 0) + 3
        y = v - 6
        draw.text((x + 1, y + 1), label, fill=(0, 0, 0))
        draw.text((x, y), label, fill=(255, 255, 0))
    return np.asarray(image, dtype=np.uint8).copy()
