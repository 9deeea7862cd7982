"""2-D rigid alignment: the pose (x, y, theta) that maps points in one frame onto the same points in another.

Used by the ``"pose"`` localization method: beacon centres measured in the
robot frame (``source``) against their map positions in the world frame
(``target``), so the pose found is the robot's pose in the world,
``target ~ R(theta) @ source + (x, y)``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..geometry.arc import wrap_angle_kernel
from ..geometry.linalg import inv_sym3
from .trilateration import DegenerateGeometryError
from ..errors import InputError

__all__ = ["align_2d", "refine_alignment", "alignment_residuals"]


def _points(p, name) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"{name}: expected an array of shape (N, 2) [m], got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{name}: every coordinate must be finite, got {p.tolist()}")
    return p


def _check_pair(source, target, weights):
    s = _points(source, "source")
    t = _points(target, "target")
    if s.shape != t.shape:
        raise InputError(f"source and target: need the same number of points, got shapes {s.shape} and {t.shape}")
    if s.shape[0] < 2:
        raise InputError(f"source: need at least two points, got shape {s.shape}")
    if weights is None:
        w = np.ones(s.shape[0])
    else:
        w = np.asarray(weights, dtype=float)
        if w.shape != (s.shape[0],) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
            raise InputError(
                f"weights: expected {s.shape[0]} finite numbers >= 0, not all 0, got {np.asarray(weights).tolist()}"
            )
    return s, t, w


def align_2d(source, target, weights=None) -> np.ndarray:
    """Closed-form weighted least-squares rigid alignment in 2-D (Kabsch / Umeyama without scale).

    Minimises ``sum_i w_i |R(theta) s_i + t - q_i|^2``. With both point sets
    centred on their weighted centroids, ``theta = atan2(sum w (s x q), sum w (s . q))``
    and ``t = q_bar - R s_bar``. Exact for exact points; optimal for isotropic noise.

    Parameters
    ----------
    source : array_like (N, 2)
        Points in the moving frame (e.g. beacons in the robot frame) [m], N >= 2.
    target : array_like (N, 2)
        The same points in the fixed frame (e.g. the map) [m].
    weights : array_like (N,), optional
        Non-negative weights (default all 1).

    Returns
    -------
    ndarray (3,)
        ``(x, y, theta)`` [m, m, rad], theta in (-pi, pi]: the pose of the moving
        frame in the fixed frame.

    Raises
    ------
    DegenerateGeometryError
        When the weighted source points all coincide (no heading).
    ValueError
        Wrong shapes, fewer than two points, non-finite values, bad weights.

    Examples
    --------
    >>> align_2d([[1, 0], [0, 1]], [[2, 1], [1, 0]]).round(12).tolist()
    [2.0, 0.0, 1.570796326795]
    """
    s, q, w = _check_pair(source, target, weights)
    return align_unchecked(s, q, w)


def align_unchecked(s: np.ndarray, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """:func:`align_2d` for arrays already checked (N >= 2 finite points, weights >= 0): (x, y, theta)
    [m, m, rad]; DegenerateGeometryError when the weighted source points coincide."""
    x, y, th, spread, scale2 = align_kernel(
        np.ascontiguousarray(s, dtype=np.float64), np.ascontiguousarray(q, dtype=np.float64),
        np.ascontiguousarray(w, dtype=np.float64))
    if not spread > 1e-24 * scale2:
        raise DegenerateGeometryError(
            f"source: the points coincide (weighted spread {spread:.3g} m^2), no heading can be found"
        )
    return np.array([x, y, th])


@njit
def align_kernel(s, q, w):
    """Compiled weighted 2-D Kabsch for other kernels (no validation): (x, y, theta [rad],
    weighted spread of s [m^2], scale^2 * sum w); the points coincide when spread <= 1e-24 * the last."""
    n = s.shape[0]
    sw = 0.0
    sbx = sby = qbx = qby = 0.0
    scale = 1e-300
    for i in range(n):
        sw += w[i]
        sbx += w[i] * s[i, 0]
        sby += w[i] * s[i, 1]
        qbx += w[i] * q[i, 0]
        qby += w[i] * q[i, 1]
        scale = max(scale, abs(s[i, 0]), abs(s[i, 1]), abs(q[i, 0]), abs(q[i, 1]))
    sbx /= sw
    sby /= sw
    qbx /= sw
    qby /= sw
    dot = cross = spread = 0.0
    for i in range(n):
        ax = s[i, 0] - sbx
        ay = s[i, 1] - sby
        bx = q[i, 0] - qbx
        by = q[i, 1] - qby
        dot += w[i] * (ax * bx + ay * by)
        cross += w[i] * (ax * by - ay * bx)
        spread += w[i] * (ax * ax + ay * ay)
    th = math.atan2(cross, dot)
    if th <= -math.pi:
        th += 2.0 * math.pi
    c = math.cos(th)
    sn = math.sin(th)
    tx = qbx - (c * sbx - sn * sby)
    ty = qby - (sn * sbx + c * sby)
    return tx, ty, th, spread, scale * scale * sw


def alignment_residuals(source, target, pose) -> np.ndarray:
    """Residuals ``s_i - R(theta)^T (q_i - t)`` (N, 2) [m], in the source frame."""
    s = _points(source, "source")
    q = _points(target, "target")
    return _residuals(s, q, np.asarray(pose, dtype=float))


def _residuals(s, q, pose):
    c, sn = math.cos(pose[2]), math.sin(pose[2])
    dx = q[:, 0] - pose[0]
    dy = q[:, 1] - pose[1]
    r = np.empty_like(s)
    r[:, 0] = s[:, 0] - (c * dx + sn * dy)
    r[:, 1] = s[:, 1] - (-sn * dx + c * dy)
    return r


def refine_alignment(source, target, pose0, information=None, max_iter: int = 10):
    """Weighted Gauss-Newton refinement of (x, y, theta) together, with its covariance.

    Minimises ``sum_i e_i' L_i e_i`` with ``e_i = s_i - R(theta)^T (q_i - t)``:
    the measurement noise is on the source points (measured in the moving frame),
    ``L_i`` is the inverse of each point's 2 x 2 covariance in that frame, so
    anisotropic noise (for example a range error along the line of sight) is
    weighted correctly. The returned covariance ``(J' L J)^-1`` is exact to first
    order when ``L_i`` are true inverse covariances.

    Parameters
    ----------
    source, target : array_like (N, 2)
        As for :func:`align_2d` [m].
    pose0 : array_like (3,)
        Start (x, y, theta) [m, m, rad], e.g. from :func:`align_2d`.
    information : array_like (N,) or (N, 2, 2), optional
        Per-point weights (isotropic) or 2 x 2 information matrices [1/m^2]. Default all 1.
    max_iter : int
        Iteration limit; it usually converges in two.

    Returns
    -------
    pose : ndarray (3,)
        (x, y, theta) [m, m, rad].
    covariance : ndarray (3, 3)
        Of (x, y, theta) [m^2, rad^2 ...].
    residuals : ndarray (N, 2)
        ``e_i`` at the solution [m].
    """
    s = _points(source, "source")
    q = _points(target, "target")
    if s.shape != q.shape or s.shape[0] < 2:
        raise InputError(f"source and target: need the same number (>= 2) of points, got shapes {s.shape} and {q.shape}")
    p = np.asarray(pose0, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"pose0: expected 3 finite numbers (x, y, theta), got {np.asarray(pose0).tolist()}")
    n = s.shape[0]
    if information is None:
        L = np.broadcast_to(np.eye(2), (n, 2, 2))
    else:
        L = np.asarray(information, dtype=float)
        if L.shape == (n,):
            L = L[:, None, None] * np.eye(2)
        if L.shape != (n, 2, 2) or not np.all(np.isfinite(L)):
            raise InputError(f"information: expected shape ({n},) or ({n}, 2, 2), finite, got shape {L.shape}")
    return _refine(s, q, p.copy(), L, int(max_iter))


def _refine(s, q, p, L, max_iter):
    """Gauss-Newton on (x, y, theta); returns (pose, covariance, residuals)."""
    s = np.ascontiguousarray(s, dtype=np.float64)
    q = np.ascontiguousarray(q, dtype=np.float64)
    L = np.ascontiguousarray(L, dtype=np.float64)
    p = np.array(p, dtype=np.float64)
    cov = np.empty((3, 3))
    e = np.empty_like(s)
    refine_kernel(s, q, L, p, max_iter, cov, e)
    return p, cov, e


@njit(inline="always")  # typed into each caller: no compile of its own
def refine_kernel(s, q, L, p, max_iter, cov, e):
    """Compiled core of :func:`refine_alignment` (no validation). Gauss-Newton for (x, y, theta) in place in ``p``; covariance into ``cov``, residuals into ``e``.

    Returns the number of iterations, or -1 when the normal matrix is singular
    (``cov`` is then inf).
    """
    n = s.shape[0]
    H = np.empty((3, 3))
    g = np.empty(3)
    J = np.empty((2, 3))
    LJ = np.empty((2, 3))
    scale = 1.0
    for i in range(n):
        scale = max(scale, abs(q[i, 0]), abs(q[i, 1]))
    it = 0
    for it in range(1, max(1, max_iter) + 1):
        c = math.cos(p[2])
        sn = math.sin(p[2])
        H[:] = 0.0
        g[:] = 0.0
        for i in range(n):
            dx = q[i, 0] - p[0]
            dy = q[i, 1] - p[1]
            rx = c * dx + sn * dy
            ry = -sn * dx + c * dy
            e0 = s[i, 0] - rx
            e1 = s[i, 1] - ry
            J[0, 0] = c
            J[0, 1] = sn
            J[0, 2] = -ry
            J[1, 0] = -sn
            J[1, 1] = c
            J[1, 2] = rx
            for k in range(3):
                LJ[0, k] = L[i, 0, 0] * J[0, k] + L[i, 0, 1] * J[1, k]
                LJ[1, k] = L[i, 1, 0] * J[0, k] + L[i, 1, 1] * J[1, k]
            for k in range(3):
                g[k] += LJ[0, k] * e0 + LJ[1, k] * e1
                for m in range(3):
                    H[k, m] += J[0, k] * LJ[0, m] + J[1, k] * LJ[1, m]
        if inv_sym3(H, cov) == 0.0:
            cov[:] = np.inf
            _residuals_into(s, q, p, e)
            return -1
        s0 = -(cov[0, 0] * g[0] + cov[0, 1] * g[1] + cov[0, 2] * g[2])
        s1 = -(cov[1, 0] * g[0] + cov[1, 1] * g[1] + cov[1, 2] * g[2])
        s2 = -(cov[2, 0] * g[0] + cov[2, 1] * g[1] + cov[2, 2] * g[2])
        p[0] += s0
        p[1] += s1
        p[2] = wrap_angle_kernel(p[2] + s2)
        if abs(s0) + abs(s1) < 1e-14 * scale and abs(s2) < 1e-14:
            break
    _residuals_into(s, q, p, e)
    return it


@njit(inline="always")  # typed into each caller: no compile of its own
def _residuals_into(s, q, p, e):
    c = math.cos(p[2])
    sn = math.sin(p[2])
    for i in range(s.shape[0]):
        dx = q[i, 0] - p[0]
        dy = q[i, 1] - p[1]
        e[i, 0] = s[i, 0] - (c * dx + sn * dy)
        e[i, 1] = s[i, 1] - (-sn * dx + c * dy)
