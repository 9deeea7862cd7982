"""Compiled kernels of the Brown-Conrady lens model (see :mod:`omniloc.geometry.distortion`).

Scalar kernels on normalized image coordinates, callable from other numba code;
coefficients in OpenCV's order (k1, k2, p1, p2, k3).
"""

import math

import numpy as np

from .._jit import njit

# Newton stops when the distorted point is matched to this [normalized units]:
# 1e-12 is about 1e-9 pixels for any focal length below 1e3 pixels.
_TOL = 1e-12
_MAX_ITER = 50


@njit
def _distort_point(x, y, k1, k2, p1, p2, k3):
    """Distorted normalized point (xd, yd) of the undistorted one (x, y); see the module docstring."""
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


@njit
def _distort_jacobian(x, y, k1, k2, p1, p2, k3):
    """Partial derivatives (dxd/dx, dxd/dy, dyd/dx, dyd/dy) of the distortion at (x, y)."""
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
    a = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    b = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    c = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    d = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
    return a, b, c, d


@njit
def _newton(xd, yd, x, y, k1, k2, p1, p2, k3):
    """Damped Newton for distort(x, y) = (xd, yd) from (x, y): (x, y, converged).

    A step that does not reduce the residual is halved (up to 30 times);
    converged means the residual is below ``_TOL`` with the Jacobian
    determinant positive at every iterate (the map is not folded there).
    """
    ex, ey = _distort_point(x, y, k1, k2, p1, p2, k3)
    ex -= xd
    ey -= yd
    err = ex * ex + ey * ey
    for _ in range(_MAX_ITER):
        a, b, c, d = _distort_jacobian(x, y, k1, k2, p1, p2, k3)
        det = a * d - b * c
        if not det > 0.0:
            return x, y, False
        if err < _TOL * _TOL:
            return x, y, True
        sx = (d * ex - b * ey) / det
        sy = (a * ey - c * ex) / det
        step = 1.0
        improved = False
        for _ in range(30):
            nx = x - step * sx
            ny = y - step * sy
            fx, fy = _distort_point(nx, ny, k1, k2, p1, p2, k3)
            fx -= xd
            fy -= yd
            nerr = fx * fx + fy * fy
            if nerr < err:
                improved = True
                break
            step *= 0.5
        if not improved:
            return x, y, False
        x, y, ex, ey, err = nx, ny, fx, fy, nerr
    return x, y, False


@njit
def _undistort_point(xd, yd, k1, k2, p1, p2, k3):
    """Undistorted normalized point (x, y) whose distortion is (xd, yd); (NaN, NaN) when it does not converge.

    Newton from (xd, yd) first. When that meets a fold or stalls, continuation
    from the image centre: solve for t (xd, yd) with t growing from 0 to 1,
    each solve started from the last (step in t halved on failure, down to
    1e-4), which follows the branch of the inverse that is one-to-one from the
    centre out to the point.
    """
    if not (math.isfinite(xd) and math.isfinite(yd)):
        return math.nan, math.nan
    x, y, ok = _newton(xd, yd, xd, yd, k1, k2, p1, p2, k3)
    if ok:
        return x, y
    t = 0.0
    dt = 0.25
    x = 0.0
    y = 0.0
    while t < 1.0:
        tn = min(1.0, t + dt)
        if t > 0.0:
            gx, gy = x * tn / t, y * tn / t
        else:
            gx, gy = xd * tn, yd * tn
        nx, ny, ok = _newton(xd * tn, yd * tn, gx, gy, k1, k2, p1, p2, k3)
        if not ok and t > 0.0:
            nx, ny, ok = _newton(xd * tn, yd * tn, x, y, k1, k2, p1, p2, k3)
        if ok:
            t, x, y = tn, nx, ny
            dt = min(2.0 * dt, 0.5)
        else:
            dt *= 0.5
            if dt < 1e-4:
                return math.nan, math.nan
    return x, y


@njit
def _distort_many(xy, k1, k2, p1, p2, k3):
    out = np.empty_like(xy)
    for i in range(xy.shape[0]):
        out[i, 0], out[i, 1] = _distort_point(xy[i, 0], xy[i, 1], k1, k2, p1, p2, k3)
    return out


@njit
def _undistort_many(xy, k1, k2, p1, p2, k3):
    out = np.empty_like(xy)
    for i in range(xy.shape[0]):
        out[i, 0], out[i, 1] = _undistort_point(xy[i, 0], xy[i, 1], k1, k2, p1, p2, k3)
    return out
