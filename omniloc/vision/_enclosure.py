"""Whether a decoded beacon is only the inside of a larger target (private; see ``grouping``).

A target of more disks whose outer ring merged with a touching blob of its
colour, was cut by the image border or hidden in part, leaves its inner disks
as a whole, valid-looking beacon of fewer disks: a wrong code at the place of
the real one. What tells them apart is what lies just outside the outer ring.
Around a real beacon that is the ceiling; around the inside of a target it is
the next ring out. So a beacon is dropped when, walking outward from its outer
ring's edge (the ellipse inscribed in its bounding box) in :data:`N_DIRECTIONS`
directions, at least half of the walks meet a pixel of a beacon colour within
``REACH_PX + REACH_REL * radius`` pixels. A blob that only touches a real
beacon from one side is met by few walks, so that beacon stays.

The same holds the other way round: a target whose inner disk is too small in
the image to make a blob of its own (under ``min_blob_pixels``, or missed by the
sampling grid) leaves its outer rings as a valid-looking beacon of fewer disks.
Its innermost disk is then a ring around that small disk, so the beacon is also
dropped when at least :data:`HOLE_SHARE` of the pixels near the centre of its
innermost disk (within ``min(HOLE_REL * radius, HOLE_PX)``) are not of that
disk's colour (:func:`_hollow`). A real innermost disk is solid there.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ._colour import _classify_pixel
from ._labels import X_MAX, X_MIN, Y_MAX, Y_MIN
from ._rows import _copy_beacon

#: Directions walked outward from a beacon's outer edge.
N_DIRECTIONS = 16
#: How far the walks go beyond the outer edge: this many pixels plus REACH_REL of the
#: outer ring's radius. An enclosing ring starts within the mixed-colour edge pixels
#: (one or two) and is at least 0.11 of the enclosed radius wide (ring ratios <= 0.9).
REACH_PX = 3.0
REACH_REL = 0.1

#: The centre of a beacon's innermost disk that must be of its colour: pixels within this
#: share of its radius, and at most this many pixels, of its centre. A small inner disk that
#: made no blob (under ``min_blob_pixels``, 12 by default: radius < 2 px) lies within 2 px.
HOLE_REL = 0.5
HOLE_PX = 2.0
#: A disk is hollow when at least this share of those pixels are not of its colour.
HOLE_SHARE = 0.25

_COS = np.cos(2.0 * np.pi * np.arange(N_DIRECTIONS) / N_DIRECTIONS)
_SIN = np.sin(2.0 * np.pi * np.arange(N_DIRECTIONS) / N_DIRECTIONS)


@njit(inline="always")
def _enclosed(rgb, rule, x0, y0, x1, y1):
    """True when at least half of the walks outward from the ellipse inscribed in the box
    x0..x1, y0..y1 [pixels, inclusive] meet a pixel of a beacon colour (see the module)."""
    h = rgb.shape[0]
    w = rgb.shape[1]
    cx = 0.5 * (x0 + x1)
    cy = 0.5 * (y0 + y1)
    a = 0.5 * (x1 - x0 + 1)
    b = 0.5 * (y1 - y0 + 1)
    reach = REACH_PX + REACH_REL * min(a, b)
    hits = 0
    for k in range(N_DIRECTIONS):
        c = _COS[k]
        s = _SIN[k]
        edge = 1.0 / math.sqrt((c / a) ** 2 + (s / b) ** 2)
        d = 1.0
        while d <= reach:
            x = int(math.floor(cx + (edge + d) * c + 0.5))
            y = int(math.floor(cy + (edge + d) * s + 0.5))
            if 0 <= x < w and 0 <= y < h and _classify_pixel(rgb[y, x, 0], rgb[y, x, 1], rgb[y, x, 2],
                                                      rule) != 0:
                hits += 1
                break
            d += 1.0
    return 2 * hits >= N_DIRECTIONS


@njit(inline="always")
def _hollow(rgb, rule, x0, y0, x1, y1, cls):
    """True when at least :data:`HOLE_SHARE` of the pixels near the centre of the disk whose
    bounding box is x0..x1, y0..y1 [pixels, inclusive] are not of its colour class ``cls``
    (see the module)."""
    h = rgb.shape[0]
    w = rgb.shape[1]
    cx = 0.5 * (x0 + x1)
    cy = 0.5 * (y0 + y1)
    reach = min(HOLE_REL * 0.25 * ((x1 - x0 + 1) + (y1 - y0 + 1)), HOLE_PX)
    reach2 = reach * reach
    total = 0
    other = 0
    for y in range(int(math.ceil(cy - reach)), int(math.floor(cy + reach)) + 1):
        for x in range(int(math.ceil(cx - reach)), int(math.floor(cx + reach)) + 1):
            if (x - cx) ** 2 + (y - cy) ** 2 > reach2 or not (0 <= x < w and 0 <= y < h):
                continue
            total += 1
            if _classify_pixel(rgb[y, x, 0], rgb[y, x, 1], rgb[y, x, 2], rule) != cls:
                other += 1
    return total > 0 and other >= HOLE_SHARE * total


@njit(inline="always")
def _drop_enclosed(rgb, rule, stats, n, rows):
    """Remove from the first ``n`` rows of ``rows`` (``grouping.BeaconRows``, as ``grouping._group``
    gives them) the beacons whose outer ring (a row of ``stats``) is enclosed by colour
    (:func:`_enclosed`) or whose innermost disk is hollow (:func:`_hollow`), keeping the order;
    returns how many rows remain."""
    k = np.int64(0)  # int64 from the start (see ``_arrays``)
    for i in range(n):
        o = stats[rows.members[i, 0]]
        if _enclosed(rgb, rule, o[X_MIN], o[Y_MIN], o[X_MAX], o[Y_MAX]):
            continue
        last = rows.n_members[i] - 1
        d = stats[rows.members[i, last]]
        if _hollow(rgb, rule, d[X_MIN], d[Y_MIN], d[X_MAX], d[Y_MAX], rows.classes[i, last]):
            continue
        if k != i:
            _copy_beacon(rows, i, rows, k)
        k += 1
    return k
