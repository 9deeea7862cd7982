"""Evaluation throughput: poses per second with 1 and 2 worker processes (run: python benchmarks/bench_evaluate.py).

Prints, for the default corridor and the chosen noise:

- the time of the first frame in this process (numba compile, or loading the
  compiled kernels from the cache) and of one frame after it (render, detect,
  localize), median over many frames;
- poses per second of ``omniloc.evaluate`` serially (the reference) and on a
  local pool of 2 processes, median over ``--repeat`` runs of a grid, and the ratio;
- with ``--full``: one run of the issue's target, the default world at a 0.1 m
  grid and 8 headings (about 17,000 frames), on 2 workers, against the 30 s goal.

Worker start-up (a fresh interpreter per worker that loads the cached kernels)
is inside the pooled timings: that is what a user waits for.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from omniloc.sim.evaluate import EvalConfig, evaluate, evaluate_poses
from omniloc.world.model import default_world


def frame_times(world, config, n=300):
    """(first evaluate_poses call [s], median of one render + detect + localize [s])."""
    from omniloc.localize.estimate import estimate_pose
    from omniloc.geometry.camera import Camera
    from omniloc.render.renderer import render
    from omniloc.vision.detect import detect

    rng = np.random.default_rng(0)
    poses = rng.uniform([-3.7, -1.2, -np.pi], [3.7, 1.2, np.pi], (n, 3))
    t0 = time.perf_counter()
    evaluate_poses(world, poses[:1], 0, config)
    first = time.perf_counter() - t0
    camera = Camera.from_params(world.camera)
    times = []
    for k in range(n):
        noise_rng = np.random.default_rng(k) if config.noise != "none" else None
        t0 = time.perf_counter()
        frame = render(world, poses[k], noise=config.noise, rng=noise_rng, camera=camera)
        estimate_pose(detect(frame.rgb, frame.depth, camera.K), world, camera, method=config.method)
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times)


def run(world, config, workers, repeat):
    rates, last = [], None
    for _ in range(repeat):
        ev = evaluate(world, config, workers=workers)
        rates.append(ev.poses / ev.wall_time_s)
        last = ev
    return statistics.median(rates), last


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", choices=("none", "realistic"), default="none")
    parser.add_argument("--grid", type=float, default=0.25, help="grid of the repeated runs [m] (default 0.25)")
    parser.add_argument("--headings", type=int, default=8)
    parser.add_argument("--repeat", type=int, default=5, help="runs per worker count (default 5)")
    parser.add_argument("--full", action="store_true", help="also run the 0.1 m / 8 headings target once on 2 workers")
    args = parser.parse_args()

    world = default_world()
    config = EvalConfig(step=args.grid, headings=args.headings, noise=args.noise)
    first, per_frame = frame_times(world, config)
    print(f"first frame in this process (JIT compile or cache load): {first:.2f} s")
    print(f"one frame after warm-up (render + detect + localize, noise {args.noise}): median {1000 * per_frame:.2f} ms")

    serial, ev = run(world, config, 1, args.repeat)
    print(f"grid {args.grid} m x {args.headings} headings = {ev.poses} poses, median of {args.repeat} runs:")
    print(f"  1 worker  (serial, reference): {serial:7.0f} poses/s")
    pooled, _ = run(world, config, 2, args.repeat)
    print(f"  2 workers (process pool):      {pooled:7.0f} poses/s   ratio {pooled / serial:.2f}x")

    if args.full:
        target = EvalConfig(step=0.1, headings=8, noise=args.noise)
        ev = evaluate(world, target, workers=2)
        verdict = "meets" if ev.wall_time_s < 30 else "misses"
        print(f"target: default world, 0.1 m grid, 8 headings = {ev.frames} frames on 2 workers: "
              f"{ev.wall_time_s:.1f} s ({ev.poses / ev.wall_time_s:.0f} poses/s) - {verdict} the 30 s goal")
        print(f"  fix rate {100 * ev.fix_rate:.2f} %, position RMS {1000 * ev.position_rms_m:.3f} mm, "
              f"max {1000 * ev.position_max_m:.3f} mm; heading RMS {ev.heading_rms_deg:.4f} deg")


if __name__ == "__main__":
    main()
