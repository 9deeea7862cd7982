"""What the benchmark scripts and the pytest-benchmark suite share: the frames, and each stage
of the detector beside the OpenCV or numpy code that does the same job.

Everything here takes rendered frames of the default world (640 x 480, noise
"realistic", poses drawn with a fixed seed), so every benchmark times the same inputs.
"""

from __future__ import annotations

import functools

import numpy as np

#: RGB ranges for the OpenCV / scipy pipelines (they work on realistic renders).
LOWER = [(100, 0, 0), (0, 100, 0), (0, 0, 100)]
UPPER = [(255, 110, 110), (110, 255, 110), (110, 110, 255)]


def poses(n: int, seed: int = 7, world=None) -> list:
    """``n`` robot poses (x, y, theta) drawn uniformly 0.3 m inside the default corridor's walls."""
    from omniloc.world.model import default_world

    world = world or default_world()
    rng = np.random.default_rng(seed)
    hx, hy = world.room.length / 2 - 0.3, world.room.width / 2 - 0.3
    return [(rng.uniform(-hx, hx), rng.uniform(-hy, hy), rng.uniform(-np.pi, np.pi)) for _ in range(n)]


@functools.lru_cache(maxsize=4)
def frames(n: int, seed: int = 7, noise: str = "realistic") -> tuple:
    """``n`` rendered frames of the default world at :func:`poses` (``seed`` also seeds the noise)."""
    from omniloc.render.renderer import render
    from omniloc.world.model import default_world

    world = default_world()
    rng = np.random.default_rng(seed)
    return tuple(render(world, p, noise=noise, rng=rng) for p in poses(n, seed, world))


def opencv_pipeline(cv2, algorithm=None):
    """Three ``cv2.inRange`` and three ``cv2.connectedComponentsWithStats`` on ``frame.rgb``:
    OpenCV's segmentation and labelling, no grouping and no depth work."""
    def run(frame):
        for lo, hi in zip(LOWER, UPPER):
            mask = cv2.inRange(frame.rgb, lo, hi)
            if algorithm is None:
                cv2.connectedComponentsWithStats(mask, connectivity=8)
            else:
                cv2.connectedComponentsWithStatsWithAlgorithm(mask, 8, cv2.CV_32S, algorithm)
    return run


def opencv_in_range(cv2):
    """The three colour masks of ``frame.rgb`` with ``cv2.inRange`` (OpenCV's segmentation)."""
    def run(frame):
        return [cv2.inRange(frame.rgb, lo, hi) for lo, hi in zip(LOWER, UPPER)]
    return run


def scipy_pipeline(frame):
    """Three masks with numpy, ``ndimage.label``, ``find_objects`` and ``center_of_mass``."""
    from scipy import ndimage

    rgb = frame.rgb
    structure = np.ones((3, 3), bool)
    for lo, hi in zip(LOWER, UPPER):
        mask = np.all((rgb >= lo) & (rgb <= hi), axis=2)
        labels, n = ndimage.label(mask, structure=structure)
        if n:
            ndimage.find_objects(labels)
            ndimage.center_of_mass(mask, labels, np.arange(1, n + 1))


def coloured_mask(frame) -> np.ndarray:
    """The mask of every pixel ``segment`` calls red, green or blue (``find_blobs``' input), uint8 0/1."""
    from omniloc.vision import segment

    return (segment(frame.rgb) != 0).view(np.uint8)


def blob_stats(frame) -> np.ndarray:
    """The blob statistics rows ``group_beacons`` takes, as ``detect`` makes them."""
    from omniloc.vision import _labels
    from omniloc.vision.detect import DetectOptions

    opts = DetectOptions()
    stats, _ = _labels._detect_blobs(frame.rgb, tuple(opts.colour_rule(frame.rgb)), int(opts.sample_step),
                                     int(opts.tile_px))
    return stats


def numpy_plane_fit(frame) -> np.ndarray:
    """Least squares of the plane 1/z = a x + b y + c through every valid pixel (numpy's
    ``lstsq``, no robustness): the reference of the ceiling-plane fit."""
    depth = frame.depth
    K = frame.camera.K
    h, w = depth.shape
    v, u = np.nonzero(depth > 0)
    z = depth[v, u].astype(float)
    x = (u - K[0, 2]) / K[0, 0]
    y = (v - K[1, 2]) / K[1, 1]
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    return np.linalg.lstsq(A, 1.0 / z, rcond=None)[0]
