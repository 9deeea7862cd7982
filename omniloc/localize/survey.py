"""Beacon map from the robot's own frames: a bundle adjustment over all frames and beacons.

:func:`survey` takes the beacon detections of many frames, taken at unknown
poses as the robot drives around, and a *nominal* map (the design or a
tape-measured one, off by centimetres), and estimates

- every beacon's (x, y) on the ceiling,
- the ceiling height,
- optionally the camera's mount tilt (roll, pitch),
- and every frame's robot pose (x, y, theta) on the way,

by one joint least-squares fit (:func:`scipy.optimize.least_squares`, trust
region, a robust loss, and an analytic sparse Jacobian whose pattern
:func:`_sparsity` gives, the ``jac_sparsity`` a finite-difference fit would
use; the tests check one against the other) of what the detector measured:
each beacon's bearing (as normalised image coordinates, weighted in pixels),
its range, and, when the tilt is estimated, the ceiling normal of each frame.

Steps:

1. **Initial poses.** Each frame is localized against the nominal map with
   :func:`omniloc.localize.estimate.estimate_pose`, its outlier threshold
   widened to the nominal map's stated error (at least 50 mm); frames without
   a fix are left out.
2. **Association.** Codes may repeat, so each detection is projected onto the
   ceiling from its frame's initial pose and given to the nearest nominal beacon
   with its code within ``gate_m``.
3. **Bundle adjustment** of poses, beacons, ceiling height (and tilt). A beacon
   seen in fewer than ``min_views`` frames is not estimated (it keeps its
   nominal position and is reported). The solution is defined up to a rigid
   motion of the floor plane (the gauge); during the fit it is held by the
   solved beacons' centroid and mean orientation matching the nominal map's.
4. **Gauge.** The result is expressed in the nominal map's frame by a robust
   rigid alignment onto the nominal positions that leaves out the beacons that
   moved; with anchors (``{index: (x, y)}``) it is instead put where the
   anchors say (one anchor: its position, the orientation from the nominal
   map; two or more: their least-squares rigid fit).
5. **Report.** Per-beacon standard deviations (first order, from the Jacobian
   at the solution with the loss's weights and the a-posteriori variance
   factor, relative to the gauge), RMS residuals, beacons never or rarely
   seen, and beacons that moved: further from their nominal position than
   ``moved_sigma`` combined standard deviations (survey and the nominal map's
   ``nominal_std_m``) and than ``moved_min_m``.

The camera's height above the floor is taken as known (the robot's mount
height), so the ranges fix the scale and the ceiling height.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from ..errors import InputError, InputTypeError
from ..geometry.camera import Camera, rotation_x, rotation_y
from ..geometry.se2 import apply, wrap_angle
from ..validate import check_number
from ..world.model import World

__all__ = ["SurveyConfig", "Survey", "SurveyError", "survey", "LOSSES"]

#: Robust losses :func:`scipy.optimize.least_squares` offers.
LOSSES = ("linear", "huber", "soft_l1", "cauchy", "arctan")


class SurveyError(InputError):
    """The frames cannot give a survey (no usable frame, a bad anchor, bad settings)."""


@dataclass(frozen=True)
class SurveyConfig:
    """Noise model, thresholds and options of :func:`survey`.

    Attributes
    ----------
    pixel_std : float
        Standard deviation of a detected beacon centre [pixels].
    range_std : float
        Standard deviation of a measured range [m].
    normal_std_deg : float
        Standard deviation of a frame's mean ceiling normal [degrees] (used
        with ``estimate_tilt``).
    nominal_std_m : float
        How far off the nominal map is believed to be, per beacon and axis [m]
        (a tape-measured map: 0.01-0.03). Sets the first localization's outlier
        threshold and, with the survey's own uncertainty, the moved test.
    gate_m : float
        A detection belongs to the nearest nominal beacon with its code no
        further than this from where the frame's first pose puts it [m].
    estimate_tilt : bool
        Also estimate the camera's mount tilt (roll, pitch) (default). Without
        it an unknown tilt of a degree or two biases the map by millimetres:
        the ceiling is seen at other angles than the model assumes.
    loss : str
        Robust loss (one of :data:`LOSSES`), on residuals in standard deviations.
    loss_scale : float
        Residual [standard deviations] where the robust loss starts to bend.
    min_views : int
        Beacons seen in fewer frames are not estimated.
    moved_sigma : float
        A beacon moved when further from its nominal position than this many
        combined standard deviations ...
    moved_min_m : float
        ... and than this distance [m].
    """

    pixel_std: float = 0.15
    range_std: float = 0.002
    normal_std_deg: float = 0.3
    nominal_std_m: float = 0.02
    gate_m: float = 0.5
    estimate_tilt: bool = True
    loss: str = "soft_l1"
    loss_scale: float = 3.0
    min_views: int = 5
    moved_sigma: float = 5.0
    moved_min_m: float = 0.010

    def __post_init__(self):
        for name in ("pixel_std", "range_std", "normal_std_deg", "nominal_std_m", "gate_m", "loss_scale",
                     "moved_sigma", "moved_min_m"):
            try:  # numpy scalars count as the numbers they hold (omniloc.validate); kept as floats
                object.__setattr__(self, name, check_number(f"SurveyConfig.{name}", getattr(self, name), positive=True))
            except InputTypeError:
                raise
            except InputError as exc:
                raise SurveyError(str(exc)) from None
        if self.loss not in LOSSES:
            raise SurveyError(f"SurveyConfig.loss: expected one of {', '.join(LOSSES)}, got {self.loss!r}")
        if isinstance(self.min_views, (bool, np.bool_)) or not isinstance(self.min_views, (int, np.integer)) \
                or self.min_views < 1:
            raise SurveyError(f"SurveyConfig.min_views: expected an integer >= 1, got {self.min_views!r}")
        object.__setattr__(self, "min_views", int(self.min_views))
        if not isinstance(self.estimate_tilt, (bool, np.bool_)):
            raise SurveyError(f"SurveyConfig.estimate_tilt: expected True or False, got {self.estimate_tilt!r}")
        object.__setattr__(self, "estimate_tilt", bool(self.estimate_tilt))


@dataclass(frozen=True, eq=False)
class Survey:
    """The result of :func:`survey`. Beacon arrays follow the nominal map's order.

    Attributes
    ----------
    world : World
        The surveyed world: the nominal one with the surveyed beacon positions,
        ceiling height and (when estimated) camera tilt.
    nominal : World
        The nominal map the survey started from.
    xy : ndarray (N, 2)
        Surveyed beacon positions [m] (nominal for beacons not estimated).
    std : ndarray (N, 2)
        Their standard deviations along x, y [m]; NaN where not estimated.
    views : ndarray of int (N,)
        Frames in which each beacon was associated.
    estimated : ndarray of bool (N,)
        Beacons seen in at least ``min_views`` frames, so estimated.
    moved : tuple of int
        Indices of the beacons that moved from their nominal position.
    ceiling_height, ceiling_height_std : float
        Surveyed ceiling height and its standard deviation [m].
    tilt_deg, tilt_std_deg : tuple of float
        Camera mount tilt (roll, pitch) [degrees] and its standard deviations
        (NaN when not estimated; ``tilt_deg`` is then the nominal one).
    poses : ndarray (F, 3)
        Robot pose of every frame (x [m], y [m], theta [rad]); NaN for frames left out.
    rms_pixel, rms_range_m : float
        RMS residual of the bearings [pixels] and of the ranges [m].
    outliers : int
        Measurements whose residual exceeds 5 standard deviations.
    frames_used : int
        Frames in the fit; the others had no fix against the nominal map.
    unmatched : int
        Detections that matched no nominal beacon within ``gate_m``.
    observations : int
        Beacon detections in the fit.
    config : SurveyConfig
    anchors : dict
        The anchors the result was put on, ``{index: (x, y)}``.
    wall_time_s : float
        Time the survey took [s].
    """

    world: World
    nominal: World
    xy: np.ndarray
    std: np.ndarray
    views: np.ndarray
    estimated: np.ndarray
    moved: tuple
    ceiling_height: float
    ceiling_height_std: float
    tilt_deg: tuple
    tilt_std_deg: tuple
    poses: np.ndarray
    rms_pixel: float
    rms_range_m: float
    outliers: int
    frames_used: int
    unmatched: int
    observations: int
    config: SurveyConfig
    anchors: dict = field(default_factory=dict)
    wall_time_s: float = math.nan

    @property
    def unseen(self) -> tuple:
        """Indices of the beacons no frame saw."""
        return tuple(int(i) for i in np.flatnonzero(self.views == 0))

    @property
    def rarely_seen(self) -> tuple:
        """Indices of the beacons seen, but in fewer than ``min_views`` frames (not estimated)."""
        return tuple(int(i) for i in np.flatnonzero((self.views > 0) & ~self.estimated))

    @property
    def shift_m(self) -> np.ndarray:
        """(N,) distance of each surveyed position from the nominal one [m]."""
        nom = np.array([[b.x, b.y] for b in self.nominal.beacons])
        return np.hypot(*(self.xy - nom).T)

    def to_dict(self) -> dict:
        """JSON-ready summary and per-beacon table (None for NaN)."""

        def num(v):
            return float(v) if math.isfinite(v) else None

        return {
            "frames": int(len(self.poses)),
            "frames_used": self.frames_used,
            "observations": self.observations,
            "unmatched_detections": self.unmatched,
            "rms_residual_px": num(self.rms_pixel),
            "rms_range_residual_m": num(self.rms_range_m),
            "outliers": self.outliers,
            "ceiling_height_m": num(self.ceiling_height),
            "ceiling_height_std_m": num(self.ceiling_height_std),
            "tilt_deg": [num(t) for t in self.tilt_deg],
            "tilt_std_deg": [num(t) for t in self.tilt_std_deg],
            "unseen": list(self.unseen),
            "rarely_seen": list(self.rarely_seen),
            "moved": list(self.moved),
            "anchors": {str(k): list(v) for k, v in self.anchors.items()},
            "wall_time_s": num(self.wall_time_s),
            "beacons": [
                {"index": i, "code": b.code, "x": float(self.xy[i, 0]), "y": float(self.xy[i, 1]),
                 "std_x_m": num(self.std[i, 0]), "std_y_m": num(self.std[i, 1]), "views": int(self.views[i]),
                 "shift_m": float(self.shift_m[i]), "moved": i in self.moved}
                for i, b in enumerate(self.nominal.beacons)
            ],
        }


# --------------------------------------------------------------------------- problem


@dataclass(frozen=True, eq=False)
class _Problem:
    """The measurements, flattened: one row per (frame, beacon) observation."""

    frame: np.ndarray  # (K,) index into the fitted frames
    beacon: np.ndarray  # (K,) index into the estimated beacons
    uv: np.ndarray  # (K, 2) measured normalised image coordinates
    rng: np.ndarray  # (Kr,) measured ranges [m]
    has_rng: np.ndarray  # (K,) bool
    normals: np.ndarray  # (Fn, 3) mean ceiling normal of frames that have one
    n_frames: int
    n_beacons: int
    nominal_xy: np.ndarray  # (M, 2) of the estimated beacons
    R_rc0: np.ndarray
    t_rc: np.ndarray
    focal: float
    tilt: bool
    w: tuple  # 1/pixel_std, 1/range_std, 1/normal_std [rad]


def _unpack(p, pb: _Problem):
    F, M = pb.n_frames, pb.n_beacons
    poses = p[: 3 * F].reshape(F, 3)
    bxy = p[3 * F : 3 * F + 2 * M].reshape(M, 2)
    H = p[3 * F + 2 * M]
    tilt = p[3 * F + 2 * M + 1 :] if pb.tilt else np.zeros(2)
    return poses, bxy, H, tilt


def _R_rc(pb: _Problem, tilt) -> np.ndarray:
    return rotation_x(tilt[0]) @ rotation_y(tilt[1]) @ pb.R_rc0 if pb.tilt else pb.R_rc0


_GAUGE_W = 1e4  # gauge rows: 0.1 mm of centroid shift weighs as one standard deviation


def _residuals(p, pb: _Problem) -> np.ndarray:
    """Every residual in standard deviations: bearings (2 per observation), ranges, normals, gauge (3)."""
    poses, bxy, H, tilt = _unpack(p, pb)
    R = _R_rc(pb, tilt)
    x, y, th = poses[pb.frame].T
    dx = bxy[pb.beacon, 0] - x
    dy = bxy[pb.beacon, 1] - y
    c, s = np.cos(th), np.sin(th)
    pr = np.stack([c * dx + s * dy - pb.t_rc[0], -s * dx + c * dy - pb.t_rc[1], np.full_like(dx, H - pb.t_rc[2])],
                  axis=1)
    pc = pr @ R  # camera frame: R_rc^T p for each row
    uv = pc[:, :2] / pc[:, 2:3]
    parts = [((uv - pb.uv) * (pb.focal * pb.w[0])).ravel()]
    parts.append((np.linalg.norm(pc[pb.has_rng], axis=1) - pb.rng) * pb.w[1])
    if pb.tilt and len(pb.normals):
        up = R[2, :]  # world (and robot) up in the camera frame, for a level robot
        parts.append(((pb.normals[:, :2] - up[:2]) * pb.w[2]).ravel())
    cb, cn = bxy.mean(axis=0), pb.nominal_xy.mean(axis=0)
    a, b = pb.nominal_xy - cn, bxy - cb
    turn = float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()) / max(float((a * a).sum()), 1e-12)
    parts.append(np.array([*(cb - cn), turn * 1.0]) * _GAUGE_W)
    return np.concatenate(parts)


def _d_rotation(angle: float, axis: str) -> np.ndarray:
    """Derivative of :func:`rotation_x` / :func:`rotation_y` with respect to the angle."""
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[0.0, 0.0, 0.0], [0.0, -s, -c], [0.0, c, -s]])
    return np.array([[-s, 0.0, c], [0.0, 0.0, 0.0], [-c, 0.0, -s]])


def _jacobian(p, pb: _Problem):
    """The Jacobian of :func:`_residuals`, analytic, as a sparse CSR matrix of the pattern of :func:`_sparsity`."""
    from scipy.sparse import coo_matrix

    poses, bxy, H, tilt = _unpack(p, pb)
    F, M, K = pb.n_frames, pb.n_beacons, len(pb.frame)
    R = _R_rc(pb, tilt)
    x, y, th = poses[pb.frame].T
    dx, dy = bxy[pb.beacon, 0] - x, bxy[pb.beacon, 1] - y
    c, s = np.cos(th), np.sin(th)
    pr = np.stack([c * dx + s * dy - pb.t_rc[0], -s * dx + c * dy - pb.t_rc[1], np.full_like(dx, H - pb.t_rc[2])],
                  axis=1)
    pc = pr @ R
    zero, one = np.zeros(K), np.ones(K)
    # d pr / d (x, y, theta, X, Y, H): (K, 3) each
    dpr = [np.stack([-c, s, zero], 1), np.stack([-s, -c, zero], 1),
           np.stack([pr[:, 1] + pb.t_rc[1], -(pr[:, 0] + pb.t_rc[0]), zero], 1),
           np.stack([c, -s, zero], 1), np.stack([s, c, zero], 1), np.stack([zero, zero, one], 1)]
    dpc = [d @ R for d in dpr]
    cols = [3 * pb.frame, 3 * pb.frame + 1, 3 * pb.frame + 2, 3 * F + 2 * pb.beacon, 3 * F + 2 * pb.beacon + 1,
            np.full(K, 3 * F + 2 * M)]
    if pb.tilt:
        Rx, Ry = rotation_x(tilt[0]), rotation_y(tilt[1])
        dR = [_d_rotation(tilt[0], "x") @ Ry @ pb.R_rc0, Rx @ _d_rotation(tilt[1], "y") @ pb.R_rc0]
        dpc += [pr @ d for d in dR]
        dpr += [np.zeros((K, 3))] * 2
        cols += [np.full(K, 3 * F + 2 * M + 1), np.full(K, 3 * F + 2 * M + 2)]
    z = pc[:, 2]
    g_pix = pb.focal * pb.w[0]
    kr = np.flatnonzero(pb.has_rng)
    rn = np.linalg.norm(pr[kr], axis=1)
    rows_i, cols_i, vals = [], [], []
    for d_c, d_r, col in zip(dpc, dpr, cols):
        for axis in (0, 1):  # bearings
            rows_i.append(2 * np.arange(K) + axis)
            cols_i.append(col)
            vals.append(g_pix * (d_c[:, axis] - pc[:, axis] / z * d_c[:, 2]) / z)
        rows_i.append(2 * K + np.arange(len(kr)))  # ranges (a rotation keeps them)
        cols_i.append(col[kr])
        vals.append(pb.w[1] * (pr[kr] * d_r[kr]).sum(axis=1) / rn)
    r0 = 2 * K + len(kr)
    n_norm = len(pb.normals) if pb.tilt else 0
    if n_norm:
        for t, d in enumerate(dR):
            for axis in (0, 1):
                rows_i.append(r0 + 2 * np.arange(n_norm) + axis)
                cols_i.append(np.full(n_norm, 3 * F + 2 * M + 1 + t))
                vals.append(np.full(n_norm, -pb.w[2] * d[2, axis]))
    g0 = r0 + 2 * n_norm
    a = pb.nominal_xy - pb.nominal_xy.mean(axis=0)
    A = max(float((a * a).sum()), 1e-12)
    bx, by = 3 * F + 2 * np.arange(M), 3 * F + 2 * np.arange(M) + 1
    rows_i += [np.full(M, g0), np.full(M, g0 + 1), np.full(M, g0 + 2), np.full(M, g0 + 2)]
    cols_i += [bx, by, bx, by]
    vals += [np.full(M, _GAUGE_W / M), np.full(M, _GAUGE_W / M), -_GAUGE_W * a[:, 1] / A, _GAUGE_W * a[:, 0] / A]
    n_par = len(p)
    J = coo_matrix((np.concatenate(vals), (np.concatenate(rows_i), np.concatenate(cols_i))),
                   shape=(g0 + 3, n_par))
    return J.tocsr()


def _sparsity(pb: _Problem):
    """Which parameters each residual depends on (the ``jac_sparsity`` of the fit)."""
    from scipy.sparse import lil_matrix

    F, M, K = pb.n_frames, pb.n_beacons, len(pb.frame)
    n_par = 3 * F + 2 * M + 1 + (2 if pb.tilt else 0)
    kr = np.flatnonzero(pb.has_rng)
    n_norm = 2 * len(pb.normals) if pb.tilt else 0
    n_res = 2 * K + len(kr) + n_norm + 3
    S = lil_matrix((n_res, n_par), dtype=np.int8)
    hcol, tcols = 3 * F + 2 * M, list(range(3 * F + 2 * M + 1, n_par))
    rows_obs = [np.arange(K) * 2, np.arange(K) * 2 + 1, 2 * K + np.arange(len(kr))]
    obs_of = [np.arange(K), np.arange(K), kr]
    for rows, k in zip(rows_obs, obs_of):
        for j in range(3):
            S[rows, 3 * pb.frame[k] + j] = 1
        for j in range(2):
            S[rows, 3 * F + 2 * pb.beacon[k] + j] = 1
        S[rows, hcol] = 1
        for col in tcols:
            S[rows, col] = 1
    r0 = 2 * K + len(kr)
    for col in tcols:
        S[r0 : r0 + n_norm, col] = 1
    S[r0 + n_norm :, 3 * F : 3 * F + 2 * M] = 1
    return S.tocsr()


# --------------------------------------------------------------------------- steps


def _check_inputs(frames, nominal, camera, anchors):
    if not isinstance(nominal, World):
        raise SurveyError(f"nominal: expected a World, got {type(nominal).__name__}")
    if camera is None:
        camera = Camera.from_params(nominal.camera)
    elif not isinstance(camera, Camera):
        raise SurveyError(f"camera: expected an omniloc Camera, got {type(camera).__name__}")
    try:
        frames = [list(f) for f in frames]
    except TypeError:
        raise SurveyError("frames: expected a sequence of per-frame detection lists") from None
    if not frames:
        raise SurveyError("frames: no frames given; a survey needs frames from many poses")
    checked = {}
    for key, value in dict(anchors or {}).items():
        if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or not 0 <= key < len(nominal.beacons):
            raise SurveyError(f"anchor {key!r}: expected a beacon index in 0..{len(nominal.beacons) - 1}")
        try:
            xy = tuple(float(v) for v in value)
        except (TypeError, ValueError):
            xy = ()
        if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
            raise SurveyError(f"anchor {key}: expected (x, y) in metres, got {value!r}")
        checked[int(key)] = xy
    return frames, camera, checked


_FIRST_POSE_THRESHOLD_M = 0.05


def _initial_poses(frames, nominal, camera, cfg):
    """Each frame's pose against the nominal map (None without a fix) and the median tilt of the fixes."""
    from .estimate import LocalizerConfig, estimate_pose

    # generous: a frame's first pose only has to be good enough to associate its detections
    loc = LocalizerConfig(outlier_threshold=max(_FIRST_POSE_THRESHOLD_M, 5 * math.sqrt(2) * cfg.nominal_std_m))
    poses, tilts, prior = [], [], None
    for dets in frames:
        fix = estimate_pose(dets, nominal, camera, prior=prior, config=loc) if dets else None
        if fix is not None and fix.ok:
            poses.append(fix.pose)
            tilts.append(fix.tilt_deg)
            prior = fix
        else:
            poses.append(None)
    tilt = tuple(np.median(np.array(tilts), axis=0)) if tilts else (0.0, 0.0)
    return poses, tilt


