"""Lens distortion: OpenCV's Brown-Conrady model on normalized image coordinates.

A point of the camera frame (X, Y, Z) has normalized (undistorted) coordinates
x = X / Z, y = Y / Z. The lens moves it to the distorted normalized point

    r2 = x^2 + y^2,  radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3
    xd = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
    yd = y radial + p1 (r2 + 2 y^2) + 2 p2 x y

and the pixel is (u, v) = (fx xd + cx, fy yd + cy). The coefficients are taken
in OpenCV's order ``(k1, k2, p1, p2, k3)`` (``cv2.projectPoints``,
``cv2.calibrateCamera``), so a calibration from OpenCV can be used as it is.
All zeros is the plain pinhole camera (see docs/conventions.md, camera file).

The inverse has no closed form: :func:`undistort` solves it per point with
damped Newton iterations started at the distorted point itself, and, where
that meets a fold of the map or stalls, by continuation from the image centre
(solving for t (xd, yd) as t grows from 0 to 1).

Convergence range. The inverse is defined where the forward map is one-to-one
from the centre out to the point: where the Jacobian determinant of
(x, y) -> (xd, yd) stays positive along the segment from the centre to the
undistorted point. For a purely radial lens that is where d/dr [r radial(r)]
> 0; with k1 = -0.3 (strong barrel) the map folds at r = 1.05, about 46
degrees off axis, and no point maps beyond rd = 0.70. Inside that region the
solution matches the distorted point to 1e-12 in normalized units (tested for
random lenses with |k1|, |k2|, |k3| <= 0.5, |p1|, |p2| <= 0.01 out to r = 1.5).
A point outside it (no preimage, or only one beyond a fold, where the model
is not a lens any more) does not converge: the kernel returns NaN for it and
:func:`undistort` raises :class:`DistortionError` naming how many points and
the first one (or, with ``strict=False``, returns NaN for those points).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError, InputTypeError

__all__ = [
    "DistortionError",
    "NO_DISTORTION",
    "check_coefficients",
    "distort",
    "undistort",
    "is_zero",
]

#: The coefficients of a lens without distortion, (k1, k2, p1, p2, k3).
NO_DISTORTION = (0.0, 0.0, 0.0, 0.0, 0.0)

# The compiled kernels live in ``_distortion_kernels`` so that importing the
# camera model does not import numba. The per-point ones are public here, by name (PEP 562),
# for the compiled code of other packages (the lens renderer, the lens detector):
# ``from ..geometry.distortion import undistort_point_kernel`` (not in ``__all__``, so that
# ``import *`` does not import numba).
_KERNELS = {
    "distort_point_kernel": "_distort_point",
    "undistort_point_kernel": "_undistort_point",
    "distort_jacobian_kernel": "_distort_jacobian",
}


def __getattr__(name):
    if name in _KERNELS:
        from . import _distortion_kernels

        return getattr(_distortion_kernels, _KERNELS[name])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class DistortionError(InputError):
    """Distortion coefficients are invalid, or a point cannot be undistorted (outside the lens model's range)."""


def check_coefficients(coeffs, name: str = "distortion") -> tuple[float, float, float, float, float]:
    """Validate Brown-Conrady coefficients and return them as five floats.

    Parameters
    ----------
    coeffs : sequence of 5 numbers
        ``(k1, k2, p1, p2, k3)`` [dimensionless], OpenCV's order.
    name : str
        What to call them in an error message (a file key, an option).

    Raises
    ------
    DistortionError
        Not five finite numbers.
    """
    if isinstance(coeffs, (str, bytes)) or not hasattr(coeffs, "__len__"):
        raise DistortionError(f"{name}: expected 5 numbers [k1, k2, p1, p2, k3], got {coeffs!r}")
    values = list(np.asarray(coeffs, dtype=object).ravel()) if isinstance(coeffs, np.ndarray) else list(coeffs)
    if len(values) != 5:
        raise DistortionError(f"{name}: expected 5 numbers [k1, k2, p1, p2, k3], got {len(values)}: {values!r}")
    out = []
    for label, v in zip(("k1", "k2", "p1", "p2", "k3"), values):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise DistortionError(f"{name}: {label} must be a number, got {v!r}")
        if not math.isfinite(float(v)):
            raise DistortionError(f"{name}: {label} must be finite, got {v!r}")
        out.append(float(v))
    return tuple(out)


def is_zero(coeffs) -> bool:
    """True when every coefficient is zero (a pinhole camera: distort and undistort are the identity)."""
    return all(float(c) == 0.0 for c in coeffs)


def _points(xy, name: str) -> np.ndarray:
    if isinstance(xy, (str, bytes)):
        raise InputTypeError(f"{name}: expected an array (..., 2) of numbers, got {type(xy).__name__}")
    try:
        a = np.asarray(xy, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(f"{name}: expected an array (..., 2) of numbers, got {xy!r}") from exc
    if a.ndim == 0 or a.shape[-1] != 2:
        raise InputError(f"{name}: expected shape (..., 2) of normalized (x, y), got shape {a.shape}")
    return a


def distort(xy, coeffs) -> np.ndarray:
    """Distorted normalized image coordinates of undistorted ones.

    Parameters
    ----------
    xy : array_like (..., 2)
        Undistorted normalized coordinates (X / Z, Y / Z) [dimensionless].
    coeffs : sequence of 5 numbers
        ``(k1, k2, p1, p2, k3)``, OpenCV's order.

    Returns
    -------
    ndarray (..., 2)
        Distorted normalized coordinates; pixels are ``K @ (xd, yd, 1)``.
    """
    k = check_coefficients(coeffs)
    a = _points(xy, "xy")
    flat = np.ascontiguousarray(a.reshape(-1, 2))
    from ._distortion_kernels import _distort_many

    return _distort_many(flat, *k).reshape(a.shape)


def undistort(xy, coeffs, *, strict: bool = True) -> np.ndarray:
    """Undistorted normalized image coordinates of distorted ones (the inverse of :func:`distort`).

    Parameters
    ----------
    xy : array_like (..., 2)
        Distorted normalized coordinates ``K^-1 (u, v, 1)`` [dimensionless].
    coeffs : sequence of 5 numbers
        ``(k1, k2, p1, p2, k3)``, OpenCV's order.
    strict : bool
        True (default): raise when a point does not converge. False: return
        NaN for such points (a mask of failures is ``np.isnan(out[..., 0])``).

    Returns
    -------
    ndarray (..., 2)
        Undistorted normalized coordinates, matched to 1e-12 after distortion.

    Raises
    ------
    DistortionError
        ``strict`` and some finite point outside the range where the lens
        model can be inverted (see the module docstring). Non-finite input
        points give NaN without an error.
    """
    k = check_coefficients(coeffs)
    a = _points(xy, "xy")
    flat = np.ascontiguousarray(a.reshape(-1, 2))
    from ._distortion_kernels import _undistort_many

    out = _undistort_many(flat, *k)
    if strict:
        bad = np.isnan(out[:, 0]) & np.all(np.isfinite(flat), axis=1)
        if bad.any():
            first = flat[np.argmax(bad)]
            raise DistortionError(
                f"undistort: {int(bad.sum())} of {len(flat)} points did not converge (first at normalized "
                f"({first[0]:.6g}, {first[1]:.6g}), radius {math.hypot(*first):.6g}) with distortion {list(k)}: "
                "they lie beyond the radius where this lens model folds over; allowed are points where "
                "the distortion map is one-to-one"
            )
    return out.reshape(a.shape)
