"""Concentric grouping of colour blobs into beacons, and decoding of their codes.

A beacon seen from below is an outer ring, middle rings and an inner disk, each
one blob of one colour, all with the same centre. Blobs whose centroids agree
within a tolerance that scales with the outer blob's size form a candidate. Its
blobs are ordered by outer extent (bounding box: an outer ring can hold fewer
pixels than the disk inside it) and the code is their colours, largest first.

A candidate is rejected, and none of its blobs reported, when it is not a real,
whole beacon:

- its number of blobs is not an allowed ring count;
- two adjacent rings have the same colour;
- the bounding boxes are not strictly nested;
- the ratio of the extents of adjacent rings is implausible;
- a disk (a ring together with everything inside it) does not fill the ellipse
  inscribed in its bounding box as a disk does (rectangles fill 4/pi of it);
- the outer ring touches the image border (the beacon is cut);
- or any blob is smaller than the minimum size (such blobs are dropped first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _kernels as k

__all__ = ["GroupingParams", "BeaconBlobs", "group_beacons"]


@dataclass(frozen=True)
class GroupingParams:
    """Rules that turn concentric blobs into a beacon.

    Attributes
    ----------
    rings : int or tuple of int
        Allowed numbers of disks per beacon (default 3).
    min_blob_pixels : int
        Blobs with fewer pixels are ignored [pixels].
    centre_tolerance : float
        Largest distance between a blob's centroid and the outer blob's, as a
        fraction of the outer blob's radius [dimensionless] ...
    centre_tolerance_px : float
        ... plus this many pixels [pixels].
    ring_ratio : tuple of float
        Allowed (min, max) ratio of the extent of a disk to that of the disk
        around it, within (0, 1).
    fill_range : tuple of float
        Allowed (min, max) of a disk's pixel count over the area of the ellipse
        inscribed in its bounding box (a disk gives about 1, a rectangle 1.27).
    border_px : int
        Least distance of the outer ring from the image border [pixels]; 1
        means it may not touch the first or last row or column.
    """

    rings: int | tuple[int, ...] = 3
    min_blob_pixels: int = 12
    centre_tolerance: float = 0.15
    centre_tolerance_px: float = 1.0
    ring_ratio: tuple[float, float] = (0.2, 0.9)
    fill_range: tuple[float, float] = (0.7, 1.15)
    border_px: int = 1

    def __post_init__(self):
        rings = (self.rings,) if isinstance(self.rings, (int, np.integer)) else self.rings
        try:
            rings = tuple(rings)
        except TypeError:
            raise ValueError(f"rings: expected an integer or a tuple of integers >= 2, got {self.rings!r}") from None
        if not rings or any(isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 2 for r in rings):
            raise ValueError(f"rings: expected an integer or a tuple of integers >= 2, got {self.rings!r}")
        object.__setattr__(self, "rings", tuple(int(r) for r in rings))
        _int_at_least("min_blob_pixels", self.min_blob_pixels, 1)
        _int_at_least("border_px", self.border_px, 0)
        _nonneg("centre_tolerance", self.centre_tolerance)
        _nonneg("centre_tolerance_px", self.centre_tolerance_px)
        lo, hi = _pair("ring_ratio", self.ring_ratio)
        if not 0 < lo < hi < 1:
            raise ValueError(f"ring_ratio: expected (min, max) with 0 < min < max < 1, got {self.ring_ratio!r}")
        object.__setattr__(self, "ring_ratio", (lo, hi))
        lo, hi = _pair("fill_range", self.fill_range)
        if not 0 < lo < hi:
            raise ValueError(f"fill_range: expected (min, max) with 0 < min < max, got {self.fill_range!r}")
        object.__setattr__(self, "fill_range", (lo, hi))


def _int_at_least(name, value, least):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise ValueError(f"{name}: expected an integer >= {least}, got {value!r}")


def _nonneg(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")


def _pair(name, value):
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a pair of numbers (min, max), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{name}: expected finite numbers, got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class BeaconBlobs:
    """The blobs of one decoded beacon.

    Attributes
    ----------
    code : str
        Colour digits from the largest disk to the smallest.
    members : tuple of int
        Rows of the statistics array, outer ring first.
    u, v : float
        Centroid of all the beacon's pixels [pixels].
    radii_px : tuple of float
        Radius of each disk (ring plus everything inside) from its pixel count, largest first [pixels].
    n_pixels : int
        Pixels in all rings.
    """

    code: str
    members: tuple[int, ...]
    u: float
    v: float
    radii_px: tuple[float, ...]
    n_pixels: int


def group_beacons(stats: np.ndarray, image_shape, params: GroupingParams = GroupingParams()) -> list[BeaconBlobs]:
    """Group blob statistics (``_kernels`` rows) into decoded beacons, in raster order of their outer rings.

    Parameters
    ----------
    stats : ndarray (N, 8) int64
        ``[area, sum_x, sum_y, x_min, y_min, x_max, y_max, class]`` per blob.
    image_shape : tuple
        (H, W, ...) of the image [pixels].
    params : GroupingParams

    Returns
    -------
    list of BeaconBlobs
    """
    height, width = int(image_shape[0]), int(image_shape[1])
    keep = np.flatnonzero(stats[:, k.AREA] >= params.min_blob_pixels)
    if keep.size < min(params.rings):
        return []
    # a frame holds a few dozen blobs: plain Python on lists is faster than numpy here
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
        beacon = _decode([blobs[j] for j in chosen], height, width, params)
        if beacon is not None:
            found.append(beacon)
    found.sort(key=lambda b: b.members[0])
    return found


def _decode(members, height, width, params: GroupingParams) -> BeaconBlobs | None:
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
    for m in reversed(members):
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
    return BeaconBlobs(
        code=code,
        members=tuple(m[0] for m in members),
        u=u,
        v=v,
        radii_px=tuple(reversed(radii)),
        n_pixels=int(total),
    )