def _associate(frames, poses, nominal, camera, tilt_deg, gate):
    """Observations (frame, nominal beacon, detection) by nearest same-code nominal beacon; unmatched count."""
    T = camera.with_tilt(tilt_deg).T_robot_camera if any(tilt_deg) else camera.T_robot_camera
    R, t = T[:3, :3], T[:3, 3]
    H = nominal.room.height
    by_code: dict[str, list[int]] = {}
    for i, b in enumerate(nominal.beacons):
        by_code.setdefault(b.code, []).append(i)
    nxy = np.array([[b.x, b.y] for b in nominal.beacons])
    obs, unmatched = [], 0
    for f, (dets, pose) in enumerate(zip(frames, poses)):
        if pose is None:
            continue
        c, s = math.cos(pose[2]), math.sin(pose[2])
        best: dict[int, tuple[float, object]] = {}
        for d in dets:
            cand = by_code.get(d.code)
            br = R @ np.asarray(d.bearing, dtype=float)
            if not cand or br[2] <= 0.05 * np.linalg.norm(br):
                unmatched += 1
                continue
            pr = t + (H - t[2]) / br[2] * br
            w = pose[:2] + np.array([c * pr[0] - s * pr[1], s * pr[0] + c * pr[1]])
            dist = np.hypot(*(nxy[cand] - w).T)
            k = int(np.argmin(dist))
            if dist[k] > gate:
                unmatched += 1
                continue
            j = cand[k]
            if j not in best or dist[k] < best[j][0]:
                unmatched += j in best
                best[j] = (float(dist[k]), d)
            else:
                unmatched += 1
        obs += [(f, j, d) for j, (_, d) in best.items()]
    return obs, unmatched


