"""The plot check rejects what a broken plot would be: blank, tiny, or not a PNG."""

import numpy as np
import pytest
from PIL import Image

from plot_checks import assert_real_plot


def _save(path, rgb, fmt="PNG"):
    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(path, format=fmt)
    return path


def test_blank_tiny_and_non_png_pictures_fail(tmp_path):
    with pytest.raises(AssertionError, match="colours|background"):
        assert_real_plot(_save(tmp_path / "blank.png", np.full((400, 600, 3), 255)))
    with pytest.raises(AssertionError, match="smaller"):
        assert_real_plot(_save(tmp_path / "tiny.png", np.random.default_rng(0).integers(0, 255, (50, 50, 3))))
    with pytest.raises(AssertionError, match="not a PNG"):
        assert_real_plot(_save(tmp_path / "x.png", np.random.default_rng(0).integers(0, 255, (400, 600, 3)), "JPEG"))


def test_a_drawn_picture_passes(tmp_path):
    rgb = np.full((400, 600, 3), 255)
    rgb[100:300, 100:500] = np.random.default_rng(1).integers(0, 255, (200, 400, 3))
    assert assert_real_plot(_save(tmp_path / "ok.png", rgb)).shape == (400, 600, 3)
