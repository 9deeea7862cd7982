"""The detector's kernels compile as two disjoint halves, so two processes can compile them at
once into one cache (``omniloc._warmup``), with exactly the array types ``detect`` uses.

- Blob half: ``detect(rgb, None, K, white_balance=None, refine_centre=False)`` compiles the
  blob pass alone.
- Depth half: ``DetectOptions().colour_rule(rgb)`` (the automatic white balance),
  ``refine_centres(rgb, centres, radii)`` (the sub-pixel centres) and
  ``fit_ceiling_plane(depth, K, seeds=...)`` started from the beacons' disks (the block
  sums, the start plane and the block fit).

With an empty cache a process compiles exactly the entry points it calls, each for the
argument types it calls it with (numba compiles the callees inside them). So each step runs in
a fresh process over the suite's cache and records the entry points it called and their
signatures, whether it loaded them or compiled them: each half calls exactly its own kernels,
and ``detect(rgb, depth, K)`` calls nothing the two halves did not, with the same types, so
with both halves' kernels in the cache it compiles nothing.
"""

import json
import os
import subprocess
import sys
import textwrap

PROBE = textwrap.dedent("""
    import gc, json, sys
    import numpy as np
    from numba.core import event

    sys.path.insert(0, {tests!r})
    from naive_vision import paint_beacon
    from omniloc.geometry.camera import intrinsics
    from omniloc.vision import DetectOptions, detect, fit_ceiling_plane, refine_centres

    inner = set()  # (kernel, signature) compiled inside another kernel: callees, not entry points
    depth_of = [0]

    class Callees(event.Listener):
        def on_start(self, ev):
            if depth_of[0] > 0:
                inner.add((ev.data["dispatcher"].py_func.__qualname__, str(ev.data["args"])))
            depth_of[0] += 1

        def on_end(self, ev):
            depth_of[0] -= 1

    event.register("numba:compile", Callees())

    def called():  # every omniloc kernel of this process with a signature, compiled or loaded
        from numba.core.dispatcher import Dispatcher
        return {{(o.py_func.__qualname__, str(sig)) for o in gc.get_objects()
                if isinstance(o, Dispatcher) and o.py_func.__module__.startswith("omniloc.")
                for sig in o.overloads}}

    K = intrinsics(320, 240, 60.0)
    beacons = [((100.3, 90.6), (28.0, 18.0, 8.5), "123"), ((220.7, 150.2), (26.0, 17.0, 8.0), "312")]
    rgb = np.full((240, 320, 3), 220, np.uint8)
    for centre, radii, code in beacons:
        paint_beacon(rgb, centre, radii, code)
    depth = np.full((240, 320), 3.9, np.float32)
    step = sys.argv[1]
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
    print(json.dumps(sorted(called() - inner)))
""")

BLOB_HALF = ["_beacon_pass"]
DEPTH_HALF = ["_block_sums_rows", "_ceiling_gains", "_disk_seed_kernel", "_fit_plane_blocks", "_refine_centres"]


def _entry_points(step) -> set:
    """The (kernel, signature) pairs that ``step`` of :data:`PROBE` called, in a fresh process."""
    code = PROBE.format(tests=os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run([sys.executable, "-c", code, step], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    return {tuple(pair) for pair in json.loads(out.stdout.strip().splitlines()[-1])}


def test_the_two_halves_call_disjoint_kernels_and_detect_calls_only_theirs():
    blobs, depth = _entry_points("blobs"), _entry_points("depth")
    assert sorted(name for name, _ in blobs) == BLOB_HALF
    assert sorted(name for name, _ in depth) == DEPTH_HALF
    assert _entry_points("detect") <= blobs | depth
