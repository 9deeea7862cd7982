"""Robot pose (x, y, theta) from the beacons detected in one RGB-D frame.

Pipeline of :func:`estimate_pose`:

1. **Map lookup.** Detections whose code is not in the map are ignored; a code
   that appears on several map beacons, or on several detections, is ambiguous
   and resolved in step 4.
2. **Attitude.** The ceiling-plane normals the detector measured (each beacon's
   local depth-plane fit) are averaged into the world's up direction in the
   camera frame; the camera's actual roll and pitch relative to its nominal
   mount follow (:mod:`omniloc.localize.tilt`), and every bearing and 3-D point is
   rotated into the *levelled* robot frame. Without normals, the plane through
   three or more beacon points is used; without either, the nominal mount.
3. **Ranges and height.** In the levelled frame each measured beacon point's z
   is the camera-to-ceiling distance. A point whose z disagrees with the median
   (of all points and the map's ceiling height) by more than
   ``range_tolerance`` has a wrong range and is dropped. The ceiling distance
   ``h`` is the weighted mean of the rest and of the map's value. Each beacon's
   horizontal position in the robot frame is then its levelled bearing
   scaled to ``h``: the bearing is far more precise than one range.
4. **Consensus.** All beacons are aligned at once (closed-form 2-D rigid
   alignment); if a code is ambiguous or any beacon's residual exceeds
   ``outlier_threshold``, pairs of beacon-to-map correspondences propose poses
   (:mod:`omniloc.localize.association`, through a per-code index of the map,
   so the cost does not grow with the beacons out of view), the pose with most
   beacons within the threshold wins, and ties between different places are
   broken by the ``prior`` or give no fix.
   Moved beacons, wrong detections and duplicate codes drop out here.
5. **Fix**, by method, from the consistent beacons:

   ``"pose"``
       Weighted Gauss-Newton refinement of (x, y, theta) together against the
       map (per-beacon 2 x 2 information from pixel noise and the uncertainty
       of ``h``), starting from the closed-form alignment. Needs 2 beacons.
   ``"lsq"``
       Range least squares (:func:`omniloc.localize.trilateration.multilaterate`) of the
       optical centre over all beacons with a range, horizontal ranges
       ``sqrt(range**2 - h**2)`` weighted by their variance; heading from the
       bearings. Needs 3.
   ``"paper"``
       The triple of beacons with ranges with the smallest DOP, the paper's
       closed form (:func:`omniloc.localize.trilateration.trilaterate`) on their 3-D
       ranges (equal to horizontal ranges, docs/paper.md), heading from the
       triple's bearings. Needs 3.
   ``"best"`` (default)
       ``"pose"``, the most accurate in position and heading over render ->
       detect -> estimate on a grid of poses of the default corridor, with and
       without noise and an unknown camera tilt: ``python
       benchmarks/accuracy_localization.py`` prints the table for every method
       (the README's figures table quotes it).

       With a tilt and no noise the error is the detector's centroid of a disk
       seen obliquely, not the projection of its centre. The range methods come
       close only because the detector intersects each bearing with one ceiling
       plane fitted to the whole depth image; with independent per-beacon range
       noise they degrade by ``range / horizontal distance`` (tests show it).

The covariance is first order from the noise model in :class:`LocalizerConfig`
plus the uncertainty of the tilt estimate (which moves every beacon alike).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .._jit import njit
from ..geometry.numeric import median
from ..geometry.se2 import wrap_angle
from .alignment import align_kernel, refine_kernel
from .association import AMBIGUOUS, MAX_HYPOTHESES, NO_TWO, TOO_MANY, UNDECIDED, associate, map_index
from .tilt import levelling_kernel, plane_normal, up_kernel
from .trilateration import (
    MIN_FLATNESS,
    DegenerateGeometryError,
    triangle_flatness,
    dop,
    multilaterate_unchecked,
    trilaterate,
    trilateration_covariance,
)

__all__ = ["PoseFix", "LocalizerConfig", "estimate_pose", "METHODS"]

from . import METHODS  # noqa: E402  accepted values of ``method``, defined where importing is free
from ..errors import InputError, InputTypeError
from ..validate import check_number
_BEST = "pose"
_NEEDS = {"pose": 2, "lsq": 3, "paper": 3}


@dataclass(frozen=True)
class LocalizerConfig:
    """Noise model and thresholds of :func:`estimate_pose`.

    Attributes
    ----------
    pixel_std : float
        Standard deviation of a detected beacon centre [pixels] (the detector
        reaches about 0.05 px without noise, 0.15 px with ``realistic`` noise).
    range_std : float
        Standard deviation of a measured range [m].
    height_prior_std : float
        Trust in the map's ceiling height minus the camera's mount height [m].
    range_tolerance : float
        A beacon's levelled z further than this from the consensus ceiling
        distance marks its range as wrong [m].
    outlier_threshold : float
        A beacon further than this from where the pose puts it is an outlier [m];
        at least 6 standard deviations of a beacon's position is always allowed.
    max_tilt_deg : float
        Normals further than this from the nominal up direction are ignored [degrees],
        in (0, 90] (as :func:`~omniloc.localize.tilt.estimate_up`'s ``max_angle_deg``).
    tilt_std_floor_deg : float
        Smallest standard deviation assumed for the tilt estimate [degrees].
    prior_gate : float
        A tie between associations is broken by the prior only when the chosen
        pose is within this distance of it [m].

    Every field is a finite number > 0 (Python or numpy, not bool), kept as a float.
    """

    pixel_std: float = 0.15
    range_std: float = 0.002
    height_prior_std: float = 0.05
    range_tolerance: float = 0.02
    outlier_threshold: float = 0.01
    max_tilt_deg: float = 10.0
    tilt_std_floor_deg: float = 0.003
    prior_gate: float = 0.5

    def __post_init__(self):
        for name in (
            "pixel_std", "range_std", "height_prior_std", "range_tolerance",
            "outlier_threshold", "max_tilt_deg", "tilt_std_floor_deg", "prior_gate",
        ):
            # numpy scalars count as the numbers they hold (omniloc.validate)
            object.__setattr__(self, name, check_number(f"LocalizerConfig.{name}", getattr(self, name), positive=True))
        if not self.max_tilt_deg <= 90:
            raise InputError(f"LocalizerConfig.max_tilt_deg: must be in (0, 90] degrees (the largest angle of a "
                             f"ceiling normal from the nominal up direction), got {self.max_tilt_deg!r}")


_DEFAULT_CONFIG = LocalizerConfig()
_NAN3 = np.full((3, 3), np.nan)
_NAN3.setflags(write=False)


@dataclass(frozen=True, eq=False)
class PoseFix:
    """One pose estimate of the robot in the world.

    Attributes
    ----------
    ok : bool
        Whether there is a fix; when False the numbers are NaN and ``reason`` says why.
    x, y : float
        Robot position in the world [m].
    theta : float
        Heading [rad], in (-pi, pi].
    covariance : ndarray (3, 3)
        First-order covariance of (x, y, theta) [m^2, m*rad, rad^2].
    residual_m : float
        RMS residual of the beacons used [m]: horizontal position residual for
        ``"pose"``, horizontal range residual for ``"lsq"`` and ``"paper"``.
    codes_used : tuple of str
        Codes of the beacons the fix rests on, in detection order.
    method : str
        The method that made the fix (``"pose"``, ``"lsq"`` or ``"paper"``).
    reason : str
        Why there is no fix (empty when ``ok``).
    tilt_deg : tuple of float
        Estimated camera mount error (roll, pitch) [degrees] relative to the
        nominal mount, as :meth:`Camera.with_tilt` takes it; (0, 0) when nothing measured it.
    """

    ok: bool
    x: float = math.nan
    y: float = math.nan
    theta: float = math.nan
    covariance: np.ndarray = field(default_factory=lambda: _NAN3)
    residual_m: float = math.nan
    codes_used: tuple[str, ...] = ()
    method: str = ""
    reason: str = ""
    tilt_deg: tuple[float, float] = (0.0, 0.0)

    @property
    def pose(self) -> np.ndarray:
        """(x, y, theta) [m, m, rad]."""
        return np.array([self.x, self.y, self.theta])

    @property
    def std(self) -> tuple[float, float, float]:
        """Standard deviations of x, y [m] and theta [rad]."""
        d = np.sqrt(np.clip(np.diag(self.covariance), 0, None))
        return float(d[0]), float(d[1]), float(d[2])

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of ``omniloc locate --json`` (None for NaN)."""

        def num(v):
            return float(v) if v is not None and math.isfinite(v) else None

        sx, sy, st = self.std if self.ok else (math.nan,) * 3
        return {
            "ok": bool(self.ok),
            "x": num(self.x),
            "y": num(self.y),
            "theta_deg": num(math.degrees(self.theta)) if self.ok else None,
            "std_x_m": num(sx),
            "std_y_m": num(sy),
            "std_theta_deg": num(math.degrees(st)) if self.ok else None,
            "codes_used": list(self.codes_used),
            "method": self.method,
            "residual_m": num(self.residual_m),
            "reason": self.reason,
        }


def _fail(method: str, reason: str, tilt=(0.0, 0.0)) -> PoseFix:
    return PoseFix(ok=False, method=method, reason=reason, tilt_deg=tilt)


# --------------------------------------------------------------------------- per-run constants

_MAP_CACHE: list = []  # [(world, _Map)], a few entries, identity-keyed
_SETUP_CACHE: list = []  # [(world, camera, config, _Setup)], a few entries, identity-keyed


class _Map(NamedTuple):
    """The map as the localizer searches it."""

    index: dict  # code -> indices of the map beacons with that code
    xy: np.ndarray  # (m, 2) beacon positions [m]
    by_code: object  # association.MapIndex
    code_ids: dict  # code -> id in by_code


def _map_of(world) -> _Map:
    for entry in _MAP_CACHE:
        if entry[0] is world:
            return entry[1]
    index: dict[str, list[int]] = {}
    for i, b in enumerate(world.beacons):
        index.setdefault(b.code, []).append(i)
    xy = np.array([[b.x, b.y] for b in world.beacons], dtype=float).reshape(-1, 2)
    by_code, code_ids = map_index([b.code for b in world.beacons], xy)
    the_map = _Map(index, xy, by_code, code_ids)
    _MAP_CACHE.insert(0, (world, the_map))
    del _MAP_CACHE[8:]
    return the_map


class _Setup(NamedTuple):
    """What stays the same from frame to frame of one map, camera and config."""

    mount: "_Mount"
    ref_up: np.ndarray  # (3,) nominal up direction, camera frame
    cos_max: float  # cosine of config.max_tilt_deg
    ceiling: "_Ceiling"
    tilt_floor: float  # config.tilt_std_floor_deg [rad]
    tilt_unmeasured: float  # tilt std when nothing measured the attitude [rad]
    the_map: _Map


def _setup_of(world, camera, cfg) -> "_Setup":
    """The :class:`_Setup` of a checked ``world``, ``camera`` and ``cfg``, kept for the next call
    with the same three objects when all three are immutable (World, Camera and LocalizerConfig
    are frozen, their arrays read-only); ValueError for a camera that is not below the ceiling."""
    for entry in _SETUP_CACHE:
        if entry[0] is world and entry[1] is camera and entry[2] is cfg:
            return entry[3]
    from ..geometry.camera import Camera
    from ..world.model import World

    mount = _mount_of(world, camera)
    setup = _Setup(
        mount, np.array(mount.R_rc[2, :]), math.cos(math.radians(cfg.max_tilt_deg)),
        _Ceiling(mount.h0, max(cfg.range_tolerance, 3 * cfg.range_std), 1.0 / cfg.range_std**2,
                 1.0 / cfg.height_prior_std**2),
        math.radians(cfg.tilt_std_floor_deg), math.radians(cfg.max_tilt_deg) / 3, _map_of(world))
    if type(world) is World and type(camera) is Camera and type(cfg) is LocalizerConfig:
        _SETUP_CACHE.insert(0, (world, camera, cfg, setup))
        del _SETUP_CACHE[8:]
    return setup


# --------------------------------------------------------------------------- input


_NAN_ROW = (math.nan, math.nan, math.nan)


def _fields_ok(A) -> bool:
    """Bearing and pixel count finite; point, range, normal either finite or all NaN (None)."""
    fin = np.isfinite(A)
    if not (fin[:, 0:3].all() and fin[:, 10].all()):
        return False
    for a, b in ((3, 6), (6, 7), (7, 10)):
        if not (fin[:, a:b].all(axis=1) | np.isnan(A[:, a:b]).all(axis=1)).all():
            return False
    return True


def _check_fields(known) -> None:
    """Raise ValueError naming the first detection with a malformed or non-finite field."""
    for i, d in known:
        for name, v, optional in (
            ("bearing", d.bearing, False),
            ("point_camera", d.point_camera, True),
            ("normal_camera", d.normal_camera, True),
        ):
            if v is None and optional:
                continue
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                a = None
            if a is None or a.shape != (3,) or not np.isfinite(a).all():
                raise InputError(f"detections[{i}].{name}: expected 3 finite numbers, got {v!r}")
        for name, v, optional in (("range_m", d.range_m, True), ("n_pixels", d.n_pixels, False)):
            if v is None and optional:
                continue
            try:
                f = float(v)
            except (TypeError, ValueError):
                f = math.nan
            if not math.isfinite(f):
                raise InputError(f"detections[{i}].{name}: expected a finite number, got {v!r}")
    raise InputError("detections: malformed fields")  # pragma: no cover (a check above fires)


def _prior_pose(prior):
    if prior is None:
        return None
    if isinstance(prior, PoseFix):
        return prior.pose if prior.ok else None
    p = np.asarray(prior, dtype=float)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise InputError(f"prior: expected (x, y, theta) [m, m, rad] or a PoseFix, got {prior!r}")
    return p


# --------------------------------------------------------------------------- measurements

# columns of the per-detection measurement table built by _measurements
_BEARING, _POINT, _RANGE, _NORMAL, _PIXELS = slice(0, 3), slice(3, 6), 6, slice(7, 10), 10
_COLUMNS = 11


def _measurements(known) -> np.ndarray:
    """The measurement table (n, 11) of the detections ``known`` [(index, Detection)], C order, columns
    bearing (3), point [m] (3), range [m], normal (3), pixels, camera frame; NaN for a point, range or
    normal not measured. A range without a point, or a point without a range, gives the other.
    ValueError naming a bad field.
    """
    try:
        A = np.array(
            [
                (*d.bearing, *(_NAN_ROW if d.point_camera is None else d.point_camera),
                 math.nan if d.range_m is None else d.range_m,
                 *(_NAN_ROW if d.normal_camera is None else d.normal_camera), d.n_pixels)
                for _, d in known
            ],
            dtype=float,
        )
        if A.shape != (len(known), _COLUMNS):
            raise ValueError
    except (TypeError, ValueError):
        A = None
    complete = A is not None and bool(np.isfinite(A).all())  # the usual case: every field given
    if not complete and (A is None or not _fields_ok(A)):
        _check_fields(known)  # raises, naming the detection
    with np.errstate(over="ignore", under="ignore"):  # the squared length the tilt kernel divides by
        nn = np.einsum("ij,ij->i", A[:, _NORMAL], A[:, _NORMAL])
    if (nn == 0).any():  # NaN (no normal) is not 0; a length that underflows is
        k = int(np.flatnonzero(nn == 0)[0])
        raise InputError(f"detections[{known[k][0]}].normal_camera: expected a direction (3 finite numbers, "
                         f"not all 0: a unit normal) or None, got {known[k][1].normal_camera!r}")
    rng = A[:, _RANGE]
    if not (complete and (rng > 0).all()):
        given_r = ~np.isnan(rng)
        if np.any(given_r & ~(rng > 0)):
            k = int(np.flatnonzero(given_r & ~(rng > 0))[0])
            raise InputError(f"detections[{known[k][0]}].range_m: expected a finite range > 0 [m] or None, "
                             f"got {rng[k]!r}")
        bear, pts = A[:, _BEARING], A[:, _POINT]
        no_pt = np.isnan(pts[:, 0]) & given_r
        if no_pt.any():
            A[no_pt, _POINT] = bear[no_pt] / np.linalg.norm(bear[no_pt], axis=1)[:, None] * rng[no_pt, None]
        no_r = ~given_r & ~np.isnan(pts[:, 0])
        if no_r.any():
            A[no_r, _RANGE] = np.linalg.norm(pts[no_r], axis=1)
    return A


class _Levelled(NamedTuple):
    """The detections in the levelled robot frame, the attitude and the ceiling distance."""

    src: np.ndarray  # (n, 2) beacon centres in the levelled robot frame at the ceiling distance [m]
    nL: np.ndarray  # (n, 2) levelled normalised image coordinates
    good: np.ndarray  # (n,) bool: usable (looking up, range consistent)
    bad_range: np.ndarray  # (n,) bool: dropped for a wrong range
    tilt: tuple  # (roll, pitch) [deg] relative to the nominal mount
    tilt_std: float  # [rad]
    h: float  # camera-to-ceiling distance [m]
    h_std: float  # [m]


class _Ceiling(NamedTuple):
    """What the ceiling distance is checked and averaged against (inputs of :func:`_ceiling_kernel`)."""

    h0: float  # the map's camera-to-ceiling distance [m]
    tolerance: float  # largest |z - median| of a range that is kept [m]
    w_range: float  # weight of one levelled z [1/m^2]
    w_map: float  # weight of h0 [1/m^2]


class _LevelOut(NamedTuple):
    """Arrays :func:`_ceiling_kernel` fills, one row per detection."""

    src: np.ndarray  # (n, 2)
    nL: np.ndarray  # (n, 2)
    good: np.ndarray  # (n,) bool
    bad_range: np.ndarray  # (n,) bool


def _level(A: np.ndarray, setup: _Setup) -> _Levelled:
    """Attitude from the normals (or the plane through the points), levelled bearings, ceiling
    distance and the range check of the measurement table ``A``:
    :func:`omniloc.localize.tilt.up_kernel`, :func:`~omniloc.localize.tilt.levelling_kernel`,
    then :func:`_ceiling_kernel` (three kernels: one that called them would compile them again)."""
    n = A.shape[0]
    bear = np.ascontiguousarray(A[:, _BEARING])
    pts = np.ascontiguousarray(A[:, _POINT])
    nrm = np.ascontiguousarray(A[:, _NORMAL])
    has_pt = np.isfinite(A[:, _RANGE])
    has_n = np.isfinite(nrm[:, 0])
    weights = np.maximum(A[:, _PIXELS], 1.0)
    if not has_n.all():
        weights = np.where(has_n, weights, 0.0)
    ref_up, cos_max = setup.ref_up, setup.cos_max
    used = np.empty(n, dtype=np.bool_)
    n_used, up, tilt_std = up_kernel(nrm, weights, ref_up, cos_max, used)
    measured_plane = False
    if n_used == 0:
        up = ref_up
        if not has_n.any() and has_pt.sum() >= 3:
            try:
                cand = plane_normal(pts[has_pt])
                if cand @ ref_up >= cos_max:
                    up, measured_plane = np.ascontiguousarray(cand), True
            except ValueError:
                pass
    RL = np.empty((3, 3))
    roll, pitch = levelling_kernel(up, setup.mount.R_rc, RL)
    out = _LevelOut(np.empty((n, 2)), np.empty((n, 2)), np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_))
    h, h_std = _ceiling_kernel(bear, pts, has_pt, RL, setup.mount.t_rc, setup.ceiling, out)
    if n_used == 0 and not measured_plane:
        tilt = (0.0, 0.0)
        tilt_std = setup.tilt_unmeasured  # nothing measured it: as much as allowed
    else:
        tilt = (math.degrees(roll), math.degrees(pitch))
    tilt_std = max(tilt_std if math.isfinite(tilt_std) else 0.0, setup.tilt_floor)
    return _Levelled(out.src, out.nL, out.good, out.bad_range, tilt, tilt_std, h, h_std)