def _build(obs, poses, estimated_idx, nominal, camera, cfg, tilt_nominal):
    """The flattened problem and the initial parameter vector."""
    frames_used = sorted({f for f, _, _ in obs})
    fmap = {f: k for k, f in enumerate(frames_used)}
    bmap = {j: k for k, j in enumerate(estimated_idx)}
    rows = [(fmap[f], bmap[j], d) for f, j, d in obs]
    frame = np.array([r[0] for r in rows], dtype=np.intp)
    beacon = np.array([r[1] for r in rows], dtype=np.intp)
    bear = np.array([r[2].bearing for r in rows], dtype=float)
    uv = bear[:, :2] / bear[:, 2:3]
    rng = np.array([math.nan if r[2].range_m is None else r[2].range_m for r in rows], dtype=float)
    has_rng = np.isfinite(rng) & (rng > 0)
    normals = []
    for f in range(len(frames_used)):
        ns = [r[2].normal_camera for r in rows if r[0] == f and r[2].normal_camera is not None]
        if ns:
            m = np.mean(np.asarray(ns, dtype=float), axis=0)
            normals.append(m / np.linalg.norm(m))
    T = camera.with_tilt(tilt_nominal).T_robot_camera if any(tilt_nominal) else camera.T_robot_camera
    K = camera.K
    nominal_xy = np.array([[nominal.beacons[j].x, nominal.beacons[j].y] for j in estimated_idx])
    pb = _Problem(frame, beacon, uv, rng[has_rng], has_rng, np.array(normals).reshape(-1, 3),
                  len(frames_used), len(estimated_idx), nominal_xy, np.array(T[:3, :3]), np.array(T[:3, 3]),
                  0.5 * float(K[0, 0] + K[1, 1]), cfg.estimate_tilt,
                  (1.0 / cfg.pixel_std, 1.0 / cfg.range_std, 1.0 / math.radians(cfg.normal_std_deg)))
    x0 = np.concatenate([np.array([poses[f] for f in frames_used]).ravel(), nominal_xy.ravel(),
                         [nominal.room.height], [0.0, 0.0] if cfg.estimate_tilt else []])
    return pb, x0, frames_used


