"""Argument checks shared by the public functions, and the documented limits on work and memory.

Each check names the parameter and the value received and raises
:class:`~omniloc.errors.InputTypeError` for a value of the wrong type or
:class:`~omniloc.errors.InputError` for a value out of range. Numpy scalars
count as the Python numbers they hold; nothing is coerced silently (``"640"``
and ``640.7`` are not a width, ``True`` is not a number).

Limits (what one run may ask for; beyond them the input is refused, before any work):

==========================  ===================  ===========================================
limit                       value                applies to
==========================  ===================  ===========================================
``MAX_IMAGE_SIDE``          16384 pixels         image width and height (camera, files)
``MAX_IMAGE_PIXELS``        4096 x 4096          width x height of one image
``MAX_HEADINGS``            3600                 headings per grid position
``MAX_GRID_POSES``          2,000,000            poses of a coverage / evaluation grid
==========================  ===================  ===========================================
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import InputError, InputTypeError

__all__ = [
    "MAX_IMAGE_SIDE",
    "MAX_IMAGE_PIXELS",
    "MAX_HEADINGS",
    "MAX_GRID_POSES",
    "check_int",
    "check_number",
    "check_image_size",
    "check_grid_poses",
    "check_intrinsics",
    "check_ceiling_distance",
    "parse_finite",
    "FOCAL_RANGE_PX",
    "CEILING_DISTANCE_RANGE_M",
]

MAX_IMAGE_SIDE = 16384
MAX_IMAGE_PIXELS = 4096 * 4096
MAX_HEADINGS = 3600
MAX_GRID_POSES = 2_000_000


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:40] + f"... ({len(text)} characters)"


def parse_finite(text: str) -> float:
    """The number a text field (of a CSV file, say) holds, or NaN when it is not a finite number.

    Texts longer than 64 characters are NaN without being parsed (no number needs more, and
    Python's float parsing of a huge digit string is slow). The caller reports the field.
    """
    try:
        value = float(text) if len(text) <= 64 else math.nan
    except ValueError:
        return math.nan
    return value if math.isfinite(value) else math.nan


def check_int(name: str, value, minimum: int | None = None, maximum: int | None = None) -> int:
    """``value`` as a Python int: an integer (Python or numpy, not bool) within [minimum, maximum].

    Raises
    ------
    InputTypeError
        For anything that is not an integer (a float such as 640.0 or 640.7, a string, a bool).
    InputError
        Below ``minimum`` or above ``maximum``.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, np.integer)):
        raise InputTypeError(f"{name}: expected an integer, got {type(value).__name__} {_show(value)}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise InputError(f"{name}: must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise InputError(f"{name}: must be <= {maximum}, got {_show(value)}")
    return value


def check_number(name: str, value, minimum: float | None = None, maximum: float | None = None,
                 positive: bool = False, unit: str = "") -> float:
    """``value`` as a finite Python float (int, float or numpy scalar, not bool or str) within the bounds.

    Parameters
    ----------
    name : str
        The parameter's name, for the message.
    value : object
    minimum, maximum : float, optional
        Inclusive bounds.
    positive : bool
        Require > 0.
    unit : str
        Unit named in the message ("m", "deg").

    Raises
    ------
    InputTypeError
        For a value that is not a real number.
    InputError
        For NaN, infinity, or a value out of bounds.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        raise InputTypeError(f"{name}: expected a number, got {type(value).__name__} {_show(value)}")
    try:
        v = float(value)
    except OverflowError:  # a Python int beyond the float range
        raise InputError(f"{name}: {_show(value)} is too large for a number") from None
    suffix = f" {unit}" if unit else ""
    if not math.isfinite(v):
        raise InputError(f"{name}: expected a finite number{suffix}, got {_show(value)}")
    if positive and not v > 0:
        raise InputError(f"{name}: must be > 0{suffix}, got {v!r}")
    if minimum is not None and v < minimum:
        raise InputError(f"{name}: must be >= {minimum:g}{suffix}, got {v!r}")
    if maximum is not None and v > maximum:
        raise InputError(f"{name}: must be <= {maximum:g}{suffix}, got {v!r}")
    return v


def check_image_size(width, height, where: str = "image size") -> tuple[int, int]:
    """(width, height) [pixels] as ints within :data:`MAX_IMAGE_SIDE` and :data:`MAX_IMAGE_PIXELS`.

    Raises
    ------
    InputTypeError
        For a width or height that is not an integer.
    InputError
        For sizes below 1 or beyond the limits; the message names ``where``.
    """
    w = check_int(f"{where}: width", width, 1)
    h = check_int(f"{where}: height", height, 1)
    if w > MAX_IMAGE_SIDE or h > MAX_IMAGE_SIDE or w * h > MAX_IMAGE_PIXELS:
        raise InputError(
            f"{where}: {w} x {h} pixels is beyond the limit of {MAX_IMAGE_SIDE} pixels a side and "
            f"{MAX_IMAGE_PIXELS:,} pixels in all (4096 x 4096)"
        )
    return w, h


def check_grid_poses(poses: int, where: str) -> int:
    """``poses`` if within :data:`MAX_GRID_POSES`, else InputError naming ``where`` (the options that set it)."""
    if poses > MAX_GRID_POSES:
        raise InputError(f"{where}: {poses:,} poses is beyond the limit of {MAX_GRID_POSES:,}; use a coarser grid")
    return poses


#: Focal lengths [pixels] a camera may have: from a fisheye's fraction of a pixel to a long telephoto.
FOCAL_RANGE_PX = (1e-3, 1e7)


#: Camera-to-ceiling distances [m] an assumed flat ceiling may be at (``ceiling_distance_m`` of
#: :func:`omniloc.vision.detect`): from a millimetre to 10 km, far beyond any room a camera sees
#: beacons in, and far inside what squares of 3-D points in float64 allow.
CEILING_DISTANCE_RANGE_M = (1e-3, 1e4)


def check_ceiling_distance(value, name: str = "ceiling_distance_m") -> float:
    """``value`` [m] as a float within :data:`CEILING_DISTANCE_RANGE_M`.

    Raises
    ------
    InputTypeError
        For a value that is not a real number.
    InputError
        For NaN, infinity or a distance out of the range.
    """
    v = check_number(name, value, unit="m")
    lo, hi = CEILING_DISTANCE_RANGE_M
    if not lo <= v <= hi:
        raise InputError(f"{name}: the camera-to-ceiling distance must be in [{lo:g}, {hi:g}] m, got {v!r}")
    return v


def check_intrinsics(K, name: str = "K") -> np.ndarray:
    """``K`` as a float (3, 3) array: finite, fx and fy within :data:`FOCAL_RANGE_PX`, last row (0, 0, 1).

    Raises
    ------
    InputTypeError
        When ``K`` is not an array of numbers.
    InputError
        For a wrong shape, non-finite entries, focal lengths out of range or a wrong last row.
    """
    if isinstance(K, (str, bytes)):
        raise InputTypeError(f"{name}: expected a 3 x 3 matrix of numbers, got {type(K).__name__} {_show(K)}")
    try:
        m = np.array(K, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputTypeError(f"{name}: expected a 3 x 3 matrix of numbers, got {_show(K)}") from None
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise InputError(f"{name}: expected a finite 3 x 3 matrix, got {_show(m.tolist())}")
    lo, hi = FOCAL_RANGE_PX
    fx, fy = m[0, 0], m[1, 1]
    if not (lo <= fx <= hi and lo <= fy <= hi):
        raise InputError(f"{name}: focal lengths fx, fy must be in [{lo:g}, {hi:g}] pixels, got {float(fx)!r}, {float(fy)!r}")
    if not np.allclose(m[2], (0.0, 0.0, 1.0)):
        raise InputError(f"{name}: the last row of K must be 0, 0, 1, got {m[2].tolist()}")
    return m
