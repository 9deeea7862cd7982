"""Per-frame cost against the size of the map: render, detect, estimate on maps of 12 to 2,000 beacons.

Usage::

    python benchmarks/bench_scale.py [--poses 40] [--sizes 12,42,528,2000] [--seed 0] [--in-view N] [--cpu]

Maps: the default corridor (12 beacons, 3 rings), and staggered lattices from
``omniloc.world.layout.tiled_world`` (codes in a seeded random order) with the
pitch that gives the beacon count nearest the size asked for: a 10 x 6 x 3.5 m hall (4 rings), a 40 x 20 x 3 m
warehouse (5 rings, 48 codes reused out of view) and a 76 x 38 x 4 m hall
(6 rings, 96 codes reused). On each, ``--poses`` random poses with three or
more beacons in full view are rendered (noise ``realistic``), detected with the
world's ring counts, and localized with ``estimate_pose`` without a prior and
with a prior 5 cm / 1 degree off the true pose. Prints the median time per
frame of each stage after JIT warm-up, the fix rate and the largest position
error (a frame without a fix is one whose view another place also shows:
``estimate_pose`` says "ambiguous" rather than guess). The two estimates of a
frame run in alternating order, so each follows the detector (cold caches) on
half the frames. ``in view`` is the mean number of beacons completely in the
image per frame: the detector's cost follows it, and it is a property of the
world (ceiling height, lattice pitch), not of the map's size. ``--in-view N``
keeps only poses with exactly N beacons in full view, so every map is timed on
like-for-like frames; ``--cpu`` times CPU instead of wall time (with
``NUMBA_NUM_THREADS=1`` the steadiest figures on a loaded machine). The maps take turns frame by frame, so the load of whatever else the
machine runs (the load average is printed) falls on every size alike: compare
sizes within one run.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from omniloc.geometry.camera import Camera
from omniloc.localize.estimate import estimate_pose
from omniloc.render import render
from omniloc.vision.detect import detect
from omniloc.world.coverage import visible_mask
from omniloc.world.layout import tiled_world
from omniloc.world.model import Room, default_world

_MAPS = {  # size -> (room, rings, pitch search range [m])
    42: (Room(10.0, 6.0, 3.5), 4, (1.0, 2.0)),
    528: (Room(40.0, 20.0, 3.0), 5, (1.0, 2.0)),
    2000: (Room(76.0, 38.0, 4.0), 6, (1.05, 2.0)),
}


def world_of_size(size: int):
    """The default corridor for 12; else the tiled map whose beacon count is nearest ``size``."""
    if size == 12:
        return default_world()
    room, rings, (lo, hi) = _MAPS.get(size, (Room(math.sqrt(2 * size) * 1.6, math.sqrt(size / 2) * 1.6, 4.0), 6,
                                              (1.05, 2.0)))
    best = None
    for pitch in np.arange(lo, hi, 0.01):
        try:  # codes in a seeded random order: views rarely repeat, so most frames localize without a prior
            w = tiled_world(room, float(pitch), rings, seed=1)
        except ValueError:  # too few codes at this density for that order
            continue
        if best is None or abs(len(w.beacons) - size) < abs(len(best.beacons) - size):
            best = w
    return best


def _poses(world, n, rng, in_view=None):
    """``n`` random poses with three or more beacons in full view (exactly ``in_view`` when given), and their counts."""
    cam = Camera.from_params(world.camera)
    half = np.array([world.room.length / 2 - 0.3, world.room.width / 2 - 0.3])
    out, seen = [], []
    for _ in range(200 * n):
        p = np.array([*rng.uniform(-half, half), rng.uniform(-math.pi, math.pi)])
        k = int(visible_mask(world, p, cam)[0].sum())
        if k >= 3 and (in_view is None or k == in_view):
            out.append(p)
            seen.append(k)
            if len(out) == n:
                break
    if not out:
        raise SystemExit(f"--in-view {in_view}: no pose of the {len(world.beacons)}-beacon map has that many beacons "
                         f"in full view")
    return out, seen


_clock = time.perf_counter  # --cpu: time.process_time


def _median_ms(times):
    return 1e3 * float(np.median(times))


def measure(world, poses, rng, first=0):
    """Times [s] of each stage per frame, fixes without and with a prior, the largest error [m]; frame ``first + n``
    runs the estimate without a prior first when even."""
    cam = Camera.from_params(world.camera)
    rings = world.ring_counts
    t_r, t_d, t_e, t_p = [], [], [], []
    ok_free = ok_prior = 0
    err = 0.0
    for n, pose in enumerate(poses):
        prior = (pose[0] + 0.05, pose[1], pose[2] + math.radians(1))
        c0 = _clock()
        frame = render(world, pose, noise="realistic", rng=rng)
        c1 = _clock()
        dets = detect(frame.rgb, frame.depth, cam.K, rings=rings)
        c2 = _clock()
        if (first + n) % 2:  # the estimate right after the detector meets cold caches: each order on half the frames
            fix_p = estimate_pose(dets, world, cam, prior=prior)
            c3 = _clock()
            fix = estimate_pose(dets, world, cam)
            c4 = _clock()
            t_p.append(c3 - c2)
            t_e.append(c4 - c3)
        else:
            fix = estimate_pose(dets, world, cam)
            c3 = _clock()
            fix_p = estimate_pose(dets, world, cam, prior=prior)
            c4 = _clock()
            t_e.append(c3 - c2)
            t_p.append(c4 - c3)
        t_r.append(c1 - c0)
        t_d.append(c2 - c1)
        ok_free += fix.ok
        ok_prior += fix_p.ok
        for f in (fix, fix_p):
            if f.ok:
                err = max(err, math.hypot(f.x - pose[0], f.y - pose[1]))
    return t_r, t_d, t_e, t_p, ok_free, ok_prior, err


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--poses", type=int, default=40)
    ap.add_argument("--sizes", default="12,42,528,2000")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--in-view", type=int, default=None, metavar="N",
                    help="only poses with exactly N beacons in full view (like-for-like frames)")
    ap.add_argument("--cpu", action="store_true",
                    help="CPU time of the process (every thread) instead of wall time: steadier on a loaded machine")
    args = ap.parse_args(argv)
    global _clock
    _clock = time.process_time if args.cpu else time.perf_counter
    sizes = [int(s) for s in args.sizes.split(",")]
    worlds = {s: world_of_size(s) for s in sizes}
    rng = np.random.default_rng(args.seed)
    measure(worlds[sizes[0]], _poses(worlds[sizes[0]], 3, rng)[0], rng)  # JIT warm-up
    print(f"{'beacons':>7} {'room [m]':>14} {'rings':>5} {'codes':>5} {'in view':>7}  {'render':>7} {'detect':>7} "
          f"{'est.':>7} {'est.+prior':>10}  {'fix':>7} {'fix+prior':>9} {'max err [mm]':>12}")
    picked = {s: _poses(worlds[s], args.poses, rng, args.in_view) for s in sizes}
    for s in sizes:
        measure(worlds[s], picked[s][0][:2], rng)  # this map's caches
    runs = {s: ([], [], [], [], 0, 0, 0.0) for s in sizes}
    for k in range(args.poses):  # one frame of every map in turn: the machine's load falls on all alike
        for s in sizes:
            if k < len(picked[s][0]):
                got = measure(worlds[s], picked[s][0][k : k + 1], rng, first=k)
                old = runs[s]
                runs[s] = (*(a + b for a, b in zip(old[:6], got[:6])), max(old[6], got[6]))
    for s in sizes:
        w = worlds[s]
        poses, seen = picked[s]
        t_r, t_d, t_e, t_p, ok, ok_p, err = runs[s]
        room = f"{w.room.length:g} x {w.room.width:g} x {w.room.height:g}"
        print(f"{len(w.beacons):>7} {room:>14} {','.join(map(str, w.ring_counts)):>5} {len(set(w.codes)):>5} "
              f"{np.mean(seen):>7.1f}  "
              f"{_median_ms(t_r):>7.3f} {_median_ms(t_d):>7.3f} {_median_ms(t_e):>7.3f} {_median_ms(t_p):>10.3f}  "
              f"{ok:>3}/{len(poses):<3} {ok_p:>3}/{len(poses):<5} {1e3 * err:>12.2f}", flush=True)
    print(f"median {'CPU' if args.cpu else 'wall'} ms per frame after warm-up; est.+prior: prior 5 cm and 1 deg off the true pose; "
          f"in view: mean beacons in full view; load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
