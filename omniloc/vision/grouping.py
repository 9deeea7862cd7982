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
- a ring does not lie evenly around the disk inside it: its bounding box's
  margins around the inner one differ side to side, or its centroid is off the
  inner disk's (a blob of the ring's colour that touches the ring merges with it
  and does both);
- the outer ring touches the image border (the beacon is cut);
- or any blob is smaller than the minimum size (such blobs are dropped first).
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .._jit import njit
from ..world.model import RING_COUNTS
from ._enclosure import _drop_enclosed
from ._labels import AREA, CLASS, SUM_X, SUM_Y, X_MAX, X_MIN, Y_MAX, Y_MIN
from ._rows import BeaconRows, _copy_beacon
from ..errors import InputError, InputTypeError
from ..validate import check_image_size, check_number

__all__ = ["GroupingParams", "BeaconBlobs", "group_beacons"]

# Named inputs and outputs of the kernels. Python hands the rules to them as a plain tuple
# (``tuple(rules)``), which numba's dispatcher types several times faster than a named one, and
# the kernels name it again (``GroupRules(*rules)``): the field order lives only here.
#: The grouping rules of GroupingParams as the kernels take them: allowed (R + 1,) bool, allowed[k]
#: when a beacon may have k disks; min_px; tol_rel, tol_px; ratio_lo, ratio_hi; fill_lo, fill_hi; border.
GroupRules = namedtuple("GroupRules", ["allowed", "min_px", "tol_rel", "tol_px", "ratio_lo", "ratio_hi",
                                       "fill_lo", "fill_hi", "border"])
#: The blobs a candidate is drawn from: keep (N,) their stats rows; cx, cy (N,) centroids and
#: ext (N,) mean bounding-box side [pixels].
_Blobs = namedtuple("_Blobs", ["keep", "cx", "cy", "ext"])


