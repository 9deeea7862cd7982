"""Checks that a written plot is a real picture, not just a file with a PNG signature."""

import numpy as np
from PIL import Image


def assert_real_plot(path, min_width: int = 300, min_height: int = 200, min_colours: int = 8) -> np.ndarray:
    """Assert that ``path`` is a PNG of at least the given size [px] with drawn content; return its pixels.

    Drawn content: at least ``min_colours`` distinct colours and at least 2 % of the pixels
    differing from the most common (background) colour, which an empty figure does not have.
    """
    with Image.open(path) as im:
        assert im.format == "PNG", f"{path}: not a PNG ({im.format})"
        rgb = np.asarray(im.convert("RGB"))
    h, w = rgb.shape[:2]
    assert w >= min_width and h >= min_height, f"{path}: {w} x {h} px is smaller than {min_width} x {min_height}"
    flat = rgb.reshape(-1, 3)
    colours, counts = np.unique(flat, axis=0, return_counts=True)
    assert len(colours) >= min_colours, f"{path}: only {len(colours)} colours"
    assert 1 - counts.max() / len(flat) >= 0.02, f"{path}: almost all background"
    return rgb
