"""Pose estimators for the closed loop: an EKF fusing odometry with beacon fixes, and the raw fix.

Both carry the pose forward with odometry between camera frames
(:meth:`predict`) and take a beacon fix when there is one (:meth:`update`).

The EKF's state is the pose (x, y, theta) [m, m, rad]. Prediction composes the
odometry displacement (dx, dy, dtheta), measured in the robot frame, onto the
pose; its noise grows with the distance and angle travelled (slip). A fix
measures the whole pose directly, with the covariance the localizer reports;
fixes whose Mahalanobis distance exceeds ``gate`` are rejected as outliers,
and after ``max_rejects`` rejections in a row the filter restarts from the fix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.se2 import wrap_angle

from .._jit import njit
from ..geometry.linalg import inv_sym3
from ..errors import InputError

__all__ = ["EKFParams", "PoseEKF", "RawEstimator", "make_estimator", "ESTIMATORS"]

ESTIMATORS = ("ekf", "raw")

# Used when a fix comes without a usable covariance [m^2, m^2, rad^2].
_DEFAULT_FIX_COV = np.diag([1e-3**2, 1e-3**2, math.radians(0.1) ** 2])


@dataclass(frozen=True)
class EKFParams:
    """Noise model of the pose EKF.

    Attributes
    ----------
    trans_frac : float
        Odometry translation error per metre travelled [m/m] (1 sigma).
    rot_frac : float
        Odometry heading error per radian turned [rad/rad] (1 sigma).
    rot_per_m : float
        Odometry heading error per metre travelled [rad/m] (1 sigma).
    floor_m, floor_rad : float
        Error added on every prediction [m, rad] (1 sigma).
    gate : float
        Mahalanobis distance squared above which a fix is rejected
        (16.3 = chi-square 99.9 % with 3 degrees of freedom).
    max_rejects : int
        Rejected fixes in a row after which the filter restarts from the fix.
    fix_cov_scale : float
        Factor applied to the localizer's covariance (> 1 trusts it less).
    """

    trans_frac: float = 0.03
    rot_frac: float = 0.03
    rot_per_m: float = 0.02
    floor_m: float = 2e-5
    floor_rad: float = 2e-5
    gate: float = 16.3
    max_rejects: int = 10
    fix_cov_scale: float = 1.0

    def __post_init__(self):
        for name in ("trans_frac", "rot_frac", "rot_per_m", "floor_m", "floor_rad", "gate", "fix_cov_scale"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise InputError(f"EKFParams.{name}: must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.max_rejects, int) and self.max_rejects >= 1):
            raise InputError(f"EKFParams.max_rejects: must be an integer >= 1, got {self.max_rejects!r}")


@njit
def _matmul3(A, B, out):
    """out = A @ B for 3 x 3 arrays, with plain loops (no BLAS, so no scipy import)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit
def _predict(x, P, dx, dy, dth, st, sr):
    """x <- x (+) (dx, dy, dth); P <- F P F^T + diag(st^2, st^2, sr^2), in place."""
    c, s = math.cos(x[2]), math.sin(x[2])
    x[0] += c * dx - s * dy
    x[1] += s * dx + c * dy
    th = x[2] + dth
    x[2] = math.pi - (math.pi - th) % (2.0 * math.pi)
    a = -s * dx - c * dy  # F = [[1, 0, a], [0, 1, b], [0, 0, 1]]
    b = c * dx - s * dy
    # F P F^T written out: rows/cols 0 and 1 pick up a, b times row/col 2
    p02 = P[0, 2] + a * P[2, 2]
    p12 = P[1, 2] + b * P[2, 2]
    p00 = P[0, 0] + 2.0 * a * P[0, 2] + a * a * P[2, 2]
    p11 = P[1, 1] + 2.0 * b * P[1, 2] + b * b * P[2, 2]
    p01 = P[0, 1] + a * P[1, 2] + b * P[0, 2] + a * b * P[2, 2]
    P[0, 0] = p00 + st * st
    P[1, 1] = p11 + st * st
    P[2, 2] += sr * sr
    P[0, 1] = P[1, 0] = p01
    P[0, 2] = P[2, 0] = p02
    P[1, 2] = P[2, 1] = p12


@njit
def _update(x, P, z, R, gate):
    """Fuse the pose measurement z (3,) with covariance R; False (nothing changed) when gated out."""
    y = z - x
    y[2] = math.pi - (math.pi - y[2]) % (2.0 * math.pi)
    S = P + R
    Sinv = np.empty((3, 3))
    if inv_sym3(S, Sinv) <= 0.0:  # singular, or not a covariance
        return False
    d2 = 0.0
    for i in range(3):
        for j in range(3):
            d2 += y[i] * Sinv[i, j] * y[j]
    if d2 > gate:
        return False
    K = np.empty((3, 3))
    _matmul3(P, Sinv, K)
    for i in range(3):
        x[i] += K[i, 0] * y[0] + K[i, 1] * y[1] + K[i, 2] * y[2]
    x[2] = math.pi - (math.pi - x[2]) % (2.0 * math.pi)
    # Joseph form: (I - K) P (I - K)^T + K R K^T
    IK = -K
    for i in range(3):
        IK[i, i] += 1.0
    T1 = np.empty((3, 3))
    T2 = np.empty((3, 3))
    _matmul3(IK, P, T1)
    _matmul3(T1, IK.T.copy(), T2)
    _matmul3(K, R, T1)
    _matmul3(T1, K.T.copy(), P)
    for i in range(3):
        for j in range(3):
            P[i, j] += T2[i, j]
    return True


