"""What the pose filters share: the fix as a measurement, the gated update and the restart rule.

:class:`~omniloc.localize.ekf.PoseEKF` (state: the pose) and
:class:`~omniloc.localize.track.ConstantVelocityFilter` (state: the pose and its velocity)
both measure the first three state entries, (x, y, theta) [m, m, rad], with a beacon fix:

- the fix's covariance, scaled, is the measurement noise, or a default when the fix has none
  that is a covariance (:func:`fix_covariance`);
- a fix whose squared Mahalanobis distance exceeds the gate is rejected and leaves the state
  as it was (:func:`pose_update`, Joseph form so the covariance stays symmetric and positive);
- after ``max_rejects`` rejections in a row the filter restarts from the fix
  (:class:`GatedPoseFilter`).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..geometry.arc import wrap_angle_kernel
from ..geometry.linalg import inv_sym3
from ..geometry.se2 import wrap_angle

__all__ = ["DEFAULT_FIX_COV", "fix_covariance", "fix_measurement", "pose_update", "GatedPoseFilter"]

#: Measurement covariance of a fix that comes without a usable one [m^2, m^2, rad^2].
DEFAULT_FIX_COV = np.diag([1e-3**2, 1e-3**2, math.radians(0.1) ** 2])
DEFAULT_FIX_COV.setflags(write=False)


@njit(keep_gil=True)
def _usable(R):
    """True when R (3, 3) is finite, symmetric and positive definite (Sylvester's criterion)."""
    for i in range(3):
        for j in range(3):
            if not math.isfinite(R[i, j]) or abs(R[i, j] - R[j, i]) > 1e-9 * (abs(R[i, j]) + abs(R[j, i])) + 1e-300:
                return False
    a, b, c, d, e, f = R[0, 0], R[0, 1], R[0, 2], R[1, 1], R[1, 2], R[2, 2]
    return a > 0 and a * d - b * b > 0 and a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c) > 0


def fix_covariance(fix, scale: float) -> np.ndarray:
    """The fix's covariance (3, 3) times ``scale``, or :data:`DEFAULT_FIX_COV` times ``scale``
    when it has none that is finite, symmetric and positive definite."""
    cov = getattr(fix, "covariance", None)
    if cov is not None:
        cov = np.asarray(cov, dtype=np.float64)
        if cov.shape == (3, 3):
            if not cov.flags.c_contiguous:
                cov = np.ascontiguousarray(cov)
            if _usable(cov):
                return cov * scale if scale != 1.0 else cov
    return DEFAULT_FIX_COV * scale


def fix_measurement(fix, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(z, R): the fix's pose (x, y, theta) [m, m, rad], heading wrapped, and its covariance
    (:func:`fix_covariance`), as float64 arrays for :func:`pose_update`."""
    z = np.array([fix.x, fix.y, wrap_angle(float(fix.theta))], dtype=np.float64)
    return z, fix_covariance(fix, scale)


@njit(keep_gil=True)
def pose_update(x, P, z, R, gate):
    """Fuse the pose measurement ``z`` (3,) with covariance ``R`` (3, 3) into the state, in place.

    The state ``x`` (n >= 3,) with covariance ``P`` (n, n) begins with the pose, so
    the measurement matrix is ``H = [I 0]``; heading differences are wrapped.
    Returns False, leaving ``x`` and ``P`` as they were, when ``P[:3, :3] + R`` is
    not a covariance or the squared Mahalanobis distance of the innovation exceeds
    ``gate``. The covariance update is Joseph's form ``A P A' + K R K'``,
    ``A = I - K H``, written with loops (no BLAS).
    """
    n = x.shape[0]
    y = np.empty(3)
    for i in range(3):
        y[i] = z[i] - x[i]
    y[2] = wrap_angle_kernel(y[2])
    S = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            S[i, j] = P[i, j] + R[i, j]
    Sinv = np.empty((3, 3))
    if inv_sym3(S, Sinv) <= 0.0:  # singular, or not a covariance
        return False
    d2 = 0.0
    for i in range(3):
        for j in range(3):
            d2 += y[i] * Sinv[i, j] * y[j]
    if d2 > gate:
        return False
    K = np.empty((n, 3))  # K = P H' S^-1 = P[:, :3] S^-1
    for i in range(n):
        for j in range(3):
            K[i, j] = P[i, 0] * Sinv[0, j] + P[i, 1] * Sinv[1, j] + P[i, 2] * Sinv[2, j]
    for i in range(n):
        x[i] += K[i, 0] * y[0] + K[i, 1] * y[1] + K[i, 2] * y[2]
    x[2] = wrap_angle_kernel(x[2])
    AP = np.empty((n, n))  # A P = P - K P[:3, :]
    for i in range(n):
        for j in range(n):
            AP[i, j] = P[i, j] - (K[i, 0] * P[0, j] + K[i, 1] * P[1, j] + K[i, 2] * P[2, j])
    for i in range(n):  # P = AP A' + K R K' = AP - AP[:, :3] K' + K R K'
        for j in range(n):
            v = AP[i, j] - (AP[i, 0] * K[j, 0] + AP[i, 1] * K[j, 1] + AP[i, 2] * K[j, 2])
            for a in range(3):
                v += K[i, a] * (R[a, 0] * K[j, 0] + R[a, 1] * K[j, 1] + R[a, 2] * K[j, 2])
            P[i, j] = v
    return True


class GatedPoseFilter:
    """Base of the pose filters: state ``x``, covariance ``P``, and the gate-and-restart rule.

    Subclasses set ``x`` and ``P`` (float64, C order) and implement ``_restart(z, R, *args)``.
    """

    rejects: int = 0

    def _fuse(self, z, R, gate: float, max_rejects: int, *restart_args) -> bool:
        """:func:`pose_update` with the fix (z, R); True when it is taken.

        A rejected fix counts; the ``max_rejects``-th rejection in a row restarts the
        filter from the fix (``self._restart(z, R, *restart_args)``) and counts as taken.
        """
        if pose_update(self.x, self.P, z, R, float(gate)):
            self.rejects = 0
            return True
        self.rejects += 1
        if self.rejects >= max_rejects:
            self._restart(z, R, *restart_args)
            return True
        return False

    def _restart(self, z, R, *args) -> None:  # pragma: no cover (every subclass defines it)
        raise NotImplementedError
