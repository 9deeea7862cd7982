"""The renderer beside a memory copy of the same bytes (the floor any renderer sits on)."""

import numpy as np
import pytest

import common


@pytest.fixture(scope="module")
def scene():
    from omniloc.world.model import default_world

    return default_world(), common.poses(16)


@pytest.mark.benchmark(group="render")
@pytest.mark.parametrize("noise", ["none", "realistic"])
@pytest.mark.parametrize("parallel", [None, False], ids=["default-threads", "calling-thread"])
def test_render(run, scene, noise, parallel):
    from omniloc.render import render

    world, poses = scene
    rng = np.random.default_rng(0)
    run(lambda p: render(world, p, noise=noise, rng=rng, parallel=parallel), poses)


@pytest.mark.benchmark(group="render")
def test_render_reference_memory_copy(run, frames):
    frame = frames[0]
    rgb, depth = np.empty_like(frame.rgb), np.empty_like(frame.depth)

    def copy(f):
        np.copyto(rgb, f.rgb)
        np.copyto(depth, f.depth)

    run(copy, frames)