# --------------------------------------------------------------------------- main


def estimate_pose(detections, world, camera, method: str = "best", prior=None, config: LocalizerConfig | None = None) -> PoseFix:
    """Robot pose from one frame's beacon detections.

    Parameters
    ----------
    detections : sequence of Detection
        From :func:`omniloc.vision.detect`. Codes not in the map are ignored.
    world : World
        The map: beacon codes and positions; beacons lie on the ceiling at
        ``world.room.height`` [m].
    camera : Camera
        Intrinsics and the *nominal* mount ``T_robot_camera`` (required: a camera read
        from an intrinsics-only file gets it with :meth:`Camera.with_mount`); the actual
        tilt is measured from the ceiling normals of the detections.
    method : {"best", "pose", "lsq", "paper"}
        See the module docstring; ``"best"`` is ``"pose"``.
    prior : PoseFix or array_like (3,), optional
        Expected pose (x, y, theta) [m, m, rad], used only to choose between
        associations that the beacons alone cannot tell apart (duplicate codes).
    config : LocalizerConfig, optional
        Noise model and thresholds.

    Returns
    -------
    PoseFix
        ``ok=False`` with a ``reason`` when there is no fix (too few or
        inconsistent beacons): never an exception in the normal flow.

    Raises
    ------
    InputError (ValueError)
        For an unknown method or malformed input (a detection with a
        non-finite bearing, a zero-length normal or a range <= 0, a camera
        without a mount or above the ceiling, a bad prior).
    InputTypeError (TypeError)
        When ``detections`` is not a sequence of Detection (an element that is
        None, say) or ``world`` is no World.
    """
    cfg = _DEFAULT_CONFIG if config is None else config
    dets, name, setup = _checked(detections, world, camera, method, cfg)
    prior_pose = _prior_pose(prior)
    the_map, cam = setup.the_map, setup.mount
    if not dets:
        return _fail(name, "no beacons detected")

    # ---- gather the detections whose code is in the map, level them
    index = the_map.index
    known = [(i, d) for i, d in enumerate(dets) if d.code in index]
    if not known:
        seen = sorted({str(d.code) for d in dets})
        return _fail(name, f"none of the detected beacons ({', '.join(seen)}) is in the map")
    codes = [d.code for _, d in known]
    A = _measurements(known)
    lev = _level(A, setup)
    sig_lat = cfg.pixel_std / cam.focal * lev.h
    idx = np.flatnonzero(lev.good)
    good_codes = [codes[i] for i in idx.tolist()]
    if len(idx) < 2:
        return _fail(name, _too_few(name, good_codes, lev.bad_range), lev.tilt)

    # ---- association and consensus
    assoc = _associate(good_codes, lev.src[idx], the_map, max(cfg.outlier_threshold, 6 * sig_lat), prior_pose,
                       cfg.prior_gate)
    if isinstance(assoc, str):
        return _fail(name, assoc, lev.tilt)
    sel, mapi, pose0 = assoc
    det_i = idx[sel]

    rng = A[:, _RANGE]
    common = _Common(lev.src, lev.nL, rng, np.isfinite(rng), lev.h, lev.h_std, sig_lat, lev.tilt_std,
                     cfg.range_std, cam.t_rc, codes, lev.tilt)
    if name == "pose":
        return _fix_pose(common, det_i, mapi, the_map.xy, pose0)
    return _fix_range(common, det_i, mapi, the_map.xy, pose0, name)