def _covariance(jac, pb: _Problem, scale2: float):
    """Covariance of (beacons, H, tilt) by the Schur complement over the per-frame pose blocks."""
    F = pb.n_frames
    A = (jac.T @ jac).toarray()
    App = A[: 3 * F, : 3 * F]
    blocks = np.array([App[3 * k : 3 * k + 3, 3 * k : 3 * k + 3] for k in range(F)])
    inv = np.linalg.pinv(blocks, hermitian=True)
    Apb = A[: 3 * F, 3 * F :]
    Abb = A[3 * F :, 3 * F :]
    W = np.einsum("kij,kjl->kil", inv, Apb.reshape(F, 3, -1)).reshape(3 * F, -1)
    S = Abb - Apb.T @ W
    return scale2 * np.linalg.pinv(S, hermitian=True)


def _rigid(src, dst, w=None):
    """Pose (x, y, theta) with R src + t ~ dst (least squares), for two or more points."""
    from .alignment import align_2d

    return align_2d(src, dst, w)


def _robust_alignment(xy, nominal_xy):
    """Rigid pose taking surveyed ``xy`` onto the nominal map, leaving out beacons far off the rest.

    The scale of the nominal map's errors comes from the median residual (for
    errors normal per axis the median distance is 1.1774 standard deviations);
    beacons beyond 3.5 of them (moved ones) leave the fit, which is repeated.
    """
    keep = np.ones(len(xy), dtype=bool)
    pose = _rigid(xy, nominal_xy)
    for _ in range(10):
        r = np.hypot(*(apply(pose, xy) - nominal_xy).T)
        sigma = float(np.median(r[keep])) / 1.1774
        now = r <= max(3.5 * sigma, 1e-6)
        if now.sum() < 2 or np.array_equal(now, keep):
            break
        keep = now
        pose = _rigid(xy[keep], nominal_xy[keep])
    return pose


