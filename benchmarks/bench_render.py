"""Speed of omniloc.render on 640 x 480 frames of the default world.

Prints, from one process and after JIT warm-up, the median time per frame of
``render(world, pose)`` over many poses (noise "none" and "realistic"), the
median time of writing the same number of bytes with ``numpy.copyto`` into
preallocated arrays (the memory floor), a naive numba kernel for scale (one ray
per pixel, every beacon tested at every pixel, no edge coverage), the ratios,
and the JIT compile time (a fresh process with an empty numba cache) and the
warm start (a fresh process with the normal cache). The frames of "none" and
"realistic" and the floor's copies are timed in turns, 20 poses at a time, so
the slow drifts of a shared machine move their ratios little.

Both paths are timed: numba's threads (``parallel=True``) and the calling
thread (``parallel=False``); the default is threads when the threading layer is
TBB (see omniloc/_jit.py), and ``NUMBA_THREADING_LAYER=omp`` shows OpenMP's.
``--load N`` keeps N busy-loop processes running while it times, to show what a
shared machine does to each path (it then prints means as well: a stalled
frame moves the mean, not the median).

    python benchmarks/bench_render.py [--poses 200] [--repeats 3] [--threads N] [--load N] [--no-subprocess]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np
from numba import njit, prange

from omniloc.render import render
from omniloc.render.renderer import _use_threads
from omniloc.world.model import default_world

_FIRST_CALL = (
    "import time; t = time.perf_counter(); "
    "from omniloc.render import render; from omniloc.world import default_world; "
    "render(default_world(), (0.0, 0.0, 0.0)); print(time.perf_counter() - t)"
)


@njit(parallel=True, cache=False, error_model="numpy")
def _naive(rgb, depth, M, c, half_l, half_w, height, bx, by, br, bcol, ceil):
    """Baseline: per pixel a full ray/box test and every disk of every beacon."""
    H, W = depth.shape
    for v in prange(H):
        for u in range(W):
            dx = M[0, 0] * u + M[0, 1] * v + M[0, 2]
            dy = M[1, 0] * u + M[1, 1] * v + M[1, 2]
            dz = M[2, 0] * u + M[2, 1] * v + M[2, 2]
            t = np.inf
            face = 5
            for i, d, lo, hi in ((0, dx, -half_l, half_l), (1, dy, -half_w, half_w), (2, dz, 0.0, height)):
                if d > 0:
                    ti = (hi - c[i]) / d
                    if ti < t:
                        t, face = ti, 2 * i + 1
                elif d < 0:
                    ti = (lo - c[i]) / d
                    if ti < t:
                        t, face = ti, 2 * i
            depth[v, u] = t
            col = ceil if face == 5 else 150.0
            r = g = b = col
            if face == 5:
                px = c[0] + t * dx
                py = c[1] + t * dy
                for j in range(bx.shape[0]):
                    d2 = (px - bx[j]) ** 2 + (py - by[j]) ** 2
                    for k in range(br.shape[1]):
                        if d2 <= br[j, k] ** 2:
                            r, g, b = bcol[j, k, 0], bcol[j, k, 1], bcol[j, k, 2]
            rgb[v, u, 0] = r
            rgb[v, u, 1] = g
            rgb[v, u, 2] = b


def _interleaved_ms(fns, items, repeats, block=20) -> list:
    """Per-call times [ms] of each of ``fns``, taken in turns over blocks of ``block`` items.

    Alternating the functions every few calls puts them all in the same stretches of time,
    so the slow drifts of a shared machine move their ratios far less than timing one after
    the other would.
    """
    times = [[] for _ in fns]
    for _ in range(repeats):
        for start in range(0, len(items), block):
            for fn, out in zip(fns, times):
                for item in items[start:start + block]:
                    t = time.perf_counter()
                    fn(item)
                    out.append(time.perf_counter() - t)
    return [1e3 * np.array(t) for t in times]


def _median_ms(fn, items, repeats):
    return float(np.median(_interleaved_ms((fn,), items, repeats)[0]))


def _busy_processes(n: int) -> list:
    """n processes that spin on a core each until terminated."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def _first_call_s(env) -> float:
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-subprocess", action="store_true", help="skip the cold-compile and warm-start runs")
    parser.add_argument("--threads", type=int, default=None, help="numba threads (default: all cores)")
    parser.add_argument("--load", type=int, default=0, help="busy processes to run while timing")
    args = parser.parse_args(argv)
    if args.threads:
        numba.set_num_threads(args.threads)

    world = default_world()
    room = world.room
    gen = np.random.default_rng(2024)
    m = 0.25
    poses = np.column_stack([
        gen.uniform(-room.length / 2 + m, room.length / 2 - m, args.poses),
        gen.uniform(-room.width / 2 + m, room.width / 2 - m, args.poses),
        gen.uniform(-math.pi, math.pi, args.poses),
    ])

    t = time.perf_counter()
    frame = render(world, poses[0])
    first = time.perf_counter() - t
    noise_rng = np.random.default_rng(7)
    render(world, poses[0], "realistic", noise_rng)
    for p in poses[:20]:  # warm-up
        render(world, p)

    rgb_dst = np.empty_like(frame.rgb)
    depth_dst = np.empty_like(frame.depth)
    rgb_src = np.array(frame.rgb)
    depth_src = np.array(frame.depth)

    def floor(_):
        np.copyto(rgb_dst, rgb_src)
        np.copyto(depth_dst, depth_src)

    # none, realistic and the floor in turns, so that the machine's drifts move their ratios little
    busy = _busy_processes(args.load)
    try:
        time.sleep(0.2 if busy else 0.0)
        paths = {}
        for name, parallel in (("threads", True), ("calling thread", False)):
            paths[name] = _interleaved_ms(
                (lambda p: render(world, p, parallel=parallel),
                 lambda p: render(world, p, "realistic", noise_rng, parallel=parallel),
                 floor),
                poses, args.repeats,
            )
    finally:
        for proc in busy:
            proc.terminate()
    default = "threads" if _use_threads(frame.depth.size, None) else "calling thread"
    ms_none = float(np.median(paths[default][0]))
    ms_real = float(np.median(paths[default][1]))
    ms_floor = float(np.median(paths[default][2]))


    # naive baseline
    bx = np.array([b.x for b in world.beacons])
    by = np.array([b.y for b in world.beacons])
    br = np.array([b.radii for b in world.beacons])
    bcol = np.array([[{1: (255, 0, 0), 2: (0, 255, 0), 3: (0, 0, 255)}[d] for d in b.colours] for b in world.beacons],
                    dtype=float)
    Kinv = np.linalg.inv(frame.camera.K)

    def naive(p):
        T = frame.camera.T_world_camera(p)
        M = T[:3, :3] @ Kinv
        rgb = np.empty_like(frame.rgb)
        depth = np.empty_like(frame.depth)
        _naive(rgb, depth, M, T[:3, 3].copy(), room.length / 2, room.width / 2, room.height, bx, by, br, bcol, 220.0)

    naive(poses[0])
    ms_naive = _median_ms(naive, poses, args.repeats)

    h, w = frame.depth.shape
    print(f"render {w} x {h}, default world, {args.poses} poses x {args.repeats}, medians, "
          f"{numba.get_num_threads()} numba threads, threading layer {numba.threading_layer()}, "
          f"default path: {default}"
          + (f"; {args.load} busy processes running" if args.load else ""))
    for name, (t_none, t_real, _) in paths.items():
        extra = f"   means {t_none.mean():.3f} / {t_real.mean():.3f}" if args.load else ""
        print(f"  {name + ':':15s} none {np.median(t_none):6.3f} ms/frame   realistic {np.median(t_real):6.3f} ms/frame"
              f"   realistic / none = {np.median(t_real) / np.median(t_none):.2f}  (target <= 2){extra}")
    print(f"  memory floor     {ms_floor:8.3f} ms  (numpy.copyto of {frame.rgb.nbytes + frame.depth.nbytes} bytes)")
    print(f"  ratio none / floor = {ms_none / ms_floor:.2f} on the default path  (target <= 2.5; "
          + ", ".join(f"{n}: {np.median(t[0]) / np.median(t[2]):.2f}" for n, t in paths.items()) + ")")
    print(f"  naive numba kernel {ms_naive:6.3f} ms/frame   (naive / omniloc = {ms_naive / ms_none:.1f})")
    print(f"  first call in this process {first:.2f} s (numba cache {'warm' if first < 3 else 'cold'})")
    if not args.no_subprocess:
        with tempfile.TemporaryDirectory() as cache:
            cold = _first_call_s({**os.environ, "NUMBA_CACHE_DIR": cache})
        warm = _first_call_s(dict(os.environ))
        print(f"  JIT compile (fresh process, empty cache): {cold:.2f} s   warm start (cached): {warm:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
