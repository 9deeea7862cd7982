"""Connected components (8-connectivity) of a binary mask, with their statistics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _labels as k
from ..errors import InputError

__all__ = ["Blobs", "find_blobs", "blobs_from_stats"]


@dataclass(frozen=True, eq=False)
class Blobs:
    """Statistics of the blobs of a mask, ordered by the raster position of each blob's first pixel.

    Attributes
    ----------
    area : ndarray (N,) int64
        Pixels in each blob.
    centroid : ndarray (N, 2) float64
        Mean pixel position (x, y) = (column, row) [pixels].
    bbox : ndarray (N, 4) int64
        Bounding box (x, y, w, h) [pixels]: first column, first row, width, height.
    """

    area: np.ndarray
    centroid: np.ndarray
    bbox: np.ndarray

    def __len__(self) -> int:
        return int(self.area.shape[0])


def blobs_from_stats(stats: np.ndarray) -> Blobs:
    """A :class:`Blobs` from kernel statistics rows (see ``_labels``)."""
    area = stats[:, k.AREA].copy()
    with np.errstate(invalid="ignore", divide="ignore"):
        centroid = np.stack([stats[:, k.SUM_X] / area, stats[:, k.SUM_Y] / area], axis=1)
    bbox = np.stack(
        [
            stats[:, k.X_MIN],
            stats[:, k.Y_MIN],
            stats[:, k.X_MAX] - stats[:, k.X_MIN] + 1,
            stats[:, k.Y_MAX] - stats[:, k.Y_MIN] + 1,
        ],
        axis=1,
    )
    return Blobs(area=area, centroid=centroid.reshape(-1, 2), bbox=bbox.reshape(-1, 4))


def find_blobs(mask) -> Blobs:
    """Find the 8-connected blobs of a binary mask.

    The result equals OpenCV's ``connectedComponentsWithStatsWithAlgorithm(mask,
    8, cv2.CV_32S, cv2.CCL_SAUF)`` without its background row: same order
    (raster position of each blob's first pixel), areas, boxes and centroids.

    Parameters
    ----------
    mask : array_like (H, W)
        Boolean mask, or any integer array where non-zero means foreground.
        It is not modified.

    Returns
    -------
    Blobs
        ``area`` (N,) [pixels], ``centroid`` (N, 2) as (x, y) [pixels],
        ``bbox`` (N, 4) as (x, y, w, h) [pixels].

    Raises
    ------
    ValueError
        If ``mask`` is not two-dimensional or not boolean or integer.

    Examples
    --------
    >>> import numpy as np
    >>> m = np.zeros((4, 6), bool); m[0, 0] = m[1, 1] = True; m[2:4, 3:6] = True
    >>> b = find_blobs(m)
    >>> b.area.tolist(), b.bbox.tolist()
    ([2, 6], [[0, 0, 2, 2], [3, 2, 3, 2]])
    """
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise InputError(f"mask: expected a 2-D (H, W) array, got shape {mask.shape}")
    if mask.dtype == np.bool_:
        flat = np.ascontiguousarray(mask).reshape(-1).view(np.uint8)
    elif np.issubdtype(mask.dtype, np.integer):
        flat = (mask != 0).reshape(-1).view(np.uint8)
    else:
        raise InputError(f"mask: expected a boolean or integer array, got dtype {mask.dtype}")
    height, width = mask.shape
    n8 = flat.shape[0] // 8
    words = flat[: 8 * n8].view(np.uint64) if n8 else np.zeros(0, np.uint64)
    return blobs_from_stats(k._mask_blobs(flat, words, height, width))