class _Mount(NamedTuple):
    """The camera as the localizer uses it."""

    R_rc: np.ndarray  # (3, 3) nominal mount rotation, camera axes in the robot frame
    t_rc: np.ndarray  # (3,) optical centre in the robot frame [m]
    h0: float  # the map's camera-to-ceiling distance [m]
    focal: float  # mean focal length [px]


def _checked(detections, world, camera, method, cfg):
    """(detections as a list, the method's name, the :class:`_Setup` of world, camera and ``cfg``)
    after checking the inputs' types and values; InputTypeError or InputError naming the first bad one."""
    if isinstance(detections, (str, bytes)) or not hasattr(detections, "__iter__"):
        raise InputTypeError(f"detections: expected a sequence of Detection, got {type(detections).__name__}")
    detections = list(detections)
    bad = next((i for i, d in enumerate(detections) if not (hasattr(d, "code") and hasattr(d, "bearing"))), None)
    if bad is not None:  # an index: a bad element may itself be None
        d = detections[bad]
        raise InputTypeError(f"detections[{bad}]: expected a Detection (from detect), got {type(d).__name__} {d!r:.60}")
    if not (hasattr(world, "room") and hasattr(world, "beacons")):
        raise InputTypeError(f"world: expected an omniloc World, got {type(world).__name__}")
    if not isinstance(method, str) or method not in METHODS:
        raise InputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    name = _BEST if method == "best" else method
    return detections, name, _setup_of(world, camera, cfg)


