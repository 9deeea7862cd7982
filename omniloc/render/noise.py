"""Noise profiles of the simulated RGB-D camera: the whole model and its parameters.

A rendered frame starts exact: every pixel has the coverage-weighted colour of
what it sees (8-bit, pure (255, 0, 0) red etc.) and the exact planar depth. A
:class:`NoiseProfile` then turns it into what a real camera would deliver.

Colour, per pixel (u, v) and channel k, with clean value ``c_k`` in levels 0..255::

    g(u, v)  = gain * X(du) * Y(dv),   (du, dv) = p - p0
    X(du)    = (1 + gradient * n_x * du / rho) * (1 - vignetting * du^2 / rho^2)
    Y(dv)    = (1 + gradient * n_y * dv / rho) * (1 - vignetting * dv^2 / rho^2)
    m_k      = (1 - crosstalk) * c_k + crosstalk * mean(c_0, c_1, c_2)
    s_k      = g(u, v) * m_k + black_level
    out_k    = round(s_k + (colour_sd + colour_sd_rel * s_k) * N(0, 1)), clipped to 0..255

where ``p0`` is the principal point, ``rho`` the distance from it to the image
corner [pixels] and ``n`` a unit vector drawn uniformly for every frame (the
direction of the light's fall-off is not known to the camera). Uneven
illumination and vignetting therefore make a red disk darker towards the
image corners and on one side, and crosstalk makes it never exactly (255, 0, 0).
The illumination is separable in du and dv (a product of a column and a row
factor, one multiplication per byte): next to the radial fall-off
1 - vignetting * |p - p0|^2 / rho^2 it leaves the corners brighter by at most
vignetting^2 / 4 (1.6 % with the realistic profile), and the linear gradient
gains a cross term of at most gradient^2 / 4 (0.4 %), far inside what real
lenses and lights vary by.

Depth, per pixel with clean planar depth ``z`` [m]::

    z'  = z + depth_sd_coeff * z**2 * N(0, 1)            (stereo: sd grows with z squared)
    out = 0 with probability invalid_fraction, or when z' <= 0; else
          round(z' / depth_quantum) * depth_quantum

With the realistic defaults the depth sd is 0.003 * 16 = 0.048 m (1.2 %) at 4 m
and 0.5 % of the pixels are invalid.

Random numbers. The N(0, 1) deviates are read from :func:`normal_table`, a
fixed table of 2**19 standard normal draws (resolution 1/4096 sd). For every
frame a key is drawn from the caller's ``numpy.random.Generator``; each image
row reads contiguous windows of the table (colour, depth, dropouts) that start
at a position given by hashing (key, row), so rows and frames get independent
windows and the same Generator state gives the same frame, bit for bit. The
table is 1 MB so that it stays in a core's L2 cache: read from a bigger table's
L3 or memory, the deviates cost more than all the arithmetic of the noise.
A 640 x 480 frame reads 1.5 M deviates, so a table value turns up about three
times in a frame, at unrelated pixels (rows' windows overlap at random shifts);
neighbouring pixels, the channels of a pixel, depth and colour, and the same
pixel in two frames stay uncorrelated (tests/test_render.py checks them to 0.01).
Crosstalk is linear, so it is applied to the scene's colours before rendering,
which is the same as applying it to every pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import lru_cache

import numpy as np

from ..errors import InputError

__all__ = ["NoiseProfile", "NONE", "REALISTIC", "HARSH", "PROFILES", "NOISE_LEVELS", "noise_profile", "normal_table", "TABLE_SEED"]

#: Seed of the fixed table of normal deviates.
TABLE_SEED = 20240611
_TABLE_LENGTH = 2**19
_TABLE_SCALE = 4096.0


@dataclass(frozen=True)
class NoiseProfile:
    """Parameters of the camera noise model (see the module docstring for the formulas).

    Attributes
    ----------
    name : str
        Label used in reports.
    gain : float
        Exposure: brightness factor at the image centre [dimensionless].
    gradient : float
        Illumination gradient: relative brightness change from the image centre
        to the image corner along a random direction per frame [dimensionless].
    vignetting : float
        Relative fall-off of brightness at the image corners [dimensionless, 0..1).
    crosstalk : float
        Fraction of each channel replaced by the mean of the three [dimensionless, 0..1].
    black_level : float
        Offset added to every channel [8-bit levels].
    colour_sd : float
        Colour noise sd at zero signal [levels].
    colour_sd_rel : float
        Additional colour noise sd per level of signal [dimensionless].
    depth_sd_coeff : float
        Depth noise sd divided by the squared depth [1/m].
    invalid_fraction : float
        Probability that a depth pixel has no return (0) [dimensionless, 0..1).
    depth_quantum : float
        Depth resolution [m]; 0 keeps the exact float depth.
    wb_gain_sd : float
        White balance: sd of the natural log of each channel's gain [dimensionless]
        (0.15 makes gains of 0.75-1.35 common); see :mod:`omniloc.render.effects`.
    exposure_sd : float
        Auto-exposure: sd of the natural log of the exposure factor [dimensionless].
    drift_time_s : float
        Correlation time of the white-balance and exposure drift [s] when frames
        carry a time (``render(..., time_s=)``); without a time each frame draws anew.
    drift_seed : int
        Seed of the drift's path in time (the same seed, the same drift).
    exposure_time_s : float
        Exposure time [s] over which the robot's own motion blurs the image
        (``render(..., velocity=)``); 0: no motion blur.
    jpeg_quality : int
        JPEG quality 1-95 with 4:2:0 chroma subsampling (Pillow); 0: no JPEG.
    depth_holes : float
        Fraction of the depth image lost in clustered holes [0, 1).
    hole_radius_px : float
        Mean radius of a depth hole [pixels].
    flying_pixels : float
        Probability that a pixel at a depth edge takes a depth between its two sides [0, 1].
    """

    name: str = "custom"
    gain: float = 1.0
    gradient: float = 0.0
    vignetting: float = 0.0
    crosstalk: float = 0.0
    black_level: float = 0.0
    colour_sd: float = 0.0
    colour_sd_rel: float = 0.0
    depth_sd_coeff: float = 0.0
    invalid_fraction: float = 0.0
    depth_quantum: float = 0.0
    # --- camera effects (omniloc.render.effects); their defaults switch them off
    wb_gain_sd: float = 0.0
    exposure_sd: float = 0.0
    drift_time_s: float = 2.0
    drift_seed: int = 0
    exposure_time_s: float = 0.0
    jpeg_quality: int = 0
    depth_holes: float = 0.0
    hole_radius_px: float = 4.0
    flying_pixels: float = 0.0

    def __post_init__(self):
        self._check_effects()
        for f in fields(self):
            if f.name in ("name", "drift_seed", "jpeg_quality"):
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InputError(f"NoiseProfile.{f.name}: expected a finite number, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        for name in ("gain", "colour_sd", "colour_sd_rel", "depth_sd_coeff", "depth_quantum", "black_level"):
            if getattr(self, name) < 0:
                raise InputError(f"NoiseProfile.{name}: must be >= 0, got {getattr(self, name)!r}")
        if self.gain <= 0:
            raise InputError(f"NoiseProfile.gain: must be > 0, got {self.gain!r}")
        for name in ("vignetting", "invalid_fraction", "gradient"):
            if not 0 <= getattr(self, name) < 1:
                raise InputError(f"NoiseProfile.{name}: must be in [0, 1), got {getattr(self, name)!r}")
        if not 0 <= self.crosstalk <= 1:
            raise InputError(f"NoiseProfile.crosstalk: must be in [0, 1], got {self.crosstalk!r}")
        # derived once: a profile is immutable, and render() asks for these on every frame
        values = tuple(getattr(self, f.name) for f in fields(self))
        object.__setattr__(self, "_hash", hash(values))
        object.__setattr__(self, "_exact", all(getattr(self, f.name) == f.default for f in fields(self)
                                               if f.name != "name"))
        object.__setattr__(self, "_effects", bool(self.wb_gain_sd or self.exposure_sd or self.exposure_time_s
                                                  or self.jpeg_quality or self.depth_holes or self.flying_pixels))

    def __hash__(self) -> int:
        """The hash of the field values (as the dataclass's own), computed once."""
        return self._hash

    def _check_effects(self):
        for name in ("drift_seed", "jpeg_quality"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise InputError(f"NoiseProfile.{name}: expected an integer, got {value!r}")
            object.__setattr__(self, name, int(value))
        if not 0 <= self.jpeg_quality <= 95:
            raise InputError(f"NoiseProfile.jpeg_quality: must be 0 (off) or 1-95, got {self.jpeg_quality!r}")
        for name, lo, hi in (("wb_gain_sd", 0.0, 1.0), ("exposure_sd", 0.0, 1.0), ("exposure_time_s", 0.0, 1.0),
                             ("depth_holes", 0.0, 0.5), ("flying_pixels", 0.0, 1.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
                raise InputError(f"NoiseProfile.{name}: must be a number in [{lo:g}, {hi:g}], got {value!r}")
        for name in ("drift_time_s", "hole_radius_px"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < math.inf):
                raise InputError(f"NoiseProfile.{name}: must be a positive number, got {value!r}")

    @property
    def is_exact(self) -> bool:
        """True when the profile changes nothing (exact colours and depth)."""
        return self._exact

    @property
    def has_effects(self) -> bool:
        """True when any camera effect of :mod:`omniloc.render.effects` is switched on."""
        return self._effects


#: Exact colours and exact depth.
NONE = NoiseProfile(name="none")

#: What a consumer RGB-D (active stereo) camera gives indoors.
REALISTIC = NoiseProfile(
    name="realistic",
    gain=0.92,
    gradient=0.12,
    vignetting=0.25,
    crosstalk=0.08,
    black_level=6.0,
    colour_sd=2.0,
    colour_sd_rel=0.02,
    depth_sd_coeff=0.003,
    invalid_fraction=0.005,
    depth_quantum=0.001,
)

#: Everything a real camera does at once, each effect at a level real cameras reach: the
#: realistic sensor with white balance and exposure drifting (log-sd 0.15 and 0.3 over ~2 s),
#: 1/60 s exposure (motion blur), JPEG quality 75 with 4:2:0 chroma, a stereo depth noise of
#: 1.6 % at 4 m, 2 % of the depth in holes, and flying pixels at half the depth-edge pixels.
HARSH = replace(
    REALISTIC,
    name="harsh",
    depth_sd_coeff=0.004,
    wb_gain_sd=0.15,
    exposure_sd=0.3,
    drift_time_s=2.0,
    exposure_time_s=1.0 / 60.0,
    jpeg_quality=75,
    depth_holes=0.02,
    hole_radius_px=4.0,
    flying_pixels=0.5,
)

#: Profiles by the names the command line accepts.
PROFILES = {"none": NONE, "realistic": REALISTIC, "harsh": HARSH}
#: The names of the noise levels, in order of severity: the one list every command and config accepts.
NOISE_LEVELS = tuple(PROFILES)


def noise_profile(noise) -> NoiseProfile:
    """The profile named ``noise`` ("none", "realistic", "harsh"), or ``noise`` itself when it is a NoiseProfile."""
    if isinstance(noise, NoiseProfile):
        return noise
    if isinstance(noise, str) and noise in PROFILES:
        return PROFILES[noise]
    raise InputError(f"noise: expected one of {', '.join(repr(k) for k in PROFILES)} or a NoiseProfile, got {noise!r}")


@lru_cache(maxsize=2)
def normal_table(length: int = _TABLE_LENGTH) -> np.ndarray:
    """Read-only int16 table of ``round(4096 * N(0, 1))`` draws (clipped to +-8 sd), seed TABLE_SEED."""
    gen = np.random.default_rng(TABLE_SEED)
    t = gen.standard_normal(length, dtype=np.float32)
    t *= _TABLE_SCALE  # in place: this runs once per process, and a start-up cost users feel
    np.clip(t, -32767, 32767, out=t)
    np.rint(t, out=t)
    out = t.astype(np.int16)
    out.setflags(write=False)
    return out


def apply_crosstalk(rgb, crosstalk: float) -> np.ndarray:
    """Colours (..., 3) [levels] with the fraction ``crosstalk`` of each channel replaced by the mean of the three."""
    rgb = np.asarray(rgb, dtype=float)
    return (1.0 - crosstalk) * rgb + crosstalk * rgb.mean(axis=-1, keepdims=True)