@dataclass(frozen=True)
class GroupingParams:
    """Rules that turn concentric blobs into a beacon.

    Attributes
    ----------
    rings : int or tuple of int
        Allowed numbers of disks per beacon (default every count a world may
        hold, ``omniloc.world.model.RING_COUNTS``; a world's own counts are
        ``World.ring_counts``). Every count may be searched at once: the inside
        of a target with more disks is never taken for a beacon of fewer, nor are its outer
        disks when its inner disk is too small for a blob (``_enclosure``).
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

    rings: int | tuple[int, ...] = RING_COUNTS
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
            raise InputError(f"rings: expected an integer or a tuple of integers >= 2, got {self.rings!r}") from None
        if not rings or any(isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 2 for r in rings):
            raise InputError(f"rings: expected an integer or a tuple of integers >= 2, got {self.rings!r}")
        object.__setattr__(self, "rings", tuple(int(r) for r in rings))
        _int_at_least("min_blob_pixels", self.min_blob_pixels, 1)
        _int_at_least("border_px", self.border_px, 0)
        for name in ("centre_tolerance", "centre_tolerance_px"):
            object.__setattr__(self, name, check_number(name, getattr(self, name), minimum=0.0))
        lo, hi = _pair("ring_ratio", self.ring_ratio)
        if not 0 < lo < hi < 1:
            raise InputError(f"ring_ratio: expected (min, max) with 0 < min < max < 1, got {self.ring_ratio!r}")
        object.__setattr__(self, "ring_ratio", (lo, hi))
        lo, hi = _pair("fill_range", self.fill_range)
        if not 0 < lo < hi:
            raise InputError(f"fill_range: expected (min, max) with 0 < min < max, got {self.fill_range!r}")
        object.__setattr__(self, "fill_range", (lo, hi))


def _int_at_least(name, value, least):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise InputError(f"{name}: expected an integer >= {least}, got {value!r}")


def _pair(name, value):
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a pair of numbers (min, max), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"{name}: expected finite numbers, got {value!r}")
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


def group_beacons(stats: np.ndarray, image_shape, params: GroupingParams = GroupingParams(), rgb=None,
                  segmentation=None) -> list[BeaconBlobs]:
    """Group blob statistics (``_labels`` rows) into decoded beacons, in raster order of their outer rings.

    Parameters
    ----------
    stats : ndarray (N, 8) int64
        ``[area, sum_x, sum_y, x_min, y_min, x_max, y_max, class]`` per blob.
    image_shape : tuple
        (H, W, ...) of the image [pixels].
    params : GroupingParams
    rgb : ndarray (H, W, 3) uint8 or None
        The image the blobs came from. Given, a beacon whose outer ring is itself
        enclosed by pixels of a beacon colour (the inside of a larger target) is
        dropped, as :func:`~omniloc.vision.detect` does; None skips that test.
    segmentation : SegmentationParams or None
        The colour classes of that test, on the raw channels (default:
        ``SegmentationParams()``).

    Returns
    -------
    list of BeaconBlobs
    """
    stats = _checked_stats(stats, image_shape)
    rule = None
    if rgb is not None:
        from .segmentation import SegmentationParams, check_rgb

        rgb = check_rgb(rgb)
        if rgb.shape[:2] != (int(image_shape[0]), int(image_shape[1])):
            raise InputError(f"rgb: shape {rgb.shape[:2]} does not match image_shape {tuple(image_shape[:2])}")
        segmentation = SegmentationParams() if segmentation is None else segmentation
        rule = tuple(segmentation.rule())
    n, (members, n_members, u, v, radii, n_pixels, classes) = _group_arrays(
        stats, int(image_shape[0]), int(image_shape[1]), params, rgb, rule)
    out = []
    for i in range(n):
        m = int(n_members[i])
        out.append(BeaconBlobs(
            code=_code(classes[i, :m].tolist()),
            members=tuple(members[i, :m].tolist()),
            u=float(u[i]),
            v=float(v[i]),
            radii_px=tuple(radii[i, :m].tolist()),
            n_pixels=int(n_pixels[i]),
        ))
    return out


def _checked_stats(stats, image_shape) -> np.ndarray:
    """``stats`` as a C-contiguous (N, 8) int64 array of blob rows (boxes may reach past the
    image: the border rule drops them), else InputError / InputTypeError naming what is wrong."""
    try:
        check_image_size(int(image_shape[1]), int(image_shape[0]), "image_shape")
    except (TypeError, ValueError, IndexError):
        raise InputError(f"image_shape: expected (height, width, ...) in pixels, got {image_shape!r}") from None
    a = np.asarray(stats)
    if a.ndim != 2 or a.shape[1] != 8:
        raise InputError("stats: expected an (N, 8) array of rows [area, sum_x, sum_y, x_min, y_min, x_max, y_max, "
                         f"class], got shape {a.shape}")
    if a.dtype.kind not in "iu":
        raise InputTypeError(f"stats: expected integers (find_blobs' rows), got dtype {a.dtype}")
    a = np.ascontiguousarray(a, dtype=np.int64)
    if a.shape[0]:
        bad = np.flatnonzero((a[:, AREA] < 1) | (a[:, CLASS] < 1) | (a[:, CLASS] > 3)
                             | (a[:, X_MIN] > a[:, X_MAX]) | (a[:, Y_MIN] > a[:, Y_MAX]))
        if bad.size:
            raise InputError(f"stats: row {int(bad[0])} {a[bad[0]].tolist()} is not a blob: area >= 1, class 1-3 "
                             "(red, green, blue), x_min <= x_max, y_min <= y_max")
    return a


#: Code digit of each pixel class.
_DIGITS = ("0", "1", "2", "3")


def _code(classes) -> str:
    """The code string of a beacon's ring classes (a list of ints, largest disk first)."""
    return "".join([_DIGITS[c] for c in classes])


def group_rules(params: GroupingParams) -> tuple:
    """The rules of ``params`` as the plain tuple in :data:`GroupRules` field order the kernels take."""
    return (_allowed_rings(params.rings), params.min_blob_pixels, params.centre_tolerance,
            params.centre_tolerance_px, params.ring_ratio[0], params.ring_ratio[1], params.fill_range[0],
            params.fill_range[1], params.border_px)


def _group_arrays(stats, height, width, params: GroupingParams, rgb=None, rule=None):
    """:func:`_group` with the rules of ``params``; with ``rgb`` (checked) and its colour ``rule``
    (``_colour.ColourRule``) less the beacons that are the inside of a larger target (``_enclosure``).
    Returns (n, BeaconRows)."""
    n, rows = _group(stats, height, width, group_rules(params))
    if rgb is not None:
        n = _drop_enclosed(rgb, rule, stats, n, rows)
    return n, rows


@lru_cache(maxsize=16)
def _allowed_rings(rings: tuple) -> np.ndarray:
    """Boolean table: allowed[k] is True when a beacon may have k disks."""
    allowed = np.zeros(max(rings) + 1, dtype=np.bool_)
    allowed[list(rings)] = True
    allowed.setflags(write=False)
    return allowed