def _mount_of(world, camera) -> _Mount:
    """The camera's :class:`_Mount` over ``world``'s ceiling; InputError when it is no Camera or
    not below the ceiling."""
    T = getattr(camera, "T_robot_camera", None)
    K = getattr(camera, "K", None)
    if K is None or not hasattr(camera, "T_robot_camera"):
        raise InputError(f"camera: expected an omniloc Camera (with K and T_robot_camera), got {type(camera).__name__}")
    if T is None:
        raise InputError(
            "camera: estimate_pose needs the camera's mount T_robot_camera, which this camera does not have "
            "(an intrinsics-only camera file); give it with Camera.with_mount, e.g. "
            "camera.with_mount(Camera.from_params(world.camera).T_robot_camera) for the world's [camera] mount"
        )
    t_rc = np.array(T[:3, 3], dtype=np.float64)
    h0 = float(world.room.height - t_rc[2])
    if not h0 > 0:
        raise InputError(
            f"camera: optical centre at {t_rc[2]:g} m is not below the ceiling (room.height = {world.room.height:g} m)"
        )
    return _Mount(np.array(T[:3, :3], dtype=np.float64), t_rc, h0, 0.5 * float(K[0, 0] + K[1, 1]))


def _too_few(name, codes_ok, bad_range) -> str:
    need = _NEEDS[name]
    msg = f"method {name!r} needs at least {need} beacons known in the map, "
    if not codes_ok:
        msg += "have none usable"
    else:
        msg += f"have {len(codes_ok)} ({', '.join(codes_ok)})"
    if bad_range.any():
        msg += f"; {int(bad_range.sum())} dropped for a wrong range"
    return msg


