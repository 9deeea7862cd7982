"""Dense check of render -> detect -> estimate_pose without noise, walls and corners included.

Every pose of a 0.25 m grid strictly inside the default 8 x 3 x 4 m corridor
(x = -3.75 ... 3.75, y = -1.25 ... 1.25) at 8 headings (0, 45, ..., 315 deg)
is rendered with noise "none", detected and localized. Without noise every
fix should be exact to well under 1 mm; a wrong ceiling plane (for example a
fit pulled towards an end wall filling much of the view) shows up as a fix
off by decimetres, a wrong tilt, or beacons dropped for a "wrong range".

Printed, for the grid and for a fine strip in front of the end walls (x =
+-2.5 ... +-3.75 every 0.05 m, y = -0.3 ... 0.3 every 0.1 m, headings 0 and
180 deg, where walls fill most of the view): poses, fixes, poses with >= 2
beacons but no fix, the max and RMS position error [mm] and max heading error
[deg] over the fixes, the max error of the detected ceiling normal [deg] and
of the ranges [mm], and the worst poses. ``--tilt R,P`` renders with a tilted
camera (degrees); ``estimate_pose`` is always given the nominal mount and
measures the tilt from the detected ceiling normals.

Then, with noise "realistic", the error of the ceiling normal [rad] that
``detect`` reports (its plane fit started from the beacons' disks) against
``fit_ceiling_plane`` without seeds (the fit ``detect`` used before), on the
same frames: the random frames of ``benchmarks/accuracy_detect.py``'s plane
table (same seed, poses and tilts) and the end-wall strip with random tilts.

    python benchmarks/check_wall_poses.py [--step 0.25] [--headings 8] [--tilt 1.5,-2] [--realistic-frames 60]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from omniloc.localize.estimate import estimate_pose
from omniloc.geometry.camera import Camera
from omniloc.render.renderer import render
from omniloc.vision import detect, fit_ceiling_plane
from omniloc.world.model import default_world


def grid_poses(world, step: float, headings: int) -> np.ndarray:
    """Poses of a ``step`` grid strictly inside the room at ``headings`` headings, (N, 3)."""
    hx, hy = world.room.length / 2, world.room.width / 2
    xs = np.arange(-hx + step, hx - step / 2, step)
    ys = np.arange(-hy + step, hy - step / 2, step)
    th = np.arange(headings) * (2 * np.pi / headings)
    return np.array([(x, y, t) for x in xs for y in ys for t in th])


def check(world, poses, camera) -> dict:
    """Errors of detect and estimate_pose at each pose (noise none)."""
    centres = {b.code: np.array([b.x, b.y, world.room.height]) for b in world.beacons}
    nominal = Camera.from_params(world.camera)
    rows = []
    t_detect = 0.0
    for pose in poses:
        frame = render(world, pose, camera=camera)
        T_cw = np.linalg.inv(frame.T_world_camera)
        true_normal = T_cw[:3, :3] @ np.array([0.0, 0.0, 1.0])
        t0 = time.perf_counter()
        dets = detect(frame.rgb, frame.depth, frame.camera.K)
        t_detect += time.perf_counter() - t0
        normal_err = range_err = 0.0
        for d in dets:
            if d.normal_camera is not None:
                c = min(1.0, float(np.dot(d.normal_camera, true_normal)))
                normal_err = max(normal_err, math.degrees(math.acos(c)))
            if d.range_m is not None and d.code in centres:
                p = T_cw[:3, :3] @ centres[d.code] + T_cw[:3, 3]
                range_err = max(range_err, abs(d.range_m - float(np.linalg.norm(p))))
        fix = estimate_pose(dets, world, nominal)  # the tilt is measured from the detected normals
        pos_err = hdg_err = math.nan
        if fix.ok:
            pos_err = math.hypot(fix.x - pose[0], fix.y - pose[1])
            hdg_err = abs(math.degrees(math.remainder(fix.theta - pose[2], 2 * math.pi)))
        rows.append((len(dets), fix.ok, pos_err, hdg_err, normal_err, range_err, fix.reason))
    return {"rows": rows, "ms_per_detect": 1e3 * t_detect / max(len(poses), 1)}


def strip_poses(world, x_step: float = 0.05, y_step: float = 0.1) -> np.ndarray:
    """Poses in front of both end walls, facing them and facing away, (N, 3)."""
    xs = np.arange(2.5, world.room.length / 2 - 0.25 + 1e-9, x_step)
    ys = np.arange(-0.3, 0.3 + 1e-9, y_step)
    return np.array([(sx * x, y, t) for sx in (-1, 1) for x in xs for y in ys for t in (0.0, np.pi)])


def summarise(title: str, poses, out, worst: int) -> None:
    rows = out["rows"]
    n_det = np.array([r[0] for r in rows])
    ok = np.array([r[1] for r in rows])
    pos = np.array([r[2] for r in rows])
    hdg = np.array([r[3] for r in rows])
    nrm = np.array([r[4] for r in rows])
    rng = np.array([r[5] for r in rows])
    print(f"{title}: {len(poses)} poses")
    print(f"  fixes: {ok.sum()}; poses with >= 2 beacons detected but no fix: {int(((n_det >= 2) & ~ok).sum())}; "
          f"with < 2 beacons: {int((n_det < 2).sum())}")
    if ok.any():
        print(f"  position error over fixes: max {1e3 * np.nanmax(pos):.4f} mm, "
              f"RMS {1e3 * np.sqrt(np.nanmean(pos**2)):.4f} mm; fixes off by > 1 mm: {int((pos[ok] > 1e-3).sum())}")
        print(f"  heading error over fixes: max {np.nanmax(hdg):.5f} deg")
    print(f"  ceiling normal error (detections): max {nrm.max():.5f} deg; poses > 0.05 deg: {int((nrm > 0.05).sum())}")
    print(f"  range error (detections): max {1e3 * rng.max():.4f} mm; poses > 1 mm: {int((rng > 1e-3).sum())}")
    print(f"  detect: {out['ms_per_detect']:.3f} ms/frame (mean, noise none)")
    badness = np.where(ok, pos, np.where(n_det >= 2, np.inf, -1.0))
    order = np.argsort(-badness)[:worst]
    print("  worst poses (x, y, theta_deg): beacons, fix, pos err mm, normal err deg, reason")
    for i in order:
        if badness[i] < 0:
            break
        x, y, t = poses[i]
        print(f"    ({x:+.2f}, {y:+.2f}, {math.degrees(t):5.1f}): {n_det[i]}, {ok[i]}, "
              f"{1e3 * pos[i]:.4f}, {nrm[i]:.4f} {rows[i][6]}")


ROW_STEPS = (1, 2, 4)


def normal_errors(world, poses, tilts, rng) -> dict:
    """Normal error [rad] per frame, realistic noise, of detect's plane (seeded by the
    beacons) and of the unseeded fit, for each depth_row_step: {(kind, step): array}."""
    out = {(kind, r): [] for kind in ("seeded", "unseeded") for r in ROW_STEPS}
    for pose, tilt in zip(poses, tilts):
        camera = Camera.from_params(world.camera).with_tilt(tilt)
        frame = render(world, pose, noise="realistic", rng=rng, camera=camera)
        true_normal = np.linalg.inv(frame.T_world_camera)[:3, :3] @ np.array([0.0, 0.0, 1.0])
        for r in ROW_STEPS:
            dets = [d for d in detect(frame.rgb, frame.depth, camera.K, depth_row_step=r)
                    if d.normal_camera is not None]
            plane = fit_ceiling_plane(frame.depth, camera.K, row_step=r)
            for normal, kind in ((dets[0].normal_camera if dets else None, "seeded"),
                                 (plane.normal if plane is not None else None, "unseeded")):
                out[kind, r].append(math.acos(min(1.0, float(np.dot(normal, true_normal))))
                                    if normal is not None else math.nan)
    return {key: np.array(v) for key, v in out.items()}


def realistic_table(world, n_frames: int, seed: int) -> None:
    # the frames of accuracy_detect.plane_figures: same generator use, poses and tilts
    rng = np.random.default_rng(seed)
    hx, hy = world.room.length / 2 - 0.25, world.room.width / 2 - 0.25
    poses = np.column_stack([rng.uniform(-hx, hx, n_frames), rng.uniform(-hy, hy, n_frames),
                             rng.uniform(-np.pi, np.pi, n_frames)])
    random = []
    for pose in poses:
        tilt = rng.uniform(-2, 2, 2)
        random.append(normal_errors(world, [pose], [tilt], rng))
    random = {key: np.concatenate([r[key] for r in random]) for key in random[0]}
    strip = strip_poses(world, 0.1, 0.3)
    rng = np.random.default_rng(seed + 1)
    tilts = rng.uniform(-2, 2, (len(strip), 2))
    in_strip = normal_errors(world, strip, tilts, rng)

    def line(name, a):
        ok = np.isfinite(a)
        return (f"  {name:52s} RMS {np.sqrt(np.mean(a[ok] ** 2)):.2e} rad, max {a[ok].max():.2e} rad, "
                f"> 1e-3 rad: {int((a[ok] > 1e-3).sum())}, no plane: {int((~ok).sum())}")

    print("\nceiling normal error, noise realistic, tilt within +-2 deg:")
    for title, res in ((f" {n_frames} random frames of accuracy_detect (seed {seed}):", random),
                       (f" {len(strip)} frames in front of the end walls (x = +-2.5 ... +-3.7, y = -0.3, 0, 0.3, "
                        "0 / 180 deg):", in_strip)):
        print(title)
        for r in ROW_STEPS:
            print(line(f"detect, depth_row_step={r} (seeded by the beacons)", res["seeded", r]))
            print(line(f"fit_ceiling_plane, row_step={r}, no seeds (detect before)", res["unseeded", r]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=0.25, help="grid spacing [m]")
    parser.add_argument("--headings", type=int, default=8)
    parser.add_argument("--tilt", type=str, default="0,0", help="camera roll,pitch [deg]")
    parser.add_argument("--worst", type=int, default=6, help="worst poses to list")
    parser.add_argument("--realistic-frames", type=int, default=60, help="random realistic frames (0: skip)")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    world = default_world()
    tilt = tuple(float(v) for v in args.tilt.split(","))
    camera = Camera.from_params(world.camera).with_tilt(tilt)
    poses = grid_poses(world, args.step, args.headings)
    summarise(f"default world, noise none, tilt {tilt} deg, {args.step} m grid x {args.headings} headings",
              poses, check(world, poses, camera), args.worst)
    strip = strip_poses(world)
    summarise(f"end-wall strip, noise none, tilt {tilt} deg", strip, check(world, strip, camera), args.worst)
    if args.realistic_frames > 0:
        realistic_table(world, args.realistic_frames, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