@njit(inline="always")
def _group(stats, height, width, rules):
    """The grouping and the rules (:data:`GroupRules`) of the module docstring on blob statistics (N, 8).

    Blobs of at least ``min_px`` pixels are taken in order of decreasing extent
    (ties in raster order); each one not yet used gathers the unused smaller
    blobs inside its bounding box whose centroids lie within its tolerance,
    and that candidate is decoded (:func:`_decode`). Returns (n, :data:`BeaconRows`),
    the beacons in raster order of their outer rings.
    """
    rules = GroupRules(*rules)
    max_rings = rules.allowed.shape[0] - 1
    keep = np.empty(stats.shape[0], np.int64)
    nb = np.int64(0)  # int64 from the start (see ``_arrays``)
    for i in range(stats.shape[0]):
        if stats[i, AREA] >= rules.min_px:
            keep[nb] = i
            nb += 1
    rows = _empty_rows(nb, max_rings)
    members, n_members = rows.members, rows.n_members
    cx = np.empty(nb)
    cy = np.empty(nb)
    ext = np.empty(nb)
    used = np.empty(nb, np.bool_)
    for i in range(nb):
        r = stats[keep[i]]
        cx[i] = r[SUM_X] / r[AREA]
        cy[i] = r[SUM_Y] / r[AREA]
        ext[i] = 0.5 * ((r[X_MAX] - r[X_MIN] + 1) + (r[Y_MAX] - r[Y_MIN] + 1))
        used[i] = False
    blobs = _Blobs(keep, cx, cy, ext)
    order = _stable_order(-ext)  # largest extent first; ties keep raster order
    chosen = np.empty(nb, np.int64)
    n = np.int64(0)  # int64 from the start (see ``_arrays``): _decode is compiled once
    for ii in range(nb):
        if used[ii]:
            continue
        i = order[ii]
        o = stats[keep[i]]
        tol = rules.tol_rel * 0.5 * ext[i] + rules.tol_px
        tol2 = tol * tol
        nc = 1
        chosen[0] = i
        for jj in range(ii + 1, nb):
            j = order[jj]
            b = stats[keep[j]]
            if (not used[jj]
                    and b[X_MIN] >= o[X_MIN] and b[Y_MIN] >= o[Y_MIN] and b[X_MAX] <= o[X_MAX] and b[Y_MAX] <= o[Y_MAX]
                    and (cx[j] - cx[i]) ** 2 + (cy[j] - cy[i]) ** 2 <= tol2):
                chosen[nc] = j
                nc += 1
                used[jj] = True
        if nc == 1:
            continue
        used[ii] = True
        if _decode(stats, blobs, chosen[:nc], height, width, rules, n, rows):
            n_members[n] = nc
            n += 1
    # raster order of the outer rings
    outer = np.empty(n)
    for i in range(n):
        outer[i] = members[i, 0]
    by_raster = _stable_order(outer)
    out = _empty_rows(n, max_rings)
    for i in range(n):
        _copy_beacon(rows, by_raster[i], out, i)
    return n, out


@njit(inner=True)
def _empty_rows(n, max_rings):
    """BeaconRows of ``n`` beacons of up to ``max_rings`` disks: no members (-1), zeros elsewhere.
    Allocated with ``np.empty`` and filled in loops, the one allocation form of the kernels (``_arrays``)."""
    rows = BeaconRows(np.empty((n, max_rings), np.int64), np.empty(n, np.int64), np.empty(n), np.empty(n),
                      np.empty((n, max_rings)), np.empty(n, np.int64), np.empty((n, max_rings), np.uint8))
    for i in range(n):
        rows.n_members[i] = 0
        rows.u[i] = 0.0
        rows.v[i] = 0.0
        rows.n_pixels[i] = 0
        for m in range(max_rings):
            rows.members[i, m] = -1
            rows.radii[i, m] = 0.0
            rows.classes[i, m] = 0
    return rows


@njit(inner=True)
def _stable_order(keys):
    """Indices that sort ``keys`` (float64) ascending, equal keys in their given order:
    a bottom-up merge sort (plain loops, which numba compiles faster than ``np.argsort``)."""
    n = keys.shape[0]
    a = np.empty(n, np.int64)
    for i in range(n):
        a[i] = i
    b = np.empty(n, np.int64)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if keys[a[j]] < keys[a[i]]:
                    b[k] = a[j]
                    j += 1
                else:
                    b[k] = a[i]
                    i += 1
                k += 1
            while i < mid:
                b[k] = a[i]
                i += 1
                k += 1
            while j < hi:
                b[k] = a[j]
                j += 1
                k += 1
        a, b = b, a
        width *= 2
    return a