@dataclass
class _Common:
    src: np.ndarray
    nL: np.ndarray
    rng: np.ndarray
    has_pt: np.ndarray
    h: float
    h_std: float
    sig_lat: float
    tilt_std: float
    range_std: float
    t_rc: np.ndarray
    codes: list
    tilt: tuple


# --------------------------------------------------------------------------- association


def _associate(codes, src, the_map: _Map, thr, prior, gate):
    """Inlier detections, their map beacons and a first pose; or a reason string.

    Returns ``(sel, mapi, pose)`` with ``sel`` indices into ``codes``/``src`` and
    ``mapi`` the map index of each.
    """
    index = the_map.index
    n = len(codes)
    firsts = [index[c] for c in codes]
    unique = all(len(f) == 1 for f in firsts) and len(set(codes)) == n
    if unique:
        mapi = np.array([f[0] for f in firsts])
        pose = np.empty(3)
        spread, scale2, r_max = _align_all_kernel(src, the_map.xy[mapi], np.ones(n), pose)
        if not spread > 1e-24 * scale2:
            return "the beacons' image positions coincide"
        if r_max <= thr:
            return np.arange(n), mapi, pose
        if n == 2:
            return (
                f"the two visible beacons ({codes[0]}, {codes[1]}) disagree with the map by "
                f"{r_max * 2:.3f} m; cannot tell which is wrong"
            )
    det_code = np.array([the_map.code_ids[c] for c in codes], dtype=np.int64)
    found = associate(src, det_code, the_map.by_code, thr, prior, gate)
    listed = ", ".join(codes)
    if found.status == TOO_MANY:
        return f"ambiguous association of beacons ({listed}): more than {MAX_HYPOTHESES} poses fit; give a prior"
    if found.status == NO_TWO:
        return f"no two of the {n} beacons ({listed}) agree with the map"
    if found.status == AMBIGUOUS:
        return (f"ambiguous association of beacons ({listed}): {found.places} different poses "
                f"fit {found.best} of them equally well; give a prior")
    if found.status == UNDECIDED:
        return f"ambiguous association of beacons ({listed}); the prior does not decide it"
    return found.sel, found.mapi, found.pose


