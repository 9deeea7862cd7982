"""Slow, obvious reference versions of the vision kernels, and a tiny beacon painter, for the tests."""

from __future__ import annotations

import colorsys
import math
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


def group_beacons_reference(stats, image_shape, params):
    """``omniloc.vision.group_beacons`` (same arguments and result) in plain Python on lists:
    the pipeline before the grouping was compiled."""
    height, width = int(image_shape[0]), int(image_shape[1])
    keep = np.flatnonzero(stats[:, 0] >= params.min_blob_pixels)
    if keep.size < min(params.rings):
        return []
    blobs = []
    for idx, (area, sx, sy, x0, y0, x1, y1, cls) in zip(keep.tolist(), stats[keep].tolist()):
        blobs.append((idx, area, sx / area, sy / area, x0, y0, x1, y1, cls, 0.5 * ((x1 - x0 + 1) + (y1 - y0 + 1))))
    blobs.sort(key=lambda b: -b[9])  # largest extent first; ties keep raster order
    used = [False] * len(blobs)
    found = []
    for i, (_, _, cx, cy, ox0, oy0, ox1, oy1, _, ext) in enumerate(blobs):
        if used[i]:
            continue
        tol = params.centre_tolerance * 0.5 * ext + params.centre_tolerance_px
        tol2 = tol * tol
        chosen = [i]
        for j in range(i + 1, len(blobs)):
            b = blobs[j]
            if (
                not used[j]
                and b[4] >= ox0 and b[5] >= oy0 and b[6] <= ox1 and b[7] <= oy1
                and (b[2] - cx) ** 2 + (b[3] - cy) ** 2 <= tol2
            ):
                chosen.append(j)
        if len(chosen) == 1:
            continue
        for j in chosen:
            used[j] = True
        beacon = _decode_reference([blobs[j] for j in chosen], height, width, params)
        if beacon is not None:
            found.append(beacon)
    found.sort(key=lambda b: b.members[0])
    return found


def _ring_around_reference(ring, inside):
    """True when ``ring`` lies evenly around the blobs ``inside`` it (the last one added is the next
    disk in): bounding-box margins alike on opposite sides and centroids together (grouping's rule)."""
    from omniloc.vision import grouping as g

    nxt = inside[-1]
    tol = g.RING_MARGIN_PX + g.RING_MARGIN_REL * ring[9]
    if abs((nxt[4] - ring[4]) - (ring[6] - nxt[6])) > tol or abs((nxt[5] - ring[5]) - (ring[7] - nxt[7])) > tol:
        return False
    area = sum(b[1] for b in inside)
    in_x = float(sum(round(b[1] * b[2]) for b in inside)) / area  # the integer sums of x and y
    in_y = float(sum(round(b[1] * b[3]) for b in inside)) / area
    shift = g.RING_SHIFT_PX + g.RING_SHIFT_REL * ring[9]
    return (ring[2] - in_x) ** 2 + (ring[3] - in_y) ** 2 <= shift * shift


def _decode_reference(members, height, width, params):
    """The beacon made of ``members`` (largest extent first), or None if it is not a valid one."""
    if len(members) not in params.rings:
        return None
    outer = members[0]
    b = params.border_px
    if outer[4] < b or outer[5] < b or outer[6] > width - 1 - b or outer[7] > height - 1 - b:
        return None
    lo, hi = params.ring_ratio
    for out, inn in zip(members, members[1:]):
        if out[8] == inn[8]:
            return None  # adjacent rings of one colour
        if not (out[4] < inn[4] and out[5] < inn[5] and inn[6] < out[6] and inn[7] < out[7]):
            return None  # not strictly nested
        if not lo <= inn[9] / out[9] <= hi:
            return None
    # every disk (a ring and all inside it) must fill its bounding box like an ellipse
    f_lo, f_hi = params.fill_range
    cumulative = 0
    radii = []
    inside = []  # the blobs inside the current ring
    for m in reversed(members):
        if inside and not _ring_around_reference(m, inside):
            return None
        inside.append(m)
        cumulative += m[1]
        w = m[6] - m[4] + 1
        h = m[7] - m[5] + 1
        fill = cumulative / (0.25 * math.pi * w * h)
        if not f_lo <= fill <= f_hi:
            return None
        radii.append(math.sqrt(cumulative / math.pi))
    total = cumulative
    u = sum(m[1] * m[2] for m in members) / total
    v = sum(m[1] * m[3] for m in members) / total
    code = "".join(str(m[8]) for m in members)
    from omniloc.vision import BeaconBlobs

    return BeaconBlobs(
        code=code,
        members=tuple(m[0] for m in members),
        u=u,
        v=v,
        radii_px=tuple(reversed(radii)),
        n_pixels=int(total),
    )
