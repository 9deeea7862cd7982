"""``detect``: find and decode the ceiling beacons in an RGB-D frame and measure where they are.

Two pairs of compiled tasks (``_passes``), the two of a pair side by side on
two threads with ``parallel=True`` (the same results on the calling thread alone):

1. the colour image's blobs, which one loop classifies (after the frame's
   white balance, ``_colour``) and run-length encodes only in the tiles that
   hold colour (``_runs._sparse_runs``), labelled on the runs (``_labels``) and
   grouped into decoded beacons (``grouping``, less the insides of larger
   targets, ``_enclosure``); beside them, the depth image's per-block
   least-squares sums (``_blocks._block_sums_rows``);
2. after the start plane through the depth pixels of the beacons' disks
   (``_plane._disk_seed_kernel``): the beacons' sub-pixel centres (``_centre``)
   beside the block fit of the ceiling plane grown from that start (``_plane``).

Then each beacon's bearing and its point where the bearing meets the plane.
Every kernel gets one type of each array (``_arrays``), so each is compiled once.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, fields
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from . import _blocks, _centre, _labels, _passes, _plane
from ._arrays import depth_input, read_only
from . import lens as _lens
from ._colour import BALANCE_STEP, ColourRule, _ceiling_gains, check_white_balance
from .detection import Detection
from .grouping import BeaconRows, GroupingParams, _code, _group_arrays, group_rules
from .measure import (_BLOCK_TRUST, _SEEDED_ITERATIONS, BLOCK_PX, MIN_SEED_PIXELS, CeilingPlane, _pixel_coordinates,
                      _plane_of, _unseeded_fit, check_K, fit_ceiling_plane, flat_ceiling, rays)
from .segmentation import SegmentationParams, check_rgb
from ..errors import InputError

__all__ = ["DetectOptions", "detect", "ceiling_plane"]


@dataclass(frozen=True)
class DetectOptions:
    """Every tunable of :func:`detect`; each field is also a keyword of ``detect``.

    Attributes
    ----------
    min_chroma, min_saturation, hue_tolerance_deg
        Colour thresholds, see :class:`~omniloc.vision.segmentation.SegmentationParams`.
    rings, min_blob_pixels, centre_tolerance, centre_tolerance_px, ring_ratio, fill_range, border_px
        Grouping rules, see :class:`~omniloc.vision.grouping.GroupingParams`.
    sample_step : int
        Spacing of the sparse grid of pixels that looks for colour [pixels].
        Only blobs that contain a grid pixel, or touch a tile holding one, are
        seen; a disk of radius ``sample_step / sqrt(2)`` or a ring that wide
        always does. 1 classifies every pixel.
    tile_px : int
        Side of the tiles classified around coloured grid pixels [pixels].
    depth_row_step : int
        The final ceiling-plane fit uses every pixel of every
        ``depth_row_step``-th row of the depth image (1: every pixel).
    depth_coarse_step : int
        Pixel spacing of the robust first ceiling-plane fit.
    refine_centre : bool
        Refine each centre with the coverage-weighted edge of the outer disk
        (see ``_centre._refine_centre``); False keeps the centroid of the
        thresholded pixels.
    ceiling_distance_m : float or None
        Distance from the optical centre to the ceiling [m], perpendicular to
        the optical axis, used when there is no depth image or it holds no
        usable ceiling; within ``omniloc.validate.CEILING_DISTANCE_RANGE_M``
        (1e-3 to 1e4 m). None: no range then.
    white_balance : "auto", tuple of 3 float, or None
        How colours are balanced before they are classified. "auto": each
        frame's gains bring the ceiling's colour (the median over a sparse grid)
        to a neutral grey of level 220, so white-balance casts and exposure do
        not move colours across the thresholds; a frame whose median is dark or
        far from grey keeps gains of 1 (see ``omniloc.vision._colour``). Three
        numbers: fixed per-channel gains (r, g, b) [dimensionless], e.g. from a
        calibration. None: the raw channels.
    parallel : bool or None
        True: run the blob pass beside the depth image's block sums, and the
        sub-pixel centres beside the ceiling-plane fit, on two threads (the
        calling thread and one helper, when the process may use more than one
        thread, ``numba.set_num_threads``); the calling thread runs a task
        itself when the helper has not started it in time (the depth sums go
        in shares, so it takes the rest of them). None (default) or False:
        everything on the calling thread, which a sub-millisecond frame loses
        little by, and nothing when the machine is busy: there a helper that
        the scheduler holds up while it holds the GIL can make a frame wait a
        time slice of the scheduler. The detections are the same either way.
    """

    # Colour and grouping defaults come from their own parameter classes, so they live in one place.
    min_chroma: int = SegmentationParams.min_chroma
    min_saturation: float = SegmentationParams.min_saturation
    hue_tolerance_deg: float = SegmentationParams.hue_tolerance_deg
    rings: int | tuple[int, ...] = GroupingParams.rings
    min_blob_pixels: int = GroupingParams.min_blob_pixels
    centre_tolerance: float = GroupingParams.centre_tolerance
    centre_tolerance_px: float = GroupingParams.centre_tolerance_px
    ring_ratio: tuple[float, float] = GroupingParams.ring_ratio
    fill_range: tuple[float, float] = GroupingParams.fill_range
    border_px: int = GroupingParams.border_px
    sample_step: int = 4
    tile_px: int = 16
    depth_row_step: int = 1
    depth_coarse_step: int = 24
    refine_centre: bool = True
    ceiling_distance_m: float | None = None
    white_balance: str | tuple[float, float, float] | None = "auto"
    parallel: bool | None = None

    def __post_init__(self):
        if self.ceiling_distance_m is not None:  # numpy scalars are numbers too
            from ..validate import check_ceiling_distance

            object.__setattr__(self, "ceiling_distance_m", check_ceiling_distance(self.ceiling_distance_m))
        object.__setattr__(self, "_segmentation", SegmentationParams(
            self.min_chroma, self.min_saturation, self.hue_tolerance_deg))
        object.__setattr__(self, "_grouping", GroupingParams(
            self.rings, self.min_blob_pixels, self.centre_tolerance, self.centre_tolerance_px,
            self.ring_ratio, self.fill_range, self.border_px))
        for name in ("sample_step", "tile_px", "depth_row_step", "depth_coarse_step"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InputError(f"{name}: expected a positive integer, got {value!r}")
        if self.sample_step > self.tile_px:
            raise InputError(f"sample_step: must not exceed tile_px ({self.tile_px}), got {self.sample_step}")
        if not isinstance(self.refine_centre, (bool, np.bool_)):
            raise InputError(f"refine_centre: expected True or False, got {self.refine_centre!r}")
        if self.ceiling_distance_m is not None:
            flat_ceiling(self.ceiling_distance_m)  # validates
        if self.parallel is not None and not isinstance(self.parallel, (bool, np.bool_)):
            raise InputError(f"parallel: expected True, False or None, got {self.parallel!r}")
        g = self._grouping
        # the colour and grouping arguments of the first pass, made once per set of options
        object.__setattr__(self, "_gains", check_white_balance(self.white_balance))
        object.__setattr__(self, "_thresholds", tuple(float(a) for a in self._segmentation.kernel_args()))
        if self._gains is not None:
            object.__setattr__(self, "_fixed_rule", tuple(self._segmentation.rule(self._gains)))
        object.__setattr__(self, "_group_rules", group_rules(g))

    @property
    def segmentation(self) -> SegmentationParams:
        return self._segmentation

    def colour_rule(self, rgb) -> ColourRule:
        """The classifier's rule for the frame ``rgb``: the thresholds and this frame's gains."""
        return ColourRule(*self._kernel_rule(check_rgb(rgb)))

    def _kernel_rule(self, rgb) -> tuple:
        """:meth:`colour_rule` as the plain tuple of floats the kernels take."""
        if self._gains is not None:
            return self._fixed_rule
        gr, gg, gb = _ceiling_gains(rgb, BALANCE_STEP).tolist()
        mc, sq, hq = self._thresholds
        return (mc, sq, hq, gr, gg, gb, 255.0 * min(gr, gg, gb))

    @property
    def grouping(self) -> GroupingParams:
        return self._grouping


#: Stand-ins for the depth pass's arrays when there is no depth image.
_NO_DEPTH = read_only(np.zeros((0, 0), np.float32))
_NO_X32 = read_only(np.zeros(0, np.float32))
_NO_Y = read_only(np.zeros(0))
_NO_SUMS = np.zeros((0, 0, _blocks.BLOCK_STATS))

_OPTION_NAMES = frozenset(f.name for f in fields(DetectOptions))
_DEFAULT_OPTIONS = DetectOptions()


@lru_cache(maxsize=64)
def _cached_options(items: tuple) -> DetectOptions:
    return DetectOptions(**{name: value for name, _, value in items})


def _make_options(options: dict) -> DetectOptions:
    """DetectOptions from keywords; validated once per distinct set of (hashable) values."""
    if not options:
        return _DEFAULT_OPTIONS
    unknown = sorted(set(options) - _OPTION_NAMES)
    if unknown:
        raise TypeError(f"detect: unknown option {unknown[0]!r} (allowed: {', '.join(sorted(_OPTION_NAMES))})")
    items = tuple(sorted((name, type(value), value) for name, value in options.items()))
    try:
        hash(items)
    except TypeError:
        return DetectOptions(**options)
    return _cached_options(items)


def _check_depth(depth, shape) -> np.ndarray | None:
    if depth is None:
        return None
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise InputError(f"depth: expected an (H, W) array in metres, got shape {depth.shape}")
    if depth.shape != tuple(shape):
        raise InputError(f"depth: size {depth.shape[1]} x {depth.shape[0]} does not match the "
                         f"rgb image's {shape[1]} x {shape[0]}")
    if depth.dtype.kind != "f":
        raise InputError(f"depth: expected floating-point metres, got dtype {depth.dtype} "
                         "(convert a 16-bit PNG with its depth scale first)")
    return depth


def ceiling_plane(depth, K, options: DetectOptions | None = None, seeds=None) -> CeilingPlane | None:
    """The ceiling plane :func:`detect` uses: fitted to ``depth`` (started from the
    disks ``seeds``, rows (u, v, radius) [pixels], that lie on the ceiling: the
    detected beacons), else the assumed flat ceiling at
    ``options.ceiling_distance_m``, else None."""
    options = options or DetectOptions()
    plane = None
    if depth is not None:
        plane = fit_ceiling_plane(depth, K, row_step=options.depth_row_step,
                                  coarse_step=options.depth_coarse_step, seeds=seeds)
    return _or_flat(plane, options)


def _or_flat(plane, options: DetectOptions) -> CeilingPlane | None:
    """``plane``, or when it is None the assumed flat ceiling of ``options`` (None without one)."""
    if plane is None and options.ceiling_distance_m is not None:
        plane = flat_ceiling(options.ceiling_distance_m)
    return plane


def detect(rgb, depth, K, *, distortion=None, **options) -> list[Detection]:
    """Find, decode and measure the beacons in one RGB-D frame.

    Parameters
    ----------
    rgb : ndarray (H, W, 3) uint8
        Colour image, RGB order. Not modified.
    depth : ndarray (H, W) float or None
        Planar depth along the optical axis [m], 0 (or non-finite) where
        invalid; None when there is no depth image. Not modified.
    K : array_like (3, 3)
        Camera intrinsics [pixels].
    distortion : sequence of 5 float or None
        The lens's Brown-Conrady coefficients ``(k1, k2, p1, p2, k3)`` in
        OpenCV's order (``Camera.distortion``). None or zeros: a pinhole
        camera. With distortion, ``u``, ``v`` and ``radii_px`` stay in the
        distorted image while ``bearing``, ``point_camera``, ``range_m`` and
        ``normal_camera`` are undistorted (see :mod:`omniloc.vision.lens`).
    **options
        Any field of :class:`DetectOptions`, e.g. ``min_saturation=0.4``,
        ``min_blob_pixels=20``, ``ceiling_distance_m=3.9``.

    Returns
    -------
    list of Detection
        One per beacon found whole in the image, in raster order of the first
        pixel of its outer ring. ``point_camera`` and ``range_m`` are None when
        neither the depth image nor ``ceiling_distance_m`` gives the ceiling;
        ``normal_camera`` is None unless the plane was fitted to depth.

    Raises
    ------
    ValueError
        For images of the wrong shape or dtype, sizes that disagree, a bad K
        or a bad option value.
    TypeError
        For an unknown option name.
    """
    opts = _make_options(options)
    lens = _lens.check_distortion(distortion)  # None: a pinhole camera
    rgb = check_rgb(rgb)
    depth = _check_depth(depth, rgb.shape[:2])
    if depth is not None and (depth < 0).any():  # as the depth readers: 0 (or non-finite) marks "no return"
        raise InputError(f"depth: must be >= 0 m (0 = invalid), got a minimum of {float(np.nanmin(depth)):g} m")
    K = check_K(K)
    frame = _frame_arrays(rgb, depth, K)
    threads = frame.has_depth and _passes.side_pays(opts.parallel)
    n, rows = _find_beacons(frame, opts, threads)
    if n == 0:
        return []
    us, vs, plane = _centres_and_plane(frame, rows, n, opts, threads)
    out = _detections(rows, n, us, vs, K, plane)
    if lens is not None:  # the same beacons, their geometry through the lens
        depth = frame.depth if frame.has_depth else None
        out = _lens.undistort_detections(out, depth, K, lens, plane, opts.depth_row_step)
    return out


class _Frame(NamedTuple):
    """One frame as the kernels take it: the images and, with depth, the pixels' normalised
    coordinates and the buffer of the depth image's block sums (empty stand-ins without depth)."""

    rgb: np.ndarray
    depth: np.ndarray
    has_depth: bool
    xs_col: np.ndarray
    xs_col32: np.ndarray
    ys_row: np.ndarray
    sums: np.ndarray


