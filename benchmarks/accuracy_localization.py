"""Localization accuracy through the full chain render -> detect -> estimate_pose, per method.

Usage::

    python benchmarks/accuracy_localization.py [--step 0.5] [--headings 8] [--seed 1] [--methods pose,lsq,paper]
        [--lens K1,K2,P1,P2,K3 | --lens none]

A grid of poses covering the default corridor (``--step`` metres, ``--margin``
from the walls, ``--headings`` headings each) is rendered with noise ``none``
and ``realistic``, each with the nominal camera and with an unknown tilt (a
random roll and pitch per pose, at most ``--max-tilt`` degrees in total) that
the localizer is not told about. For every method it prints position and
heading error RMS, 95th percentile and max, the fraction of poses with a fix,
and the fraction of poses with at least three beacons fully in view that got
a fix. Each condition is run three times (unless ``--lens none``): with a
pinhole camera, through the lens ``--lens`` known to ``detect`` ("known"), and
through it ignored ("ignored": detected and localized as a pinhole). Then the
median time of one ``estimate_pose`` call per method on the
frames' detections (after JIT warm-up) and the JIT compile time.

Targets (issue 5), default method, noise realistic, with and without tilt:
position RMS <= 2 mm, max <= 8 mm, heading RMS <= 0.1 deg, a fix wherever
three beacons are in full view; noise none: position RMS <= 0.5 mm.
Issue 16: with k1 = 0.1, k2 = -0.2, p1 = p2 = 0.001 known, position RMS within
10 % of the pinhole figures ("known / pinhole" <= 1.10).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def _grid(world, step, margin, headings):
    L, W = world.room.length / 2 - margin, world.room.width / 2 - margin
    xs = np.arange(-L, L + 1e-9, step)
    ys = np.arange(-W, W + 1e-9, step)
    ths = np.linspace(-math.pi, math.pi, headings, endpoint=False) + math.pi / headings / 2
    return np.array([(x, y, t) for x in xs for y in ys for t in ths])


def _stats(v):
    v = np.asarray(v)
    if v.size == 0:
        return (math.nan,) * 3
    return math.sqrt(float((v**2).mean())), float(np.percentile(v, 95)), float(v.max())


def _reference_time(sample, world, nominal):
    """Median time of the fit a user might write with scipy, on the same beacons (levelled with the known tilt 0)."""
    try:
        from scipy.optimize import least_squares
    except ImportError:  # pragma: no cover
        return None
    xy = {b.code: (b.x, b.y) for b in world.beacons}
    h = world.room.height - nominal.T_robot_camera[2, 3]
    R = nominal.T_robot_camera[:3, :3]
    problems = []
    for dets in sample:
        dets = [d for d in dets if d.code in xy]
        if len(dets) < 2:
            continue
        b = np.array([d.bearing for d in dets]) @ R.T
        src = h * b[:, :2] / b[:, 2:3]
        problems.append((src, np.array([xy[d.code] for d in dets])))

    def fit(src, dst):
        def res(p):
            c, s = math.cos(p[2]), math.sin(p[2])
            return (src @ np.array([[c, s], [-s, c]]) + p[:2] - dst).ravel()

        return least_squares(res, np.zeros(3), method="lm").x

    runs = []
    for _ in range(3):
        t = time.perf_counter()
        for src, dst in problems:
            fit(src, dst)
        runs.append((time.perf_counter() - t) / max(len(problems), 1))
    return float(np.median(runs))


def _cold_compile_ms() -> float:
    """Time of the first estimate_pose call in a fresh process with an empty numba cache [ms]."""
    code = (
        "import time, sys; sys.path.insert(0, 'tests');"
        "from omniloc.world import default_world; from omniloc.render.camera import Camera;"
        "from synthetic import synthetic_detections; from omniloc.localization import estimate_pose;"
        "w = default_world(); c = Camera.from_params(w.camera); d = synthetic_detections(w, (1.3, 0.3, 0.4), c);"
        "t = time.perf_counter(); [estimate_pose(d, w, c, method=m) for m in ('pose', 'lsq', 'paper')];"
        "print((time.perf_counter() - t) * 1e3)"
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "NUMBA_CACHE_DIR": tmp}
        out = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True)
    try:
        return float(out.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        return math.nan


def _condition(world, nominal, poses, methods, noise, tilted, kind, lens, args):
    """Errors of every method over ``poses`` for one noise, tilt and lens condition.

    ``kind`` "pinhole": no distortion; "known": rendered through ``lens`` and
    detected with it; "ignored": rendered through ``lens``, detected as a pinhole.
    The same seed for every lens, so the three see the same tilts.
    Returns ({method: (position stats [mm], heading stats [deg], fix rate, fix rate
    with >= 3 in view, std/RMS)}, the frames' detections).
    """
    from omniloc.localize.estimate import estimate_pose
    from omniloc.render.renderer import render
    from omniloc.vision.detect import detect
    from omniloc.world.coverage import visible_mask

    rng = np.random.default_rng([args.seed, noise == "realistic", tilted])
    drawn = nominal if kind == "pinhole" else nominal.with_distortion(lens)
    assumed = drawn if kind == "known" else nominal
    errs = {m: ([], [], []) for m in methods}
    fixed = {m: np.zeros(len(poses), dtype=bool) for m in methods}
    visible3 = np.zeros(len(poses), dtype=bool)
    all_dets = []
    for k, pose in enumerate(poses):
        camera = drawn
        if tilted:
            r = args.max_tilt * math.sqrt(rng.uniform())
            a = rng.uniform(0, 2 * math.pi)
            camera = drawn.with_tilt((r * math.cos(a), r * math.sin(a)))
        visible3[k] = visible_mask(world, pose, camera)[0].sum() >= 3
        frame = render(world, pose, noise, rng if noise != "none" else None, camera=camera)
        dets = detect(frame.rgb, frame.depth, assumed.K, distortion=assumed.distortion)
        all_dets.append(dets)
        for m in methods:
            fix = estimate_pose(dets, world, assumed, method=m)
            if fix.ok:
                fixed[m][k] = True
                errs[m][0].append(math.hypot(fix.x - pose[0], fix.y - pose[1]))
                errs[m][1].append(abs((fix.theta - pose[2] + math.pi) % (2 * math.pi) - math.pi))
                errs[m][2].append(math.sqrt(fix.covariance[0, 0] + fix.covariance[1, 1]))
    rows = {}
    for m in methods:
        p = _stats(np.array(errs[m][0]) * 1e3)
        h = _stats(np.degrees(errs[m][1]))
        std_ratio = math.sqrt(np.mean(np.square(errs[m][2]))) / (p[0] / 1e3) if p[0] > 0 else math.nan
        f3 = fixed[m][visible3].mean() if visible3.any() else math.nan
        rows[m] = (p, h, float(fixed[m].mean()), f3, std_ratio)
    return rows, all_dets


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--step", type=float, default=0.5, help="grid spacing [m]")
    ap.add_argument("--margin", type=float, default=0.25, help="distance from the walls [m]")
    ap.add_argument("--headings", type=int, default=8)
    ap.add_argument("--max-tilt", type=float, default=2.0, help="largest unknown camera tilt [deg]")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--methods", default="pose,lsq,paper")
    ap.add_argument("--lens", default="0.1,-0.2,0.001,0.001,0", metavar="K1,K2,P1,P2,K3",
                    help="lens of the 'known' and 'ignored' rows (default the issue's); 'none' leaves them out")
    args = ap.parse_args(argv)
    lens = None if args.lens == "none" else tuple(float(v) for v in args.lens.split(","))

    from omniloc.localize.estimate import estimate_pose
    from omniloc.geometry.camera import Camera
    from omniloc.render.renderer import render
    from omniloc.vision.detect import detect
    from omniloc.world.model import default_world

    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    world = default_world()
    nominal = Camera.from_params(world.camera)
    poses = _grid(world, args.step, args.margin, args.headings)
    print(f"{len(poses)} poses ({args.step} m grid, {args.headings} headings, {args.margin} m from the walls), "
          f"methods {', '.join(methods)}; errors: position [mm], heading [deg]")

    t0 = time.perf_counter()
    estimate_pose([], world, nominal)  # import and cache warm-up
    dets0 = detect(render(world, poses[0]).rgb, render(world, poses[0]).depth, nominal.K)
    t1 = time.perf_counter()
    for m in methods:
        estimate_pose(dets0, world, nominal, method=m)
    jit_s = time.perf_counter() - t1

    header = (f"{'noise':<10} {'tilt':<6} {'lens':<8} {'method':<6} {'pos RMS':>8} {'pos p95':>8} {'pos max':>8} "
              f"{'hdg RMS':>8} {'hdg p95':>8} {'hdg max':>8} {'fix':>7} {'fix|>=3':>8} {'std/RMS':>8}")
    print(header)
    print("-" * len(header))
    all_dets = []
    lenses = ("pinhole",) if lens is None else ("pinhole", "known", "ignored")
    rms = {}
    for noise in ("none", "realistic"):
        for tilted in (False, True):
            for kind in lenses:
                rows, dets = _condition(world, nominal, poses, methods, noise, tilted, kind, lens, args)
                all_dets += dets
                for m, row in rows.items():
                    rms[noise, tilted, kind, m] = row[0]
                    p, h, fix, f3, std_ratio = row
                    print(f"{noise:<10} {'<=' + format(args.max_tilt, 'g') if tilted else '0':<6} {kind:<8} {m:<6} "
                          f"{p[0]:8.3f} {p[1]:8.3f} {p[2]:8.3f} {h[0]:8.4f} {h[1]:8.4f} {h[2]:8.4f} "
                          f"{fix:7.1%} {f3:8.1%} {std_ratio:8.2f}")
    if lens is not None:
        print(f"lens {list(lens)}: position RMS known / pinhole (acceptance <= 1.10), ignored / pinhole:")
        for noise in ("none", "realistic"):
            for tilted in (False, True):
                for m in methods:
                    base = rms[noise, tilted, "pinhole", m][0]
                    print(f"  {noise:<10} tilt {'yes' if tilted else 'no ':<4} {m:<6} "
                          f"known {rms[noise, tilted, 'known', m][0] / base:6.3f}   "
                          f"ignored {rms[noise, tilted, 'ignored', m][0] / base:8.1f}")
    print(f"(fix: poses with a fix; fix|>=3: of the poses with >= 3 beacons in full view; "
          f"std/RMS: reported position std over actual RMS error)")

    print("\nestimate_pose time per call (median of 7 runs over all frames' detections, after warm-up):")
    sample = [d for d in all_dets if d][:400]
    n_b = np.mean([len(d) for d in sample])
    for m in methods:
        runs = []
        for _ in range(7):
            t = time.perf_counter()
            for d in sample:
                estimate_pose(d, world, nominal, method=m)
            runs.append((time.perf_counter() - t) / len(sample))
        print(f"  {m:<6} {1e6 * float(np.median(runs)):8.1f} us   ({n_b:.1f} detections per frame on average)")
    ref = _reference_time(sample, world, nominal)
    if ref is not None:
        print(f"  reference: scipy.optimize.least_squares rigid fit of the same levelled beacon points "
              f"{1e6 * ref:8.1f} us")
    print(f"first call in this process (numba cache as found): {jit_s * 1e3:.1f} ms; "
          f"cold compile of the localization kernels (empty cache, fresh process): {_cold_compile_ms():.0f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