def _moved(xy, nominal_xy, std, cfg):
    d = xy - nominal_xy
    dist = np.hypot(*d.T)
    u = d / np.maximum(dist, 1e-12)[:, None]
    s2 = (u**2 * np.nan_to_num(std, nan=0.0) ** 2).sum(axis=1) + cfg.nominal_std_m**2
    return (dist > cfg.moved_sigma * np.sqrt(s2)) & (dist > cfg.moved_min_m)


# --------------------------------------------------------------------------- main


def survey(frames, nominal: World, camera: Camera | None = None, anchors: dict | None = None,
           config: SurveyConfig | None = None) -> Survey:
    """Estimate the beacon map, the ceiling height (and the mount tilt) from detections at unknown poses.

    Parameters
    ----------
    frames : sequence of sequence of Detection
        The beacons :func:`omniloc.vision.detect` found in each frame, from
        frames taken as the robot (camera at its mount height) drove around.
    nominal : World
        The nominal map: codes, approximate positions, ceiling height, camera.
    camera : Camera, optional
        Intrinsics and nominal mount of the camera that took the frames;
        default ``Camera.from_params(nominal.camera)``.
    anchors : dict of int -> (float, float), optional
        Beacons whose position is known, by index in ``nominal.beacons``
        (codes may repeat) -> (x, y) [m]. They fix the gauge instead of the
        nominal map's centroid and orientation.
    config : SurveyConfig, optional

    Returns
    -------
    Survey
        Surveyed world, per-beacon positions and standard deviations, residuals,
        beacons unseen, rarely seen and moved.

    Raises
    ------
    SurveyError
        No frame localizes against the nominal map, fewer than two beacons are
        seen often enough, an anchor is not a beacon index or not estimated, or
        a bad argument.
    """
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    cfg = config or SurveyConfig()
    frames, camera, anchors = _check_inputs(frames, nominal, camera, anchors)
    poses0, tilt0 = _initial_poses(frames, nominal, camera, cfg)
    if all(p is None for p in poses0):
        raise SurveyError(f"frames: none of the {len(frames)} frames localizes against the nominal map "
                          "(too few beacons in view, or a map of another ceiling)")
    run = _Run(nominal, cfg, tilt0 if cfg.estimate_tilt else (0.0, 0.0), anchors, len(frames), t0)
    obs, seen = _select(frames, poses0, camera, run)
    pb, x0, frames_used = _build(obs, poses0, seen.est_idx, nominal, camera, cfg, run.tilt_nominal)
    res = least_squares(_residuals, x0, jac=_jacobian, args=(pb,), method="trf", loss=cfg.loss,
                        f_scale=cfg.loss_scale, x_scale="jac", xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=200)
    return _finish(res, pb, frames_used, run, seen)


