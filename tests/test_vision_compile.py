"""The detector's kernels compile as two disjoint halves, so two processes can compile them at
once into one cache (``omniloc._warmup``), with exactly the array types ``detect`` uses.

- Blob half: ``detect(rgb, None, K, white_balance=None, refine_centre=False)`` compiles the
  blob pass alone.
- Depth half: ``DetectOptions().colour_rule(rgb)`` (the automatic white balance),
  ``refine_centres(rgb, centres, radii)`` (the sub-pixel centres) and
  ``fit_ceiling_plane(depth, K, seeds=...)`` started from the beacons' disks (the block
  sums, the start plane and the block fit).

Each half, in a fresh process with an empty cache, compiles exactly its own kernels; with both
halves' caches together, ``detect(rgb, depth, K)`` compiles nothing: everything it runs comes
from the cache.
"""

import json
import os
import shutil
import subprocess
import sys
import textwrap

PROBE = textwrap.dedent("""
    import json, sys
    import numpy as np
    from numba.core import event

    sys.path.insert(0, {tests!r})
    from naive_vision import paint_beacon
    from omniloc import _compile
    from omniloc.geometry.camera import intrinsics
    from omniloc.vision import DetectOptions, detect, fit_ceiling_plane, refine_centres

    compiled = []
    depth_of = [0]

    class Names(event.Listener):  # the outermost kernel of each compile
        def on_start(self, ev):
            if depth_of[0] == 0:
                compiled.append(ev.data["dispatcher"].py_func.__qualname__)
            depth_of[0] += 1

        def on_end(self, ev):
            depth_of[0] -= 1

    event.register("numba:compile", Names())
    K = intrinsics(320, 240, 60.0)
    beacons = [((100.3, 90.6), (28.0, 18.0, 8.5), "123"), ((220.7, 150.2), (26.0, 17.0, 8.0), "312")]
    rgb = np.full((240, 320, 3), 220, np.uint8)
    for centre, radii, code in beacons:
        paint_beacon(rgb, centre, radii, code)
    depth = np.full((240, 320), 3.9, np.float32)
    out = {{}}
    for step in sys.argv[1:]:
        compiled.clear()
        n0 = _compile.compiles()
        if step == "blobs":
            found = detect(rgb, None, K, white_balance=None, refine_centre=False)
            assert [d.code for d in found] == ["123", "312"], found
        elif step == "depth":
            DetectOptions().colour_rule(rgb)
            uv = refine_centres(rgb, [c for c, _, _ in beacons], [r[:2] for _, r, _ in beacons])
            assert np.abs(uv - [c for c, _, _ in beacons]).max() < 0.2, uv
            plane = fit_ceiling_plane(depth, K, seeds=[(c[0], c[1], r[0]) for c, r, _ in beacons])
            assert plane is not None and abs(plane.distance_m - 3.9) < 1e-3, plane
        else:
            found = detect(rgb, depth, K)
            assert [d.code for d in found] == ["123", "312"], found
            assert all(abs(d.point_camera[2] - 3.9) < 1e-3 for d in found), found
        out[step] = {{"kernels": sorted(compiled), "compiles": _compile.compiles() - n0}}
    print(json.dumps(out))
""")

BLOB_HALF = ["_beacon_pass"]
DEPTH_HALF = ["_block_sums_rows", "_ceiling_gains", "_disk_seed_kernel", "_fit_plane_blocks", "_refine_centres"]


def _run(cache_dir, *steps) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir))
    code = PROBE.format(tests=os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, "-c", code, *steps], env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_two_halves_compile_disjoint_kernels_that_detect_then_loads(tmp_path):
    blobs, depth = tmp_path / "blobs", tmp_path / "depth"
    assert _run(blobs, "blobs") == {"blobs": {"kernels": BLOB_HALF, "compiles": len(BLOB_HALF)}}
    assert _run(depth, "depth") == {"depth": {"kernels": DEPTH_HALF, "compiles": len(DEPTH_HALF)}}
    shutil.copytree(blobs, depth, dirs_exist_ok=True)  # as two processes compiling into one cache leave it
    assert _run(depth, "detect") == {"detect": {"kernels": [], "compiles": 0}}
