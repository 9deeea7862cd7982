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
def _drop_enclosed(rgb, rule, stats, n, rows):
    """Remove from the first ``n`` rows of ``rows`` (``grouping.BeaconRows``, as ``grouping._group``
    gives them) the beacons whose outer ring (a row of ``stats``) is enclosed by colour
    (:func:`_enclosed`), keeping the order; returns how many rows remain."""
    k = np.int64(0)  # int64 from the start (see ``_arrays``)
    for i in range(n):
        o = stats[rows.members[i, 0]]
        if _enclosed(rgb, rule, o[X_MIN], o[Y_MIN], o[X_MAX], o[Y_MAX]):
            continue
        if k != i:
            _copy_beacon(rows, i, rows, k)
        k += 1
    return k