class _Run(NamedTuple):
    """What one survey is run with."""

    nominal: World
    cfg: "SurveyConfig"
    tilt_nominal: tuple  # (roll, pitch) [deg] the frames are levelled with before the fit
    anchors: dict  # {beacon index: (x, y) [m]}
    n_frames: int
    t0: float  # perf_counter at the start [s]


class _Seen(NamedTuple):
    """Which beacons the frames see often enough to survey."""

    views: np.ndarray  # (N,) frames in which each beacon was associated
    estimated: np.ndarray  # (N,) bool: surveyed
    est_idx: list  # indices of the surveyed beacons, ascending
    unmatched: int  # detections that matched no beacon


def _select(frames, poses0, camera, run: _Run):
    """The observations of the beacons seen in at least ``min_views`` frames (of frames that see two
    of them), and which beacons those are; SurveyError when fewer than two, or an anchor is not one."""
    nominal, cfg = run.nominal, run.cfg
    obs, unmatched = _associate(frames, poses0, nominal, camera, run.tilt_nominal, cfg.gate_m)
    N = len(nominal.beacons)
    views = np.bincount([j for _, j, _ in obs], minlength=N)
    estimated = views >= cfg.min_views
    for _ in range(3):  # a frame needs two estimated beacons (one leaves its heading free)
        per_frame = np.bincount([f for f, j, _ in obs if estimated[j]], minlength=len(frames))
        obs = [o for o in obs if estimated[o[1]] and per_frame[o[0]] >= 2]
        estimated &= np.bincount([j for _, j, _ in obs], minlength=N) >= cfg.min_views
    obs = [o for o in obs if estimated[o[1]]]
    est_idx = [int(j) for j in np.flatnonzero(estimated)]
    if len(est_idx) < 2:
        raise SurveyError(f"frames: only {len(est_idx)} beacon(s) seen in at least min_views = {cfg.min_views} "
                          "frames; a survey needs two or more")
    for a in run.anchors:
        if not estimated[a]:
            raise SurveyError(f"anchor {a} (code {nominal.beacons[a].code}): seen in {views[a]} frames, fewer than "
                              f"min_views = {cfg.min_views}, so it is not surveyed")
    return obs, _Seen(views, estimated, est_idx, unmatched)


