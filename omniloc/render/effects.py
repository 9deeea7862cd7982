"""Camera effects beyond sensor noise: the troubles real cameras make, each switched on by one parameter.

Each effect is a field of :class:`~omniloc.render.noise.NoiseProfile` (all off by
default; the profile ``"harsh"`` switches every one on) and is applied by
:func:`omniloc.render.render`:

White balance and exposure (``wb_gain_sd``, ``exposure_sd``, ``drift_time_s``).
A camera's automatic white balance and exposure set per-channel gains and an
exposure factor from the scene, and they wander from frame to frame as the
view changes. Modelled as gains ``exp(sd * z(t))`` with z a stationary Gaussian
process of unit variance and correlation ``exp(-dt^2 / (2 tau^2))``, tau =
``drift_time_s`` (random Fourier features: 16 cosines with frequencies drawn
from N(0, 1/tau^2) and uniform phases, seeded by ``drift_seed``), one process
per channel and one for the exposure. A frame rendered with ``time_s`` takes
the value of the path at that time (the same seed and time, the same gains);
without a time each frame draws z ~ N(0, 1) from the caller's Generator. The
gains scale the scene's light before the sensor noise and the 8-bit clipping,
so a bright frame saturates as a real one does. Casts of 0.7-1.3 per channel
are what uncalibrated cameras leave under mixed indoor lights (the issue that
asked for this measured 1.25 / 1.0 / 0.7 and 0.8 / 0.95 / 1.2).

Motion blur (``exposure_time_s``, with ``render(..., velocity=)``). A pixel
integrates the light over the exposure; while the robot moves, the image of the
ceiling moves across it (Potmesil and Chakravarty, "Modeling motion blur in
computer-generated images", SIGGRAPH 1983: the image is the time average of
the scene over the shutter interval). The frame is the mean of clean frames at
poses along the robot's constant twist over [t - T/2, t + T/2], enough of them
that the image moves at most 1/4 pixel between two; depth is the mid-exposure
frame's; the sensor noise is applied once, to the mean.

JPEG (``jpeg_quality``). Encoded and decoded with Pillow at the given quality
with 4:2:0 chroma subsampling (``subsampling=2``: Cb and Cr at half resolution
in both directions, ITU-T T.81 / JFIF), what most cameras and recorders write:
coloured edges bleed over about two pixels and the 8 x 8 blocks quantise.

Stereo depth (``depth_sd_coeff`` in the sensor model, ``depth_holes``,
``hole_radius_px``, ``flying_pixels``). An active stereo camera's axial error
grows with the square of the distance, sd = z^2 * (disparity error) / (f *
baseline) (Grunnet-Jepsen, Sweetser and Woodfill, "Best-known methods for
tuning Intel RealSense D400 depth cameras for best performance", Intel 2018;
Khoshelham and Elberink, "Accuracy and resolution of Kinect depth data for
indoor mapping applications", Sensors 12(2), 2012), which is the sensor model's
``depth_sd_coeff * z^2``. Matching fails in patches (low texture, glare): holes
are discs of radius ~ ``hole_radius_px`` placed at random until about
``depth_holes`` of the image is lost. At a depth edge the matching window
straddles both surfaces and returns depths between them, "flying pixels"
(Sabov and Krueger, "Identification and correction of flying pixels in range
camera data", SCCG 2008): each pixel next to a jump of more than 5 % of its
depth takes, with probability ``flying_pixels``, a depth uniformly between its
own and its neighbour's.

Lens distortion is the camera's own (``Camera.distortion``); to render through
another lens than the one a camera file tells the localizer, pass
``camera.with_distortion(...)`` to render and write the other camera's file.
"""

from __future__ import annotations

import io
import math

import numpy as np

from ..errors import InputError
from ..geometry.se2 import integrate_twist

__all__ = ["drift_gains", "blur_offsets", "jpeg_round_trip", "depth_holes", "flying_pixels"]

_FEATURES = 16
_EDGE_JUMP = 0.05  # a depth edge: neighbours differing by more than this fraction of the depth


def _drift_z(seed: int, tau: float, time_s: float) -> np.ndarray:
    """Four unit-variance Gaussian-process values at ``time_s``: red, green, blue gain and exposure."""
    g = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x5EED])
    omega = g.standard_normal((4, _FEATURES)) / tau
    phase = g.uniform(0.0, 2.0 * math.pi, (4, _FEATURES))
    return math.sqrt(2.0 / _FEATURES) * np.cos(omega * time_s + phase).sum(axis=1)