@njit
def _usable(R):
    """True when R (3, 3) is finite, symmetric and positive definite (Sylvester's criterion)."""
    for i in range(3):
        for j in range(3):
            if not math.isfinite(R[i, j]) or abs(R[i, j] - R[j, i]) > 1e-9 * (abs(R[i, j]) + abs(R[j, i])) + 1e-300:
                return False
    a, b, c, d, e, f = R[0, 0], R[0, 1], R[0, 2], R[1, 1], R[1, 2], R[2, 2]
    return a > 0 and a * d - b * b > 0 and a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c) > 0


def fix_covariance(fix, scale: float) -> np.ndarray:
    """The fix's covariance times ``scale``, or a default when it has none that is usable."""
    cov = getattr(fix, "covariance", None)
    if cov is not None:
        cov = np.asarray(cov, dtype=np.float64)
        if cov.shape == (3, 3):
            if not cov.flags.c_contiguous:
                cov = np.ascontiguousarray(cov)
            if _usable(cov):
                return cov * scale if scale != 1.0 else cov
    return _DEFAULT_FIX_COV * scale


class PoseEKF:
    """Extended Kalman filter on the robot pose.

    Parameters
    ----------
    params : EKFParams, optional
        Noise model; defaults suit the ``realistic`` slip of the simulation.
    """

    name = "ekf"

    def __init__(self, params: EKFParams | None = None):
        self.params = EKFParams() if params is None else params
        self.x = np.zeros(3)
        self.P = np.eye(3)
        self.initialized = False
        self.rejects = 0

    @property
    def pose(self) -> np.ndarray:
        """Current estimate (x, y, theta) [m, m, rad] (a copy)."""
        return self.x.copy()

    def reset(self, pose, cov) -> None:
        """Start from ``pose`` (3,) with covariance ``cov`` (3, 3)."""
        self.x = np.array(pose, dtype=np.float64)
        self.x[2] = wrap_angle(self.x[2])
        self.P = np.array(cov, dtype=np.float64)
        self.initialized = True
        self.rejects = 0

    def predict(self, delta) -> None:
        """Carry the estimate forward by the odometry displacement ``delta`` = (dx, dy, dtheta) [m, m, rad]."""
        if not self.initialized:
            return
        p = self.params
        dx, dy, dth = float(delta[0]), float(delta[1]), float(delta[2])
        dist = math.hypot(dx, dy)
        st = p.trans_frac * dist + p.floor_m
        sr = p.rot_frac * abs(dth) + p.rot_per_m * dist + p.floor_rad
        _predict(self.x, self.P, dx, dy, dth, st, sr)

    def update(self, fix) -> bool:
        """Fuse a pose fix (``fix.x``, ``fix.y``, ``fix.theta``, ``fix.covariance``); True when accepted."""
        R = fix_covariance(fix, self.params.fix_cov_scale)
        z = np.array([fix.x, fix.y, fix.theta], dtype=float)
        if not self.initialized:
            self.reset(z, R)
            return True
        if not _update(self.x, self.P, z, R, self.params.gate):
            self.rejects += 1
            if self.rejects >= self.params.max_rejects:
                self.reset(z, R)
                return True
            return False
        self.rejects = 0
        return True


class RawEstimator:
    """The latest beacon fix as it is, carried forward by odometry until the next one."""

    name = "raw"

    def __init__(self):
        self.x = np.zeros(3)
        self.initialized = False

    @property
    def pose(self) -> np.ndarray:
        return self.x.copy()

    def predict(self, delta) -> None:
        if not self.initialized:
            return
        dx, dy, dth = float(delta[0]), float(delta[1]), float(delta[2])
        c, s = math.cos(self.x[2]), math.sin(self.x[2])
        self.x[0] += c * dx - s * dy
        self.x[1] += s * dx + c * dy
        self.x[2] = wrap_angle(self.x[2] + dth)

    def update(self, fix) -> bool:
        self.x = np.array([fix.x, fix.y, wrap_angle(float(fix.theta))], dtype=float)
        self.initialized = True
        return True


def make_estimator(name: str):
    """An estimator by name: ``"ekf"`` (default in the simulation) or ``"raw"``."""
    if name == "ekf":
        return PoseEKF()
    if name == "raw":
        return RawEstimator()
    raise InputError(f"estimator: {name!r} is not known; choose one of {', '.join(ESTIMATORS)}")
