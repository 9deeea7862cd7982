"""Rendering large worlds: only the beacons that can be in view reach the kernels, and the frame is unchanged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from omniloc.render import Camera, render
from omniloc.render import renderer
from omniloc.world.model import load_world

WAREHOUSE = load_world(Path(__file__).resolve().parents[1] / "examples" / "warehouse.toml")


@pytest.mark.parametrize("pose, kw", [
    ((3.0, -2.0, 0.4), {}),
    ((-12.0, 5.5, 2.0), {"noise": "realistic", "rng_seed": 1}),
    ((8.0, 1.0, -1.0), {"tilt": (8.0, -6.0)}),
    ((0.5, 0.5, 0.3), {"lens": (0.1, -0.2, 0.001, 0.001, 0.0)}),
    ((-4.0, -3.0, 1.0), {"noise": "harsh", "rng_seed": 2, "velocity": (1.5, 0.5, 2.0)}),
])
def test_culling_leaves_the_frame_unchanged(monkeypatch, pose, kw):
    assert len(WAREHOUSE.beacons) > 400
    camera = Camera.from_params(WAREHOUSE.camera).with_tilt(kw.pop("tilt", (0.0, 0.0)))
    if "lens" in kw:
        camera = camera.with_distortion(kw.pop("lens"))
    seed = kw.pop("rng_seed", 0)
    culled = render(WAREHOUSE, pose, camera=camera, rng=np.random.default_rng(seed), **kw)
    monkeypatch.setattr(renderer, "CULL_MIN_BEACONS", 10**9)
    full = render(WAREHOUSE, pose, camera=camera, rng=np.random.default_rng(seed), **kw)
    np.testing.assert_array_equal(culled.rgb, full.rgb)
    np.testing.assert_array_equal(culled.depth, full.depth)
    monkeypatch.undo()
    assert np.any(culled.rgb[..., 2] > 200)  # beacons in view


def test_only_beacons_in_reach_are_kept():
    camera = Camera.from_params(WAREHOUSE.camera)
    arrays = renderer._scene_of(WAREHOUSE)[0]
    kept = renderer._in_reach(WAREHOUSE, camera, np.array([0.0, 0.0, 0.0]), arrays, (0.0, 0.0, 0.0))
    n = len(kept[0])
    assert 0 < n < 0.1 * len(WAREHOUSE.beacons)
    d = np.hypot(kept[0][:, 0], kept[0][:, 1])
    reach = renderer._reach_of_camera(camera, WAREHOUSE.room.height)
    assert d.max() <= reach + kept[4].max() + 1e-9
    # every beacon left out is beyond the reach
    centres = arrays[0]
    dist = np.hypot(centres[:, 0], centres[:, 1])
    assert np.sum(dist <= reach + arrays[4].max()) == n