def drift_gains(profile, rng, time_s=None) -> tuple[float, tuple[float, float, float]]:
    """Exposure factor and white-balance gains (r, g, b) of one frame.

    Parameters
    ----------
    profile : NoiseProfile
        Uses ``wb_gain_sd``, ``exposure_sd``, ``drift_time_s``, ``drift_seed``.
    rng : numpy.random.Generator
        Draws the gains when ``time_s`` is None (4 normal draws, only when the drift is on).
    time_s : float, optional
        Time of the frame [s]: the gains follow one smooth path in time (see the module docstring).

    Returns
    -------
    exposure : float
        Multiplies the profile's ``gain``.
    gains : tuple of 3 float
        Per-channel white-balance gains.
    """
    if not (profile.wb_gain_sd or profile.exposure_sd):
        return 1.0, (1.0, 1.0, 1.0)
    if time_s is None:
        z = rng.standard_normal(4)
    else:
        t = float(time_s)
        if not math.isfinite(t):
            raise InputError(f"time_s: must be a finite time in seconds, got {time_s!r}")
        z = _drift_z(profile.drift_seed, profile.drift_time_s, t)
    wb = np.exp(profile.wb_gain_sd * z[:3])
    return float(math.exp(profile.exposure_sd * z[3])), (float(wb[0]), float(wb[1]), float(wb[2]))


def blur_offsets(velocity, exposure_time_s: float, pixels_per_m: float, radius_px: float) -> np.ndarray:
    """Times [s] relative to mid-exposure at which to render the sub-frames of a motion-blurred frame.

    An odd count, symmetric about 0 (so the middle one is the mid-exposure
    frame), spaced so that the image moves at most 1/4 pixel from one to the
    next: ``pixels_per_m`` converts the speed on the ceiling to pixels,
    ``radius_px`` the turn rate (the image corner's distance from the centre).
    At most 61 sub-frames.
    """
    vx, vy, w = (float(v) for v in velocity)
    shift = exposure_time_s * (math.hypot(vx, vy) * pixels_per_m + abs(w) * radius_px)
    n = min(max(int(math.ceil(shift / 0.25)), 0), 60)
    n += n % 2  # even intervals: an odd number of samples with one at mid-exposure
    if n == 0:
        return np.zeros(1)
    return (np.arange(n + 1) / n - 0.5) * exposure_time_s


def blur_poses(pose, velocity, offsets) -> list:
    """Robot poses [m, m, rad] at ``offsets`` [s] from ``pose`` under the constant body twist ``velocity``."""
    return [integrate_twist(pose, velocity, float(dt)) for dt in offsets]


def jpeg_round_trip(rgb: np.ndarray, quality: int) -> np.ndarray:
    """``rgb`` (H, W, 3) uint8 after JPEG at ``quality`` (1-95) with 4:2:0 chroma, decoded again (Pillow)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="JPEG", quality=int(quality), subsampling=2)
    buf.seek(0)
    with Image.open(buf) as im:
        return np.asarray(im.convert("RGB")).copy()


def depth_holes(depth: np.ndarray, fraction: float, radius_px: float, rng) -> np.ndarray:
    """``depth`` with discs of zeros (invalid) covering about ``fraction`` of the image.

    Disc centres are uniform over the image, radii uniform in [0.5, 1.5]
    ``radius_px``; discs are added until the lost fraction reaches ``fraction``.
    Draws from ``rng``: a fixed-size batch of centres and radii.
    """
    out = np.array(depth, dtype=np.float32)
    if fraction <= 0:
        return out
    H, W = out.shape
    n = 4 * int(fraction * H * W / (math.pi * radius_px**2)) + 16  # room for the overlaps
    discs = rng.random((n, 3))
    discs[:, 0] *= H
    discs[:, 1] *= W
    discs[:, 2] = radius_px * (0.5 + discs[:, 2])
    _kernels().holes(out, discs, fraction * H * W)
    return out


def flying_pixels(depth: np.ndarray, probability: float, rng) -> np.ndarray:
    """``depth`` where each pixel at a depth edge takes, with ``probability``, a depth between its and a neighbour's.

    A depth edge: a 4-neighbour (both valid) differs by more than 5 % of the
    pixel's depth. The new depth is uniform between the pixel's and that
    neighbour's (the one with the largest jump). The random numbers come from a
    counter-based hash of each pixel's index and a key drawn from ``rng``.
    """
    z = np.array(depth, dtype=np.float32)
    if probability <= 0:
        return z
    key = np.uint64(rng.integers(0, 2**63, dtype=np.int64))
    _kernels().flying(np.array(depth, dtype=np.float32), z, float(probability), _EDGE_JUMP, key)
    return z


def _kernels():
    from . import _effects

    return _effects
