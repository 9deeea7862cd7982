"""Survey accuracy and time, and what the map's accuracy does to localization.

For each case: drive the robot through the room (closed loop, true map), take
``--frames`` frames evenly spread over the drive, render them with realistic
noise from the true world, detect, and survey them against a nominal map with
``--map-error`` (20 mm) random errors per beacon and axis. Then localize over
a grid of poses against the true map, the surveyed map (put on the truth by
the best rigid alignment: the survey's gauge) and the nominal map.

Cases: the default corridor (12 beacons); a 10 x 6 m hall (``--hall FILE``,
for example from ``omniloc layout --room 10,6,4 --rings 4``; by default 40
beacons on a 1.2 m grid with 5-ring codes); the hall with two beacons moved by
0.3 m from where the nominal map has them.

    python benchmarks/accuracy_survey.py [--frames 200] [--hall hall.toml] [--runs 3]

Survey times are medians of ``--runs`` runs after a warm-up run, on whatever
else the machine is doing.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omniloc.deploy.map_error import believed_map  # noqa: E402
from omniloc.geometry.camera import Camera  # noqa: E402
from omniloc.localize.alignment import align_2d  # noqa: E402
from omniloc.localize.survey import survey  # noqa: E402
from omniloc.render import render  # noqa: E402
from omniloc.sim.evaluate import EvalConfig, evaluate  # noqa: E402
from omniloc.sim.simulation import SimConfig, simulate  # noqa: E402
from omniloc.vision.detect import detect  # noqa: E402
from omniloc.world.model import Room, default_world, load_world  # noqa: E402


def drive(world, legs, frames: int) -> np.ndarray:
    """True poses of a closed-loop drive through ``legs`` (targets in turn), ``frames`` evenly spread."""
    start, poses = legs[0], []
    for target in legs[1:]:
        rings = world.ring_counts
        res = simulate(world, SimConfig(target=target, start=start, controller="holonomic", noise="realistic",
                                        max_time_s=120.0), detect_options={} if rings == (3,) else {"rings": rings})
        if not res.reached:
            raise SystemExit(f"the survey drive did not reach {target}: {res.reason}")
        poses.append(res.trace.true)
        start = tuple(res.final_true)
    all_poses = np.concatenate(poses)
    return all_poses[np.linspace(0, len(all_poses) - 1, frames).round().astype(int)]


def frames_of(world, poses, seed: int):
    rng = np.random.default_rng(seed)
    rings = world.ring_counts
    options = {} if rings == (3,) else {"rings": rings}
    out = []
    for p in poses:
        frame = render(world, p, noise="realistic", rng=rng)
        out.append(detect(frame.rgb, frame.depth, frame.camera.K, **options))
    return out


def xy_of(world):
    return np.array([[b.x, b.y] for b in world.beacons])


def rigid(world, g):
    """``world`` with every beacon moved by the rigid motion ``g`` = (x, y, theta)."""
    c, s = math.cos(g[2]), math.sin(g[2])
    return replace(world, beacons=tuple(replace(b, x=g[0] + c * b.x - s * b.y, y=g[1] + s * b.x + c * b.y)
                                        for b in world.beacons))


def aligned_rms(xy, truth):
    g = align_2d(xy, truth)
    c, s = math.cos(g[2]), math.sin(g[2])
    return float(np.sqrt(np.mean(np.sum((xy @ np.array([[c, s], [-s, c]]) + g[:2] - truth) ** 2, axis=1)))), g


def hall_world(path):
    """The hall from ``path``, or 40 beacons on a 1.2 m grid with 5-ring codes (no code repeats)."""
    if path:
        return load_world(path)
    from omniloc.world.layout import default_radii
    from omniloc.world.model import Beacon, World, valid_codes

    codes = iter(valid_codes(5))
    beacons = [Beacon(next(codes), -4.2 + 1.2 * i + 0.1 * (j % 2), -2.4 + 1.2 * j, default_radii(5))
               for i in range(8) for j in range(5)]
    return World(room=Room(10.0, 6.0, 4.0), beacons=tuple(beacons))


def moved_world(world, indices, distance):
    """``world`` with beacons ``indices`` moved by ``distance`` [m] towards the room's centre line."""
    beacons = list(world.beacons)
    for i in indices:
        b = beacons[i]
        dx = -math.copysign(distance, b.x) if abs(b.x) > abs(b.y) else 0.0
        dy = 0.0 if dx else -math.copysign(distance, b.y)
        beacons[i] = replace(b, x=b.x + dx, y=b.y + dy)
    return replace(world, beacons=tuple(beacons))