#: A ring's margins around the disk inside it (left against right, top against bottom) may
#: differ by this many pixels plus RING_MARGIN_REL of the ring's extent ...
RING_MARGIN_PX = 2.0
RING_MARGIN_REL = 0.05
#: ... and its centroid may lie this many pixels plus RING_SHIFT_REL of its extent from the
#: centroid of the disk inside it. A thresholded ring's centroid is within a few tenths of a
#: pixel of its centre; a blob of the ring's colour that touches it and merged into it
#: pulls the centroid (and usually a side of the bounding box) away.
RING_SHIFT_PX = 0.75
RING_SHIFT_REL = 0.02


@njit(inline="always")
def _ring_around(a, b, ext_a, in_x, in_y):
    """True when blob ``a`` (a stats row) has the shape of a ring around the disk inside it:
    ``b`` the next blob inside (its bounding box holds the rest), ``(in_x, in_y)`` the
    centroid of all the blobs inside [pixels], ``ext_a`` the ring's extent [pixels]."""
    tol = RING_MARGIN_PX + RING_MARGIN_REL * ext_a
    if abs((b[X_MIN] - a[X_MIN]) - (a[X_MAX] - b[X_MAX])) > tol:
        return False
    if abs((b[Y_MIN] - a[Y_MIN]) - (a[Y_MAX] - b[Y_MAX])) > tol:
        return False
    shift = RING_SHIFT_PX + RING_SHIFT_REL * ext_a
    dx = a[SUM_X] / a[AREA] - in_x
    dy = a[SUM_Y] / a[AREA] - in_y
    return dx * dx + dy * dy <= shift * shift


@njit(inline="always")
def _decode(stats, blobs, chosen, height, width, rules, n, out):
    """Decode the candidate ``chosen`` (indices into ``blobs``, a :data:`_Blobs`, largest extent
    first) of an image of ``height`` x ``width`` pixels under ``rules`` (:data:`GroupRules`) into
    row ``n`` of ``out`` (:data:`BeaconRows`; all but ``n_members``); False when it is not a valid beacon."""
    keep, cx, cy, ext = blobs.keep, blobs.cx, blobs.cy, blobs.ext
    allowed, border = rules.allowed, rules.border
    nc = chosen.shape[0]
    if nc >= allowed.shape[0] or not allowed[nc]:
        return False
    o = stats[keep[chosen[0]]]
    if o[X_MIN] < border or o[Y_MIN] < border or o[X_MAX] > width - 1 - border or o[Y_MAX] > height - 1 - border:
        return False
    for m in range(nc - 1):
        a = stats[keep[chosen[m]]]
        b = stats[keep[chosen[m + 1]]]
        if a[CLASS] == b[CLASS]:
            return False  # adjacent rings of one colour
        if not (a[X_MIN] < b[X_MIN] and a[Y_MIN] < b[Y_MIN] and b[X_MAX] < a[X_MAX] and b[Y_MAX] < a[Y_MAX]):
            return False  # not strictly nested
        if not rules.ratio_lo <= ext[chosen[m + 1]] / ext[chosen[m]] <= rules.ratio_hi:
            return False
    # every disk (a ring and all inside it) must fill its bounding box like an ellipse,
    # and every ring must lie evenly around the disk inside it
    cumulative = 0
    in_x = 0.0
    in_y = 0.0
    for m in range(nc - 1, -1, -1):
        b = stats[keep[chosen[m]]]
        if m < nc - 1 and not _ring_around(b, stats[keep[chosen[m + 1]]], ext[chosen[m]], in_x / cumulative,
                                           in_y / cumulative):
            return False
        cumulative += b[AREA]
        in_x += b[SUM_X]
        in_y += b[SUM_Y]
        fill = cumulative / (0.25 * math.pi * (b[X_MAX] - b[X_MIN] + 1) * (b[Y_MAX] - b[Y_MIN] + 1))
        if not rules.fill_lo <= fill <= rules.fill_hi:
            return False
        out.radii[n, m] = math.sqrt(cumulative / math.pi)
    su = 0.0
    sv = 0.0
    for m in range(nc):
        j = chosen[m]
        area = stats[keep[j], AREA]
        su += area * cx[j]
        sv += area * cy[j]
        out.members[n, m] = keep[j]
        out.classes[n, m] = stats[keep[j], CLASS]
    out.u[n] = su / cumulative
    out.v[n] = sv / cumulative
    out.n_pixels[n] = cumulative
    return True
