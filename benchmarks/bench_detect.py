"""Speed of ``omniloc.vision.detect`` against the OpenCV and scipy pipelines a user would write.

On the same rendered 640 x 480 frames (default world, random poses, noise
"realistic"), in one process, after JIT warm-up, it prints the median time per
frame of:

- omniloc ``detect`` with depth (segmentation, blobs, grouping, decoding,
  sub-pixel centres, ceiling-plane fit, ranges) by default, with ``parallel=True``
  and ``parallel=False``, with the depth pass on every 4th row, and without depth;
- OpenCV: three ``cv2.inRange`` plus three ``cv2.connectedComponentsWithStats``,
  with the default algorithm and with ``cv2.CCL_BBDT``, with 1 and 2 threads
  (segmentation and blobs only: no grouping, no depth);
- scipy: three masks, ``ndimage.label`` plus ``find_objects`` and ``center_of_mass``;
- ``find_blobs`` alone against ``cv2.connectedComponentsWithStats`` on the same mask;

and the ratio of omniloc to the fastest OpenCV configuration. The pipelines
take turns frame by frame, in a shuffled order, so on a busy machine they all see
the same load and none always runs just after the same other one.
The JIT compile time is measured in a fresh subprocess with an empty numba
cache. The same stages as a pytest-benchmark suite: ``pytest benchmarks/ --benchmark-only``.

    python benchmarks/bench_detect.py [--frames 40] [--rounds 15]

``--hash N`` instead prints a hash of every detection on rendered frames (N per set: noise
none and realistic, a tilted camera, worlds of 2, 4, 5, 6 and mixed ring counts; each frame
with several options, without depth, and with writable float64 depth), so that two versions
of the detector can be compared: equal hashes, equal detections.
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time

import numpy as np

from omniloc.vision import detect, find_blobs, segment

from common import LOWER, UPPER, opencv_pipeline, scipy_pipeline  # noqa: F401  (shared with the pytest suite)
from common import frames as _frames


def frames(n: int, seed: int = 7):
    return list(_frames(n, seed))


def median_ms(fn, items, rounds: int) -> float:
    """Median over ``rounds`` x ``len(items)`` calls of the time of one call ``fn(item)`` [ms]."""
    return interleaved_ms({"": fn}, items, rounds)[""]


def interleaved_ms(fns: dict, items, rounds: int, seed: int = 0) -> dict:
    """Median time [ms] of one call of each function in ``fns`` on each item, the functions
    taking turns on every item in an order shuffled afresh for each item (seeded), so that
    all of them see the same load of a busy machine and each is as often the first on an
    item, or the next after any other, as the rest: a fixed cycle would always run the same
    function right after the same other one (an OpenCV pipeline that sweeps the caches, say),
    and bias its time.
    A function may be given as (setup, fn): ``setup()`` runs untimed before each call."""
    times = {name: [] for name in fns}
    order = list(fns)
    rng = random.Random(seed)
    for _ in range(rounds):
        for item in items:
            rng.shuffle(order)
            for name in order:
                fn = fns[name]
                setup, call = fn if isinstance(fn, tuple) else (None, fn)
                if setup is not None:
                    setup()
                t0 = time.perf_counter()
                call(item)
                times[name].append(time.perf_counter() - t0)
    return {name: 1e3 * float(np.median(t)) for name, t in times.items()}


def compile_time_s() -> float:
    """Seconds of the first ``detect`` call in a fresh process with an empty numba cache."""
    code = ("import time; t = time.perf_counter(); from omniloc import _warmup; _warmup.run_task('vision'); "
            "print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _ring_world(counts):
    """A 4 x 3 x 3 m room with five beacons of the ring counts ``counts`` (cycled) under the camera."""
    from omniloc.world.model import Beacon, CameraParams, Room, World, valid_codes

    spots = ((-0.55, -0.4), (0.55, -0.4), (-0.55, 0.4), (0.55, 0.4), (0.0, 0.0))
    beacons = []
    for i, (x, y) in enumerate(spots):
        n = counts[i % len(counts)]
        beacons.append(Beacon(valid_codes(n)[(7 * i) % len(valid_codes(n))], x, y,
                              tuple(0.2 * (n - j) / n for j in range(n))))
    return World(room=Room(4.0, 3.0, 3.0), beacons=tuple(beacons),
                 camera=CameraParams(width=640, height=480, hfov_deg=70.0, mount_height=0.3))


#: The options each frame of ``--hash`` is detected with (besides no depth and float64 depth).
HASH_OPTIONS = ({}, {"parallel": True}, {"parallel": False}, {"depth_row_step": 4}, {"refine_centre": False},
                {"white_balance": None})


def detection_hashes(n: int) -> list:
    """(set name, frames, sha256 hex of the detections' reprs) of each set of ``--hash``."""
    import hashlib

    from omniloc.geometry.camera import Camera
    from omniloc.render.renderer import render
    from omniloc.world.model import default_world

    from common import poses

    world = default_world()
    tilted = Camera.from_params(world.camera).with_tilt((1.5, -1.0))
    sets = [(f"default, noise {noise}", world, None, noise, poses(n, 1 + i))
            for i, noise in enumerate(("none", "realistic"))]
    sets.append(("tilted camera", world, tilted, "realistic", poses(n, 3)))
    for counts in ((2,), (4,), (5,), (6,), (2, 3, 4, 5, 6)):
        rw = _ring_world(counts)
        rng = np.random.default_rng(4)
        ps = [(rng.uniform(-0.8, 0.8), rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi))
              for _ in range(max(2, n // 4))]
        sets.append((f"rings {counts}", rw, None, "realistic", ps))
    out = []
    for name, w, camera, noise, ps in sets:
        h = hashlib.sha256()
        rng = np.random.default_rng(11)
        for p in ps:
            f = render(w, p, noise=noise, rng=rng, camera=camera)
            for options in HASH_OPTIONS:
                h.update(repr(detect(f.rgb, f.depth, f.camera.K, **options)).encode())
            h.update(repr(detect(f.rgb, None, f.camera.K, ceiling_distance_m=3.5)).encode())
            h.update(repr(detect(np.array(f.rgb), np.array(f.depth, dtype=np.float64), f.camera.K)).encode())
        out.append((name, len(ps), h.hexdigest()))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--no-compile", action="store_true", help="skip the fresh-process compile timing")
    parser.add_argument("--hash", type=int, metavar="N", help="print the detections' hashes on N frames per set")
    args = parser.parse_args(argv)
    if args.hash is not None:
        for name, count, digest in detection_hashes(args.hash):
            print(f"{name:28s} {count:4d} frames  {digest[:16]}")
        return 0

    fs = frames(args.frames)
    K = fs[0].camera.K
    t0 = time.perf_counter()
    detect(fs[0].rgb, fs[0].depth, K)
    warm = time.perf_counter() - t0
    n_found = sum(len(detect(f.rgb, f.depth, K)) for f in fs)

    try:
        import cv2
    except ImportError:
        cv2 = None
    fns = {
        "omniloc detect (with depth)": lambda f: detect(f.rgb, f.depth, K),
        "omniloc detect (with depth, parallel=True: a helper thread)": lambda f: detect(f.rgb, f.depth, K, parallel=True),
        "omniloc detect (with depth, parallel=False: as the default)": lambda f: detect(f.rgb, f.depth, K,
                                                                                      parallel=False),
        "omniloc detect (with depth, depth_row_step=4)": lambda f: detect(f.rgb, f.depth, K, depth_row_step=4),
        "omniloc detect (no depth)": lambda f: detect(f.rgb, None, K),
    }
    opencv_names = []
    if cv2 is not None:
        threads = cv2.getNumThreads()
        for n_threads in (1, 2):
            for name, algo in (("default", None), ("CCL_BBDT", cv2.CCL_BBDT)):
                key = f"opencv inRange x3 + CC {name}, {n_threads} thread(s)"
                fns[key] = (lambda n=n_threads: cv2.setNumThreads(n), opencv_pipeline(cv2, algo))
                opencv_names.append(key)
    results = interleaved_ms(fns, fs, args.rounds)
    opencv = {name: results[name] for name in opencv_names}
    if cv2 is not None:
        cv2.setNumThreads(threads)
    try:
        results["scipy ndimage.label + find_objects + centroids"] = median_ms(scipy_pipeline, fs, max(2, args.rounds // 5))
    except ImportError:
        pass

    print(f"{args.frames} realistic 640 x 480 frames of the default world, {n_found / len(fs):.1f} beacons per frame; "
          f"medians over {args.rounds} rounds")
    for name, ms in results.items():
        print(f"  {name:56s} {ms:8.3f} ms/frame")
    if opencv:
        best = min(opencv, key=opencv.get)
        for name in [n for n in results if n.startswith("omniloc")]:
            print(f"  ratio {name} / fastest OpenCV ({best}): {results[name] / opencv[best]:.3f} (target <= 0.25)")

    # find_blobs alone on the union mask of the coloured pixels
    masks = [segment(f.rgb) != 0 for f in fs]
    fns = {"find_blobs": find_blobs}
    if cv2 is not None:
        m8 = {id(m): m.view(np.uint8) for m in masks}
        for n_threads in (1, 2):
            fns[f"cv2 CC default {n_threads}"] = (lambda n=n_threads: cv2.setNumThreads(n),
                                                  lambda m: cv2.connectedComponentsWithStats(m8[id(m)], connectivity=8))
            fns[f"cv2 CC SAUF {n_threads}"] = (lambda n=n_threads: cv2.setNumThreads(n),
                                               lambda m: cv2.connectedComponentsWithStatsWithAlgorithm(
                                                   m8[id(m)], 8, cv2.CV_32S, cv2.CCL_SAUF))
    blob_ms = interleaved_ms(fns, masks, args.rounds)
    fb = blob_ms["find_blobs"]
    print(f"  find_blobs on the coloured-pixel mask                   {fb:8.3f} ms/frame")
    if cv2 is not None:
        for n_threads in (1, 2):
            cc, sauf = blob_ms[f"cv2 CC default {n_threads}"], blob_ms[f"cv2 CC SAUF {n_threads}"]
            print(f"  cv2.connectedComponentsWithStats, {n_threads} thread(s)             {cc:8.3f} ms/frame  "
                  f"(find_blobs / cv2: {fb / cc:.3f}); SAUF {sauf:.3f} ms")
        cv2.setNumThreads(threads)
    print(f"  first detect call in this process (cached JIT load): {warm:.3f} s")
    if not args.no_compile:
        print(f"  JIT compile time (fresh process, empty numba cache): {compile_time_s():.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