def run_case(name, true_world, map_base, legs, args):
    """One case: survey, then localization against the three maps."""
    poses = drive(true_world, legs, args.frames)
    frames = frames_of(true_world, poses, args.seed)
    nominal = believed_map(map_base, args.map_error, args.seed)
    survey(frames, nominal)  # warm-up (first compile of estimate_pose's kernels, imports)
    times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        sv = survey(frames, nominal)
        times.append(time.perf_counter() - t0)
    truth = xy_of(true_world)
    rms_s, g = aligned_rms(sv.xy, truth)
    rms_n, _ = aligned_rms(xy_of(nominal), truth)
    grid = dict(step=args.grid, headings=args.headings, noise="realistic", seed=args.seed)
    loc_true = evaluate(true_world, EvalConfig(**grid)).position_rms_m
    loc_surv = evaluate(true_world, EvalConfig(**grid), map_world=rigid(sv.world, g)).position_rms_m
    ev_nom = evaluate(true_world, EvalConfig(**grid, map_error_m=args.map_error), map_world=map_base)
    return {
        "case": name, "beacons": f"{int(sv.estimated.sum())} of {len(true_world.beacons)}", "frames": len(frames),
        "used": sv.frames_used,
        "nominal_mm": 1000 * rms_n, "surveyed_mm": 1000 * rms_s,
        "height_mm": 1000 * abs(sv.ceiling_height - true_world.room.height),
        "moved": sv.moved, "time_s": statistics.median(times),
        "loc_true_mm": 1000 * loc_true, "loc_surveyed_mm": 1000 * loc_surv,
        "loc_nominal_mm": 1000 * ev_nom.position_rms_m, "nominal_fix_rate": ev_nom.fix_rate,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--map-error", type=float, default=0.02, help="nominal map error per axis [m]")
    parser.add_argument("--hall", help="world file of the 10 x 6 m hall (default: 40 beacons on a 1.2 m grid)")
    parser.add_argument("--grid", type=float, default=0.5, help="localization grid step [m]")
    parser.add_argument("--headings", type=int, default=4)
    parser.add_argument("--runs", type=int, default=3, help="timed survey runs per case")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", choices=("corridor", "hall", "moved"), action="append")
    args = parser.parse_args(argv)
    corridor = default_world()
    hall = hall_world(args.hall) if not args.only or {"hall", "moved"} & set(args.only) else None
    cases = []
    if not args.only or "corridor" in args.only:
        cases.append(("corridor 8 x 3", corridor, corridor, [(-3.5, -0.9, 0.0), (3.5, 0.9, math.pi)]))
    # headings 0 and pi on the lanes: the image is 4.5 m wide across the hall there
    hall_legs = [(-4.5, -1.5, 0.0), (4.5, -1.5, 0.0), (4.5, 1.5, math.pi / 2), (-4.5, 1.5, math.pi)]
    if hall is not None and (not args.only or "hall" in args.only):
        cases.append(("hall 10 x 6", hall, hall, hall_legs))
    if hall is not None and (not args.only or "moved" in args.only):
        cases.append(("hall, 2 moved 0.3 m", moved_world(hall, (3, 11), 0.3), hall, hall_legs))
    head = ("case", "surveyed", "frames", "nominal RMS [mm]", "surveyed RMS [mm]", "height err [mm]", "moved",
            "survey [s]", "loc. true [mm]", "loc. surveyed [mm]", "loc. nominal [mm]", "surveyed/true",
            "nominal/true")
    rows = []
    for name, true_world, base, legs in cases:
        r = run_case(name, true_world, base, legs, args)
        rows.append((r["case"], r["beacons"], f"{r['frames']} ({r['used']} used)", f"{r['nominal_mm']:.2f}",
                     f"{r['surveyed_mm']:.3f}", f"{r['height_mm']:.3f}", ",".join(map(str, r["moved"])) or "-",
                     f"{r['time_s']:.2f}", f"{r['loc_true_mm']:.3f}", f"{r['loc_surveyed_mm']:.3f}",
                     f"{r['loc_nominal_mm']:.2f} (fix {100 * r['nominal_fix_rate']:.0f} %)",
                     f"{r['loc_surveyed_mm'] / r['loc_true_mm']:.3f}", f"{r['loc_nominal_mm'] / r['loc_true_mm']:.1f}"))
        print("  ".join(rows[-1]), flush=True)
    print()
    widths = [max(len(x[i]) for x in (head, *rows)) for i in range(len(head))]
    for r in (head, *rows):
        print("  ".join(f"{v:>{w}}" for v, w in zip(r, widths)))
    print(f"\nnominal map: {1000 * args.map_error:g} mm per beacon and axis; localization: realistic noise, "
          f"{args.grid:g} m grid, {args.headings} headings; RMS after the best rigid alignment onto the truth; "
          f"survey time: median of {args.runs} runs after a warm-up, shared machine")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
