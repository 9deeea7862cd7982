"""Trajectories from recorded sequences: a pose per frame, optionally smoothed at constant velocity.

:func:`locate_sequence` runs detection and :func:`~omniloc.localize.estimate.estimate_pose` on every
frame of a :class:`~omniloc.io.sequence.Sequence`; a frame that cannot be read or gives no fix is
kept as a row with ``ok`` False and the run goes on. With ``smooth=True`` the fixes go through
:class:`ConstantVelocityFilter`, a Kalman filter on (x, y, theta, vx, vy, omega) whose fix
covariance and outlier gate are those of the closed loop's :class:`~omniloc.localize.ekf.PoseEKF`.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ..errors import InputError, InputTypeError
from ..geometry.arc import wrap_angle_kernel
from ..validate import check_number
from .ekf import EKFParams
from .kalman import GatedPoseFilter, fix_measurement

__all__ = ["CVParams", "ConstantVelocityFilter", "Trajectory", "locate_sequence"]


@dataclass(frozen=True)
class CVParams:
    """Noise model of :class:`ConstantVelocityFilter`.

    Attributes
    ----------
    accel_m_s2 : float
        Standard deviation of the robot's acceleration [m/s^2] (white noise between frames).
    angular_accel_rad_s2 : float
        Standard deviation of its angular acceleration [rad/s^2].
    ekf : EKFParams
        Outlier gate, restarts and fix covariance scale, as for the closed loop's EKF.

    The accelerations are finite numbers > 0 (Python or numpy, not bool), kept as floats.
    """

    accel_m_s2: float = 0.2
    angular_accel_rad_s2: float = 0.5
    ekf: EKFParams = EKFParams()

    def __post_init__(self):
        for name in ("accel_m_s2", "angular_accel_rad_s2"):  # numpy scalars too (omniloc.validate)
            object.__setattr__(self, name, check_number(f"CVParams.{name}", getattr(self, name), positive=True))
        if not isinstance(self.ekf, EKFParams):
            raise InputTypeError(f"ekf: expected EKFParams, got {type(self.ekf).__name__}")


@njit
def _cv_predict(x, P, dt, q_lin, q_ang):
    """x <- F x, P <- F P F^T + Q for the constant-velocity model over ``dt`` [s], in place.

    F = [[I, dt I], [0, I]]; Q is white acceleration of spectral density q (x, y: ``q_lin``,
    theta: ``q_ang``): per axis [[q dt^3 / 3, q dt^2 / 2], [q dt^2 / 2, q dt]].
    """
    for i in range(3):
        x[i] += dt * x[i + 3]
    x[2] = wrap_angle_kernel(x[2])
    # P <- F P F^T: rows then columns i += dt * (i + 3), for i < 3
    for i in range(3):
        for j in range(6):
            P[i, j] += dt * P[i + 3, j]
    for j in range(3):
        for i in range(6):
            P[i, j] += dt * P[i, j + 3]
    for i in range(3):
        q = q_lin if i < 2 else q_ang
        P[i, i] += q * dt**3 / 3.0
        P[i, i + 3] += q * dt**2 / 2.0
        P[i + 3, i] += q * dt**2 / 2.0
        P[i + 3, i + 3] += q * dt


class ConstantVelocityFilter(GatedPoseFilter):
    """Kalman filter on the pose and its velocity, (x, y, theta, vx, vy, omega) in the world frame.

    Between frames the pose moves at the current velocity; the velocity changes by white
    acceleration noise (:class:`CVParams`). A fix measures the pose with the covariance the
    localizer reports; fixes beyond the Mahalanobis gate are rejected, and after
    ``max_rejects`` rejections in a row the filter restarts from the fix.

    Parameters
    ----------
    params : CVParams, optional
    """

    def __init__(self, params: CVParams | None = None):
        self.params = CVParams() if params is None else params
        self.x = np.zeros(6)
        self.P = np.eye(6)
        self.t = None
        self.rejects = 0

    @property
    def initialized(self) -> bool:
        return self.t is not None

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Current pose (3,) [m, m, rad] and its standard deviations (3,)."""
        return self.x[:3].copy(), np.sqrt(np.maximum(np.diag(self.P)[:3], 0.0))

    def _reset(self, t: float, z: np.ndarray, R: np.ndarray) -> None:
        self.x = np.zeros(6)
        self.x[:3] = z
        self.P = np.zeros((6, 6))
        self.P[:3, :3] = R
        self.P[3:, 3:] = np.diag([1.0, 1.0, 1.0])  # velocity unknown: 1 m/s, 1 rad/s
        self.t = t
        self.rejects = 0

    def predict(self, t: float) -> None:
        """Carry the state forward to time ``t`` [s] (no-op before the first fix)."""
        if self.t is None:
            return
        dt = float(t) - self.t
        if not dt > 0:
            return
        _cv_predict(self.x, self.P, dt, self.params.accel_m_s2**2, self.params.angular_accel_rad_s2**2)
        self.t = float(t)

    def update(self, t: float, fix) -> bool:
        """Predict to ``t`` [s] and fuse the pose fix (``x``, ``y``, ``theta``, ``covariance``); True if accepted."""
        p = self.params.ekf
        z, R = fix_measurement(fix, p.fix_cov_scale)
        if self.t is None:
            self._reset(float(t), z, R)
            return True
        self.predict(t)
        return self._fuse(z, R, p.gate, p.max_rejects, float(t))

    def _restart(self, z, R, t) -> None:
        self._reset(t, z, R)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A pose per frame of a sequence.

    Attributes
    ----------
    t_s : ndarray (N,)
        Frame times [s].
    pose : ndarray (N, 3)
        (x, y, theta) [m, m, rad]; NaN where there is neither a fix nor (when smoothed) a prediction.
    std : ndarray (N, 3)
        Standard deviations of the pose [m, m, rad]; NaN like ``pose``.
    ok : ndarray (N,) bool
        The frame gave a fix (when smoothed: a fix the filter accepted).
    codes : tuple of str
        Per frame: the beacon codes the fix used (space-separated), else those detected.
    errors : tuple of str
        Per frame: why there is no fix ("" when ok).
    frame_s : ndarray (N,)
        Time spent on each frame's detection, localization and smoothing, decoding excluded [s]
        (the first frame also loads the compiled kernels).
    read_s : float
        Time the reader threads spent reading and decoding the files, beside the processing [s].
    wall_s : float
        Wall time of the whole run, reading included [s].
    smoothed : bool
        Whether the constant-velocity filter was applied.
    """

    t_s: np.ndarray
    pose: np.ndarray
    std: np.ndarray
    ok: np.ndarray
    codes: tuple
    errors: tuple
    frame_s: np.ndarray
    read_s: float
    wall_s: float
    smoothed: bool

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def process_s(self) -> float:
        """Total processing time, decoding excluded [s]."""
        return float(self.frame_s.sum())

    def frames_per_s(self) -> float:
        """Processing rate, decoding excluded, after the first frame (which loads the kernels) [1/s]."""
        t = self.frame_s[1:] if len(self.frame_s) > 1 else self.frame_s
        return len(t) / float(t.sum()) if t.size and t.sum() > 0 else math.nan

    @property
    def fixes(self) -> int:
        """Frames with ``ok`` True."""
        return int(self.ok.sum())


def _frames(sequence, workers: int):
    """(index, (rgb, depth) or FrameError, seconds spent reading) in order, read ahead by ``workers`` threads."""
    from ..io.sequence import FrameError

    def read(i):
        t0 = time.perf_counter()
        try:
            out = sequence.frame(i)
        except FrameError as exc:
            out = exc
        return out, time.perf_counter() - t0

    n = len(sequence)
    if workers <= 1:
        for i in range(n):
            yield (i, *read(i))
        return
    with ThreadPoolExecutor(workers) as pool:
        ahead = 2 * workers
        pending = [pool.submit(read, i) for i in range(min(ahead, n))]
        for i in range(n):
            out, dt = pending[i].result()
            pending[i] = None
            if i + ahead < n:
                pending.append(pool.submit(read, i + ahead))
            yield i, out, dt


def locate_sequence(sequence, world, camera=None, method: str = "best", smooth: bool = False,
                    params: CVParams | None = None, readers: int = 2) -> Trajectory:
    """Detect the beacons and estimate the robot pose in every frame of a recorded sequence.

    Parameters
    ----------
    sequence : omniloc.io.sequence.Sequence
        From :func:`omniloc.io.sequence.open_sequence` (or any object with ``len``, ``times``,
        ``camera`` and ``frame(i) -> (rgb, depth)`` raising FrameError for an unreadable frame).
    world : World
        The map; the detector looks for the ring counts of its beacons (``world.ring_counts``).
    camera : Camera, optional
        The camera (intrinsics and mount); default ``sequence.camera``. A camera without a
        mount (``T_robot_camera`` None: a ``camera.json`` with intrinsics only) takes the mount
        of the world's ``[camera]``, as ``omniloc locate --frames`` does (docs/conventions.md).
    method : str
        As for :func:`~omniloc.localize.estimate.estimate_pose`.
    smooth : bool
        Smooth with :class:`ConstantVelocityFilter`; frames without a fix then carry the prediction.
    params : CVParams, optional
        The filter's noise model.
    readers : int
        Threads that read and decode frames ahead of the processing (>= 1).

    Returns
    -------
    Trajectory

    Raises
    ------
    InputError
        When the camera does not sit below the world's ceiling.
    InputTypeError
        When ``sequence``, ``world`` or ``camera`` is not what it should be.
    """
    from ..vision.detect import detect
    from .estimate import estimate_pose

    camera, readers, options = _checked(sequence, world, camera, readers)
    n = len(sequence)
    rows = _Rows(n)
    tracker = ConstantVelocityFilter(params) if smooth else None
    start = time.perf_counter()
    for i, frame, dt in _frames(sequence, readers):
        rows.read_s += dt
        t0 = time.perf_counter()
        t = float(sequence.times[i])
        fix = None
        if isinstance(frame, Exception):
            rows.errors[i] = str(frame)
        else:
            detections = detect(frame[0], frame[1], camera.K, distortion=camera.distortion, **options)
            fix = estimate_pose(detections, world, camera, method=method)
            rows.add_fix(i, fix, detections, raw=tracker is None)
        if tracker is not None:
            rows.add_filtered(i, t, tracker, fix)
        rows.frame_s[i] = time.perf_counter() - t0
    return Trajectory(np.array(sequence.times), rows.pose, rows.std, rows.ok, tuple(rows.codes), tuple(rows.errors),
                      rows.frame_s, rows.read_s, time.perf_counter() - start, bool(smooth))


def _checked(sequence, world, camera, readers):
    """(camera, readers, detect options) after checking the arguments of :func:`locate_sequence`."""
    from ..validate import check_int

    if not all(hasattr(sequence, name) for name in ("frame", "times", "camera", "__len__")):
        raise InputTypeError(f"sequence: expected an omniloc Sequence (open_sequence), got {type(sequence).__name__}")
    readers = check_int("readers", readers, 1, 64)
    if not (hasattr(world, "room") and hasattr(world, "beacons") and hasattr(world, "camera")):
        raise InputTypeError(f"world: expected an omniloc World, got {type(world).__name__}")
    camera = sequence.camera if camera is None else camera
    if not (hasattr(camera, "K") and hasattr(camera, "T_robot_camera") and hasattr(camera, "distortion")):
        raise InputTypeError(f"camera: expected an omniloc Camera (intrinsics and mount), got {type(camera).__name__}")
    if camera.T_robot_camera is None:  # an intrinsics-only camera.json: the mount is the world's
        if not hasattr(camera, "or_mount_of"):
            raise InputError(f"camera: {type(camera).__name__} has no mount T_robot_camera; give a Camera with one "
                             "(Camera.with_mount, e.g. Camera.from_params(world.camera).T_robot_camera)")
        camera = camera.or_mount_of(world.camera)
    ceiling = float(world.room.height - camera.T_robot_camera[2, 3])
    if not ceiling > 0:
        raise InputError(f"camera: it sits {camera.T_robot_camera[2, 3]:g} m above the floor, not below the "
                         f"world's ceiling at {world.room.height:g} m")
    return camera, readers, {"ceiling_distance_m": ceiling, "rings": world.ring_counts}


class _Rows:
    """The columns of a Trajectory being filled frame by frame."""

    def __init__(self, n: int):
        self.pose = np.full((n, 3), np.nan)
        self.std = np.full((n, 3), np.nan)
        self.ok = np.zeros(n, dtype=bool)
        self.codes, self.errors = [""] * n, [""] * n
        self.frame_s = np.zeros(n)
        self.read_s = 0.0

    def add_fix(self, i: int, fix, detections, raw: bool) -> None:
        """Frame ``i``'s fix (its pose too when ``raw``), or why there is none."""
        if fix.ok:
            self.codes[i] = " ".join(fix.codes_used)
            self.ok[i] = True
            if raw:
                self.pose[i] = fix.x, fix.y, fix.theta
                self.std[i] = fix.std
        else:
            self.codes[i] = " ".join(d.code for d in detections)
            self.errors[i] = fix.reason

    def add_filtered(self, i: int, t: float, tracker, fix) -> None:
        """Fuse frame ``i``'s fix at ``t`` [s] (or predict to ``t``) and keep the filter's pose."""
        if self.ok[i]:
            self.ok[i] = tracker.update(t, fix)
            if not self.ok[i]:
                self.errors[i] = "fix rejected by the filter (outlier)"
        else:
            tracker.predict(t)
        if tracker.initialized:
            self.pose[i], self.std[i] = tracker.pose()