@njit(keep_gil=True)
def _align_all_kernel(s, q, w, pose):
    """:func:`omniloc.localize.alignment.align_kernel` of the points ``s`` (n, 2) onto ``q`` with
    weights ``w`` (n,) into ``pose`` (x, y, theta) [m, m, rad]; returns (spread [m^2], its scale,
    the largest residual ``|R(theta) s_i + t - q_i|`` [m]). The points coincide when
    spread <= 1e-24 * scale."""
    x, y, th, spread, scale2 = align_kernel(s, q, w)
    pose[0], pose[1], pose[2] = x, y, th
    c = math.cos(th)
    sn = math.sin(th)
    r_max = 0.0
    for i in range(s.shape[0]):
        dx = x + c * s[i, 0] - sn * s[i, 1] - q[i, 0]
        dy = y + sn * s[i, 0] + c * s[i, 1] - q[i, 1]
        r_max = max(r_max, math.sqrt(dx * dx + dy * dy))
    return spread, scale2, r_max


# --------------------------------------------------------------------------- fixes


def _tilt_cov(cov, cm):
    """``cov`` (3, 3) plus, in place, the common shift of every beacon that the tilt uncertainty causes."""
    v = (cm.tilt_std * cm.h) ** 2
    cov[0, 0] += v
    cov[1, 1] += v
    return cov


