"""Pose estimators for the closed loop: an EKF fusing odometry with beacon fixes, and the raw fix.

Both carry the pose forward with odometry between camera frames
(:meth:`predict`) and take a beacon fix when there is one (:meth:`update`).

The EKF's state is the pose (x, y, theta) [m, m, rad]. Prediction composes the
odometry displacement (dx, dy, dtheta), measured in the robot frame, onto the
pose; its noise grows with the distance and angle travelled (slip). A fix
measures the whole pose directly, with the covariance the localizer reports;
fixes whose Mahalanobis distance exceeds ``gate`` are rejected as outliers,
and after ``max_rejects`` rejections in a row the filter restarts from the fix
(the update and this rule are :mod:`omniloc.localize.kalman`'s, shared with the
constant-velocity filter of :mod:`omniloc.localize.track`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ..errors import InputError
from ..geometry.arc import wrap_angle_kernel
from ..validate import check_int, check_number
from ..geometry.se2 import wrap_angle
from . import ESTIMATORS  # defined in the package, where importing compiles nothing
from .kalman import GatedPoseFilter, fix_covariance, fix_measurement

__all__ = ["EKFParams", "PoseEKF", "RawEstimator", "make_estimator", "ESTIMATORS", "fix_covariance"]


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

    The numbers are finite and >= 0, ``max_rejects`` an integer >= 1 (Python or numpy, not bool).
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
        # numpy scalars count as the numbers they hold (omniloc.validate); kept as float and int
        for name in ("trans_frac", "rot_frac", "rot_per_m", "floor_m", "floor_rad", "gate", "fix_cov_scale"):
            object.__setattr__(self, name, check_number(f"EKFParams.{name}", getattr(self, name), minimum=0.0))
        object.__setattr__(self, "max_rejects", check_int("EKFParams.max_rejects", self.max_rejects, minimum=1))


@njit(keep_gil=True)
def _predict(x, P, dx, dy, dth, st, sr):
    """x <- x (+) (dx, dy, dth); P <- F P F^T + diag(st^2, st^2, sr^2), in place."""
    c, s = math.cos(x[2]), math.sin(x[2])
    x[0] += c * dx - s * dy
    x[1] += s * dx + c * dy
    th = x[2] + dth
    x[2] = wrap_angle_kernel(th)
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


class PoseEKF(GatedPoseFilter):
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
        z, R = fix_measurement(fix, self.params.fix_cov_scale)
        if not self.initialized:
            self.reset(z, R)
            return True
        return self._fuse(z, R, self.params.gate, self.params.max_rejects)

    def _restart(self, z, R) -> None:
        self.reset(z, R)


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