def _gauge(bxy, est_idx, anchors, nominal_xy):
    """The rigid transform (x, y, theta) [m, m, rad] that puts the fitted beacons ``bxy`` on the
    world: onto two or more anchors, else a robust fit onto the nominal map (moved to the one anchor)."""
    if len(anchors) >= 2:
        ids = sorted(anchors)
        pos = {j: k for k, j in enumerate(est_idx)}
        return _rigid(bxy[[pos[a] for a in ids]], np.array([anchors[a] for a in ids]))
    g = _robust_alignment(bxy, nominal_xy[np.array(est_idx)])
    if anchors:
        (a, axy), = anchors.items()
        k = est_idx.index(a)
        g = np.array([*(np.array(axy) - (apply(g, bxy[k : k + 1])[0] - g[:2])), g[2]])
    return g


def _finish(res, pb, frames_used, run: _Run, seen: _Seen) -> Survey:
    """The Survey of the fitted parameters: in the world's gauge, with standard deviations and residuals."""
    nominal, cfg, est_idx = run.nominal, run.cfg, seen.est_idx
    poses, bxy, H, tilt = _unpack(res.x, pb)
    r = _residuals(res.x, pb)
    K = len(pb.frame)
    pix = r[: 2 * K] / pb.w[0]
    rr = r[2 * K : 2 * K + len(pb.rng)] / pb.w[1]
    dof = max(len(r) - 3 - len(res.x) + 3, 1)
    cov = _covariance(res.jac, pb, float(2 * res.cost / dof))
    M = pb.n_beacons
    N = len(nominal.beacons)
    nominal_xy = np.array([[b.x, b.y] for b in nominal.beacons])
    ei = np.array(est_idx)
    g = _gauge(bxy, est_idx, run.anchors, nominal_xy)
    xy = nominal_xy.copy()
    xy[ei] = apply(g, bxy)
    std = np.full((N, 2), np.nan)
    c, s = math.cos(g[2]), math.sin(g[2])
    Rg = np.array([[c, -s], [s, c]])
    for k, j in enumerate(est_idx):  # rotate each beacon's 2 x 2 covariance with the gauge
        C = Rg @ cov[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] @ Rg.T
        std[j] = np.sqrt(np.clip(np.diag(C), 0, None))
    moved_mask = np.zeros(N, dtype=bool)
    moved_mask[ei] = _moved(xy[ei], nominal_xy[ei], std[ei], cfg)
    all_poses = np.full((run.n_frames, 3), np.nan)
    all_poses[frames_used] = np.column_stack([apply(g, poses[:, :2]), wrap_angle(poses[:, 2] + g[2])])
    # the mount tilt relative to the nominal camera's own tilt, composed to first order (small angles)
    tilt_deg = tuple(float(a) for a in np.add(nominal.camera.tilt_deg, np.add(run.tilt_nominal, np.degrees(tilt)))) \
        if cfg.estimate_tilt else tuple(nominal.camera.tilt_deg)
    tilt_std = tuple(float(v) for v in np.degrees(np.sqrt(np.clip(np.diag(cov)[2 * M + 1 :], 0, None)))) \
        if cfg.estimate_tilt else (math.nan, math.nan)
    world = _surveyed_world(nominal, xy, float(H), tilt_deg if cfg.estimate_tilt else None)
    return Survey(
        world=world, nominal=nominal, xy=xy, std=std, views=seen.views, estimated=seen.estimated,
        moved=tuple(int(i) for i in np.flatnonzero(moved_mask)),
        ceiling_height=float(H), ceiling_height_std=float(math.sqrt(max(cov[2 * M, 2 * M], 0.0))),
        tilt_deg=tilt_deg, tilt_std_deg=tilt_std, poses=all_poses,
        rms_pixel=float(np.sqrt(np.mean(pix**2))) if len(pix) else math.nan,
        rms_range_m=float(np.sqrt(np.mean(rr**2))) if len(rr) else math.nan,
        outliers=int((np.abs(np.concatenate([pix / cfg.pixel_std, rr / cfg.range_std])) > 5).sum()),
        frames_used=len(frames_used), unmatched=int(seen.unmatched), observations=K, config=cfg,
        anchors=dict(run.anchors), wall_time_s=time.perf_counter() - run.t0,
    )


def _surveyed_world(nominal: World, xy, height: float, tilt_deg) -> World:
    from ..world.model import WorldError

    try:
        room = replace(nominal.room, height=height)
        beacons = tuple(replace(b, x=float(p[0]), y=float(p[1])) for b, p in zip(nominal.beacons, xy))
        camera = nominal.camera if tilt_deg is None else replace(nominal.camera, tilt_deg=tuple(tilt_deg))
        return replace(nominal, room=room, beacons=beacons, camera=camera)
    except WorldError as exc:
        raise SurveyError(f"the surveyed map is not a valid world ({exc}); check the frames and the nominal map") from None
