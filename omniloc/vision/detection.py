"""The result of detecting one beacon in an RGB-D frame."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Detection"]


@dataclass(frozen=True)
class Detection:
    """One decoded beacon in an image.

    Attributes
    ----------
    code : str
        Colours from the largest disk to the smallest: 1 red, 2 green, 3 blue.
    u, v : float
        Sub-pixel image position of the beacon centre [pixels] (column, row).
    radii_px : tuple of float
        Apparent radius of each disk, largest first [pixels].
    bearing : tuple of float
        Unit vector from the optical centre through (u, v), camera frame.
    point_camera : tuple of float or None
        Beacon centre in the camera frame [m]; None when there is no range.
    range_m : float or None
        Distance from the optical centre to the beacon centre [m]; None when unknown.
    normal_camera : tuple of float or None
        Unit normal of the ceiling plane around the beacon, camera frame,
        pointing from the camera towards the ceiling (z > 0 for an upright
        camera); None when depth gave no plane.
    n_pixels : int
        Pixels in all of the beacon's rings.
    """

    code: str
    u: float
    v: float
    radii_px: tuple[float, ...]
    bearing: tuple[float, float, float]
    point_camera: tuple[float, float, float] | None
    range_m: float | None
    normal_camera: tuple[float, float, float] | None
    n_pixels: int

    def to_dict(self) -> dict:
        """JSON-ready dict with the keys of ``omniloc detect --json``."""
        return {
            "code": self.code,
            "u": self.u,
            "v": self.v,
            "radii_px": list(self.radii_px),
            "bearing": list(self.bearing),
            "point_camera": None if self.point_camera is None else list(self.point_camera),
            "range_m": self.range_m,
            "normal_camera": None if self.normal_camera is None else list(self.normal_camera),
            "n_pixels": self.n_pixels,
        }
