"""Beacon detection in RGB-D images: segmentation, blobs, grouping, decoding, measurement.

``detect(rgb, depth, K, **options) -> list[Detection]`` is the whole pipeline;
the pieces are public for users who need them on their own.
"""

from .blobs import Blobs, find_blobs
from .detect import DetectOptions, ceiling_plane, detect
from .detection import Detection
from .grouping import BeaconBlobs, GroupingParams, group_beacons
from .measure import CeilingPlane, bearing, fit_ceiling_plane, point_on_plane, refine_centres
from .segmentation import SegmentationParams, colour_masks, segment

__all__ = [
    "Blobs",
    "find_blobs",
    "Detection",
    "DetectOptions",
    "detect",
    "ceiling_plane",
    "SegmentationParams",
    "segment",
    "colour_masks",
    "GroupingParams",
    "BeaconBlobs",
    "group_beacons",
    "CeilingPlane",
    "fit_ceiling_plane",
    "bearing",
    "point_on_plane",
    "refine_centres",
]