def _fix_pose(cm, det_i, mapi, map_xy, pose0):
    s = np.ascontiguousarray(cm.src[det_i])
    q = np.ascontiguousarray(map_xy[mapi])
    nl = np.ascontiguousarray(cm.nL[det_i])
    pose = np.array(pose0, dtype=np.float64)
    cov = np.empty((3, 3))
    e = np.empty_like(s)
    it = _pose_refine_kernel(s, q, nl, cm.sig_lat**2, cm.h_std**2, pose, 5, cov, e)
    if it < 0:
        return _fail("pose", "the beacons' geometry gives no unique pose", cm.tilt)
    resid = float(np.sqrt((e**2).sum() / len(s)))
    return PoseFix(
        ok=True,
        x=float(pose[0]),
        y=float(pose[1]),
        theta=wrap_angle(pose[2]),
        covariance=_tilt_cov(cov, cm),
        residual_m=resid,
        codes_used=tuple([cm.codes[i] for i in det_i.tolist()]),
        method="pose",
        tilt_deg=cm.tilt,
    )


@njit(keep_gil=True)
def _pose_refine_kernel(s, q, nl, var_lat, var_h, pose, max_iter, cov, e):
    """Per-beacon information ``inv(var_lat I + var_h nl nl')`` (robot frame), then Gauss-Newton."""
    n = s.shape[0]
    L = np.empty((n, 2, 2))
    for i in range(n):
        a = var_lat + var_h * nl[i, 0] * nl[i, 0]
        b = var_h * nl[i, 0] * nl[i, 1]
        d = var_lat + var_h * nl[i, 1] * nl[i, 1]
        det = a * d - b * b
        L[i, 0, 0] = d / det
        L[i, 0, 1] = -b / det
        L[i, 1, 0] = -b / det
        L[i, 1, 1] = a / det
    return refine_kernel(s, q, L, pose, max_iter, cov, e)


def _heading_at(m, q):
    """Heading [rad] that best turns robot-frame directions ``m`` onto world directions ``q``, and its gradient wrt the centre."""
    S = float((m * q).sum())
    X = float((m[:, 0] * q[:, 1] - m[:, 1] * q[:, 0]).sum())
    th = math.atan2(X, S)
    dX = np.array([m[:, 1].sum(), -m[:, 0].sum()])
    dS = -m.sum(axis=0)
    grad = (S * dX - X * dS) / (S * S + X * X)
    return th, grad


def _fix_range(cm, det_i, mapi, map_xy, pose0, name):
    """The ``"lsq"`` or ``"paper"`` fix: the optical centre from ranges, the heading from bearings."""
    with_r = cm.has_pt[det_i]
    ri = det_i[with_r]
    rj = mapi[with_r]
    need = 3
    if len(ri) < need:
        return _fail(
            name,
            f"method {name!r} needs ranges to at least {need} consistent beacons, have {len(ri)}"
            + (f" ({', '.join(cm.codes[i] for i in ri)})" if len(ri) else ""),
            cm.tilt,
        )
    R = cm.rng[ri]
    Q = map_xy[rj]
    d = np.sqrt(np.maximum(R**2 - cm.h**2, 0.0))  # horizontal ranges [m]
    try:
        if name == "paper":
            use = _best_triple(Q, _centre_of(pose0, cm.t_rc[:2]), cm.h)
            cam = trilaterate(Q[use], R[use])
            cov_c = trilateration_covariance(Q[use], R[use], cm.range_std)
            head_i, qh, used_i = ri[use], Q[use], ri[use]
            rr = np.hypot(*(Q[use] - cam).T) - d[use]
        else:
            sig = cm.range_std * R / np.maximum(d, 0.05 * cm.h)  # std of the horizontal range
            w = 1.0 / sig**2
            cam, cov_c = multilaterate_unchecked(Q, d, w / w.max(), sig)
            head_i, qh, used_i = det_i, map_xy[mapi], ri
            rr = np.hypot(*(Q - cam).T) - d
    except DegenerateGeometryError:
        return _fail(name, "the beacons with ranges are collinear", cm.tilt)
    if not np.all(np.isfinite(cam)):
        return _fail(name, "the range solution is not finite", cm.tilt)
    xy, th, cov3 = _robot_pose(cm, cam, cov_c, cm.src[head_i], qh)
    return PoseFix(
        ok=True,
        x=float(xy[0]),
        y=float(xy[1]),
        theta=wrap_angle(th),
        covariance=cov3,  # ranges do not depend on the tilt
        residual_m=float(np.sqrt((rr**2).mean())),
        codes_used=tuple(cm.codes[i] for i in sorted(used_i)),
        method=name,
        tilt_deg=cm.tilt,
    )