def _frame_arrays(rgb, depth, K) -> _Frame:
    """The checked images of a frame with the arrays the depth kernels need."""
    h, w = rgb.shape[:2]
    if depth is None:  # empty stand-ins: the depth tasks do nothing
        return _Frame(rgb, _NO_DEPTH, False, _NO_Y, _NO_X32, _NO_Y, _NO_SUMS)
    xs_col, xs_col32, ys_row = _pixel_coordinates(w, h, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]),
                                                  float(K[1, 2]))
    sums = np.empty(((h + BLOCK_PX - 1) // BLOCK_PX, (w + BLOCK_PX - 1) // BLOCK_PX, _blocks.BLOCK_STATS))
    return _Frame(rgb, depth_input(depth), True, xs_col, xs_col32, ys_row, sums)


def _find_beacons(frame: _Frame, opts: DetectOptions, threads: bool) -> tuple:
    """The blob pass beside the depth image's block sums (into ``frame.sums``): (number of
    decoded beacons, their BeaconRows)."""
    rgb, sums = frame.rgb, frame.sums
    rows, rows_plain, count = _beacon_buffers(max(opts.grouping.rings))
    rule = opts._kernel_rule(rgb)
    blob_args = (rgb, rule, int(opts.sample_step), int(opts.tile_px), opts._group_rules, rows_plain, count)
    if frame.has_depth:
        depth_args = (frame.depth, frame.xs_col32, frame.ys_row, int(opts.depth_row_step), BLOCK_PX, sums)
        _passes.beside(threads, _passes._beacon_pass, blob_args,
                       [(_blocks._block_sums_rows, (*depth_args, by0, by1))
                        for by0, by1 in _passes.row_shares(sums.shape[0], threads)])
    else:  # no block sums to make (so a frame without depth never compiles their kernel)
        _passes._beacon_pass(*blob_args)
    n = int(count[0])
    if n > _passes.MAX_BEACONS:  # more beacons than the buffers hold: group again with arrays of their size
        h, w = rgb.shape[:2]
        stats, _ = _labels._detect_blobs(rgb, rule, int(opts.sample_step), int(opts.tile_px))
        n, rows = _group_arrays(stats, h, w, opts.grouping, rgb, rule)
    return n, rows


def _centres_and_plane(frame: _Frame, rows, n: int, opts: DetectOptions, threads: bool) -> tuple:
    """The beacons' sub-pixel centres (lists u, v [pixels]) and the ceiling plane (or None)."""
    rgb, depth = frame.rgb, frame.depth
    u_c, v_c, radii = rows.u, rows.v, rows.radii
    u_r, v_r = u_c[:n].copy(), v_c[:n].copy()
    refine = bool(opts.refine_centre)
    plane = None
    seed_ok = False
    if frame.has_depth:
        # the beacons lie on the ceiling: their disks start the plane fit, so walls cannot pull it off
        seeds = np.empty((n, 3))
        seeds[:, 0], seeds[:, 1], seeds[:, 2] = u_c[:n], v_c[:n], radii[:n, 0]
        coef, scale, minv, seed_ok = _plane._disk_seed_kernel(depth, frame.xs_col, frame.ys_row, seeds,
                                                              MIN_SEED_PIXELS)
    if seed_ok:  # the centres beside the block fit grown from the disks' plane
        fit = []
        _passes.beside(threads and refine, _fit_blocks, (frame.sums, coef, scale, minv, fit),
                       [(_refine, (refine, rgb, n, u_c, v_c, radii, u_r, v_r))])
        coef, used, ok = fit[0]
        plane = _plane_of(coef, scale, used, ok)
    elif refine:
        _centre._refine_centres(rgb, n, u_c, v_c, radii, u_r, v_r)
    if frame.has_depth and plane is None:  # the disks gave no ceiling: a robust start over the whole image
        plane = _unseeded_fit(depth, frame.xs_col, frame.xs_col32, frame.ys_row, frame.sums, opts.depth_coarse_step)
    return u_r.tolist(), v_r.tolist(), _or_flat(plane, opts)


def _detections(rows, n: int, us: list, vs: list, K, plane) -> list[Detection]:
    """A Detection for each of the ``n`` beacons in ``rows``, centred at (us, vs), measured on ``plane``."""
    normal = plane.normal if plane is not None and plane.measured else None
    out = []
    counts, codes, areas = rows.n_members[:n].tolist(), rows.classes[:n].tolist(), rows.n_pixels[:n].tolist()
    disk_radii = rows.radii[:n].tolist()
    for i, (bearing_i, point) in enumerate(rays(us, vs, K, plane)):
        m = counts[i]
        out.append(Detection(
            code=_code(codes[i][:m]),
            u=us[i],
            v=vs[i],
            radii_px=tuple(disk_radii[i][:m]),
            bearing=bearing_i,
            point_camera=point,
            range_m=None if point is None else math.sqrt(point[0] ** 2 + point[1] ** 2 + point[2] ** 2),
            normal_camera=normal,
            n_pixels=areas[i],
        ))
    return out


def _fit_blocks(sums, coef, scale, minv, fit) -> None:
    """The block fit grown from the disks' start plane ``coef`` (spread ``scale``, inverse normal
    matrix ``minv``), appended to ``fit`` as (coef, pixels used, ok)."""
    fit.append(_plane._fit_plane_blocks(sums, coef, scale, 3.0, _SEEDED_ITERATIONS, minv, _BLOCK_TRUST, True))


def _refine(refine, rgb, n, u_c, v_c, radii, u_out, v_out) -> None:
    """The sub-pixel centres of the ``n`` beacons into ``u_out``, ``v_out`` when ``refine`` (else
    they keep what the caller put there: the blob centroids)."""
    if refine:
        _centre._refine_centres(rgb, n, u_c, v_c, radii, u_out, v_out)


_BUFFERS = threading.local()


def _beacon_buffers(max_rings: int) -> tuple:
    """This thread's output buffers of the blob pass, (BeaconRows, the same as a plain tuple for
    the kernel, count (1,)), made once per thread and ring count: ``detect`` copies what it
    needs out of them before it returns."""
    cache = getattr(_BUFFERS, "by_rings", None)
    if cache is None:
        cache = _BUFFERS.by_rings = {}
    bufs = cache.get(max_rings)
    if bufs is None:
        m = _passes.MAX_BEACONS
        rows = BeaconRows(np.empty((m, max_rings), np.int64), np.empty(m, np.int64), np.empty(m), np.empty(m),
                          np.empty((m, max_rings)), np.empty(m, np.int64), np.empty((m, max_rings), np.uint8))
        bufs = cache[max_rings] = (rows, tuple(rows), np.zeros(1, np.int64))
    return bufs
