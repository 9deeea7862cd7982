"""Slow, obvious reference versions of the vision kernels, and a tiny beacon painter, for the tests."""

from __future__ import annotations

import colorsys
from collections import deque

import numpy as np

PRIMARIES = {1: (255, 0, 0), 2: (0, 255, 0), 3: (0, 0, 255)}


def label_bfs(mask):
    """8-connected blobs of a boolean mask by breadth-first search, numbered in raster order.

    Returns a list of dicts with area, centroid (x, y) and bbox (x, y, w, h).
    """
    return label_image_bfs(mask)[1]


def label_image_bfs(mask):
    """(labels (H, W) int, 0 background and 1..N in raster order of first pixel; blobs as in label_bfs)."""
    mask = np.asarray(mask, dtype=bool)
    h, w = mask.shape
    seen = np.zeros_like(mask)
    labels = np.zeros(mask.shape, int)
    blobs = []
    for y in range(h):
        for x in range(w):
            if not mask[y, x] or seen[y, x]:
                continue
            seen[y, x] = True
            queue = deque([(y, x)])
            pixels = []
            while queue:
                cy, cx = queue.popleft()
                pixels.append((cy, cx))
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        ny, nx = cy + dy, cx + dx
                        if 0 <= ny < h and 0 <= nx < w and mask[ny, nx] and not seen[ny, nx]:
                            seen[ny, nx] = True
                            queue.append((ny, nx))
            ys = np.array([p[0] for p in pixels])
            xs = np.array([p[1] for p in pixels])
            labels[ys, xs] = len(blobs) + 1
            blobs.append({
                "area": len(pixels),
                "centroid": (xs.sum() / len(pixels), ys.sum() / len(pixels)),
                "bbox": (xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1),
            })
    return labels, blobs


def classify_hsv(r, g, b, min_chroma=40, min_saturation=0.3, hue_tolerance_deg=40.0):
    """Class of one pixel through ``colorsys``: 0 none, 1 red, 2 green, 3 blue, and its hue
    distance from the nearest primary [degrees] and saturation, for tests near thresholds."""
    mx, mn = max(r, g, b), min(r, g, b)
    hue, sat, _ = colorsys.rgb_to_hsv(r / 255, g / 255, b / 255)
    hue *= 360.0
    offsets = {1: min(hue, 360.0 - hue), 2: abs(hue - 120.0), 3: abs(hue - 240.0)}
    cls = min(offsets, key=offsets.get)
    ok = mx - mn >= min_chroma and sat >= min_saturation and offsets[cls] <= hue_tolerance_deg
    return (cls if ok else 0), offsets[cls], sat


def paint_beacon(rgb, centre, radii, code, colours=PRIMARIES, supersample=4):
    """Paint concentric disks (outer first) into ``rgb`` in place, with coverage-weighted edges.

    ``centre`` is (u, v) in pixels, ``radii`` in pixels largest first, ``code``
    a digit string; each pixel blends the colours of its ``supersample**2``
    sub-samples.
    """
    h, w, _ = rgb.shape
    cu, cv = centre
    r0 = radii[0]
    x0, x1 = max(0, int(np.floor(cu - r0 - 1))), min(w, int(np.ceil(cu + r0 + 2)))
    y0, y1 = max(0, int(np.floor(cv - r0 - 1))), min(h, int(np.ceil(cv + r0 + 2)))
    if x0 >= x1 or y0 >= y1:
        return rgb
    s = supersample
    offs = (np.arange(s) + 0.5) / s - 0.5
    ys, xs = np.mgrid[y0:y1, x0:x1]
    sub_x = xs[..., None, None] + offs[None, None, None, :]
    sub_y = ys[..., None, None] + offs[None, None, :, None]
    d2 = (sub_x - cu) ** 2 + (sub_y - cv) ** 2
    base = rgb[y0:y1, x0:x1].astype(float)
    acc = np.broadcast_to(base[:, :, None, None, :], d2.shape + (3,)).copy()
    for radius, digit in zip(radii, code):
        inside = d2 <= radius * radius
        acc[inside] = colours[int(digit)]
    rgb[y0:y1, x0:x1] = np.clip(np.round(acc.mean(axis=(2, 3))), 0, 255).astype(np.uint8)
    return rgb