def _centre_of(pose, off):
    """World position (2,) [m] of the point at robot-frame offset ``off`` (2,) for robot pose (x, y, theta)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return pose[:2] + np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])


def _best_triple(Q, cam0, h):
    """Indices (3,) of the three anchors Q (n, 2) [m] with the smallest DOP seen from ``cam0`` (the first three when n == 3)."""
    if len(Q) == 3:
        return np.arange(3)
    triples = np.array(list(itertools.combinations(range(len(Q)), 3)))
    anchors3 = np.concatenate([Q[triples], np.full(triples.shape + (1,), h)], axis=-1)
    ok = triangle_flatness(Q[triples]) >= MIN_FLATNESS
    dops = np.where(ok, dop(anchors3, np.append(cam0, 0.0)[None, :]), np.inf)
    return triples[int(np.argmin(dops))]


def _robot_pose(cm, cam, cov_c, src, q):
    """Robot (x, y) [m], heading [rad] and covariance (3, 3) from the optical centre ``cam`` (2,)
    with covariance ``cov_c`` and the beacons' levelled positions ``src`` matched to map points ``q``."""
    off = cm.t_rc[:2]
    th, grad = _heading_at(src - off, q - cam)
    var_th = cm.sig_lat**2 / float(((q - cam) ** 2).sum()) + float(grad @ cov_c @ grad)
    c, s = math.cos(th), math.sin(th)
    xy = cam - np.array([c * off[0] - s * off[1], s * off[0] + c * off[1]])
    # covariance of (x, y, theta): (cam, theta) -> robot
    cov3 = np.zeros((3, 3))
    cov3[:2, :2] = cov_c
    cov3[:2, 2] = cov3[2, :2] = cov_c @ grad
    cov3[2, 2] = var_th
    Jr = np.eye(3)
    Jr[:2, 2] = [s * off[0] + c * off[1], -(c * off[0] - s * off[1])]
    return xy, th, Jr @ cov3 @ Jr.T


@njit(keep_gil=True)
def _ceiling_kernel(bear, pts, has_pt, RL, t_rc, ceiling, out):
    """Levelled bearings, the ceiling distance and the range check, in one pass.

    A detection is usable (``out.good``) when its levelled bearing points up
    (z > 0.05 of its length); its levelled z is its camera-to-ceiling distance.
    A range whose z is further than ``ceiling.tolerance`` from the median of
    the usable z and ``ceiling.h0`` is wrong (``out.bad_range``, not usable).
    The distance ``h`` is the weighted mean of the kept z and ``h0``;
    ``out.src`` is each levelled bearing scaled to ``h`` plus the mount offset.
    Returns (h [m], its std [m]).
    """
    n = bear.shape[0]
    good, bad_range, nL, src = out.good, out.bad_range, out.nL, out.src
    zL = np.empty(n)
    m = 0
    zs = np.empty(n + 1)
    for i in range(n):
        bx = RL[0, 0] * bear[i, 0] + RL[0, 1] * bear[i, 1] + RL[0, 2] * bear[i, 2]
        by = RL[1, 0] * bear[i, 0] + RL[1, 1] * bear[i, 1] + RL[1, 2] * bear[i, 2]
        bz = RL[2, 0] * bear[i, 0] + RL[2, 1] * bear[i, 1] + RL[2, 2] * bear[i, 2]
        bn = math.sqrt(bx * bx + by * by + bz * bz)
        good[i] = bz > 0.05 * bn
        if good[i]:
            nL[i, 0] = bx / bz
            nL[i, 1] = by / bz
        else:
            nL[i, 0] = 0.0
            nL[i, 1] = 0.0
        zL[i] = RL[2, 0] * pts[i, 0] + RL[2, 1] * pts[i, 1] + RL[2, 2] * pts[i, 2]
        if has_pt[i] and good[i]:
            zs[m] = zL[i]
            m += 1
    zs[m] = ceiling.h0
    med = median(zs, m + 1)
    num = ceiling.w_map * ceiling.h0
    den = ceiling.w_map
    for i in range(n):
        bad_range[i] = has_pt[i] and abs(zL[i] - med) > ceiling.tolerance
        if bad_range[i]:
            good[i] = False
        elif has_pt[i] and good[i]:
            num += ceiling.w_range * zL[i]
            den += ceiling.w_range
    h = num / den
    for i in range(n):
        src[i, 0] = h * nL[i, 0] + t_rc[0]
        src[i, 1] = h * nL[i, 1] + t_rc[1]
    return h, 1.0 / math.sqrt(den)
