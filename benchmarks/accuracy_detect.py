"""Accuracy of ``omniloc.vision.detect`` on rendered frames: recall, wrong codes, centre and range error.

Renders frames at random poses (fixed seed) in the default world and in a
second world with another room, other disk sizes and another, slightly tilted
camera, with noise "none" and "realistic", and compares each detection with the
ground truth: the beacon centre (world z = room height) projected with the
frame's camera and T_world_camera. A beacon counts for recall when its whole
outer disk lies at least 1 px inside the image (``coverage.visible_mask``).

Then the colour-constancy sweep: realistic frames of both worlds under every
per-channel white-balance gain in {0.7, 1.0, 1.3}^3 and exposures 0.3-1.6
(``tests/synthetic.camera_cast``: scaled, 2 levels of sensor noise, rounded and
clipped), detected with the default automatic balance and without it.

    python benchmarks/accuracy_detect.py [--frames 300] [--seed 1]
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

from omniloc.world.coverage import visible_mask
from omniloc.geometry.camera import Camera
from omniloc.render.renderer import render
from omniloc.vision import detect, fit_ceiling_plane
from omniloc.world.model import Beacon, CameraParams, Room, World, default_world, valid_codes

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from synthetic import camera_cast, score_detections  # noqa: E402 (the tests' camera model and scoring)


def other_world() -> World:
    """A 6 x 4 m room, 3 m high, smaller disks of other ratios, a wide 848 x 480 camera tilted by (0.8, -0.5) deg."""
    codes = valid_codes(3)
    xs, ys = (-2.2, -0.75, 0.75, 2.2), (-1.2, 0.0, 1.2)
    beacons = [
        Beacon(codes[i * 3 + j], x, y, (0.16, 0.09, 0.04)) for i, x in enumerate(xs) for j, y in enumerate(ys)
    ]
    return World(
        room=Room(6.0, 4.0, 3.0),
        beacons=tuple(beacons),
        camera=CameraParams(width=848, height=480, hfov_deg=87.0, mount_height=0.25, tilt_deg=(0.8, -0.5)),
    )


def random_poses(world: World, n: int, rng: np.random.Generator, margin: float = 0.3) -> np.ndarray:
    """``n`` poses uniform over the room ``margin`` [m] from the walls, uniform heading."""
    hx, hy = world.room.length / 2 - margin, world.room.width / 2 - margin
    return np.column_stack([rng.uniform(-hx, hx, n), rng.uniform(-hy, hy, n), rng.uniform(-np.pi, np.pi, n)])


def truth(world: World, frame):
    """Projected centre (B, 2) [px], camera-frame centre (B, 3) [m] and whether fully visible (B,)."""
    T_cw = np.linalg.inv(frame.T_world_camera)
    centres = np.array([[b.x, b.y, world.room.height] for b in world.beacons])
    p_cam = centres @ T_cw[:3, :3].T + T_cw[:3, 3]
    uv = frame.camera.project(p_cam)
    visible = visible_mask(world, frame.pose, frame.camera)[0]
    return uv, p_cam, visible


def evaluate(world: World, n_frames: int, noise: str, seed: int) -> dict:
    """Detection figures over ``n_frames`` renders at random poses."""
    rng = np.random.default_rng(seed)
    poses = random_poses(world, n_frames, rng)
    codes = [b.code for b in world.beacons]
    expected = found = wrong = 0
    centre_err, range_err = [], []
    t_detect = 0.0
    for pose in poses:
        frame = render(world, pose, noise=noise, rng=rng)
        uv, p_cam, visible = truth(world, frame)
        t0 = time.perf_counter()
        dets = detect(frame.rgb, frame.depth, frame.camera.K)
        t_detect += time.perf_counter() - t0
        matched = np.zeros(len(codes), bool)
        for d in dets:
            dist = np.hypot(uv[:, 0] - d.u, uv[:, 1] - d.v)
            i = int(np.argmin(dist))
            if dist[i] > 2.0 or codes[i] != d.code:
                wrong += 1
                continue
            matched[i] = True
            centre_err.append(dist[i])
            if d.range_m is not None:
                range_err.append(d.range_m - float(np.linalg.norm(p_cam[i])))
        expected += int(visible.sum())
        found += int((matched & visible).sum())
    ce, re = np.array(centre_err), np.array(range_err)
    return {
        "frames": n_frames,
        "visible": expected,
        "recall": found / max(expected, 1),
        "wrong_codes": wrong,
        "centre_rms_px": float(np.sqrt(np.mean(ce**2))) if ce.size else math.nan,
        "centre_max_px": float(ce.max()) if ce.size else math.nan,
        "range_rms_mm": 1e3 * float(np.sqrt(np.mean(re**2))) if re.size else math.nan,
        "range_mean_mm": 1e3 * float(np.mean(re)) if re.size else math.nan,
        "ms_per_detect": 1e3 * t_detect / n_frames,
    }


def plane_figures(world: World, n_frames: int, seed: int, row_steps=(1, 2, 4)) -> dict:
    """Error of the fitted ceiling normal [rad] and distance [m], realistic noise, random
    poses anywhere (walls and corners in view) and random camera tilts within +-2 deg."""
    rng = np.random.default_rng(seed)
    poses = random_poses(world, n_frames, rng, margin=0.25)
    angle = {r: [] for r in row_steps}
    dist = {r: [] for r in row_steps}
    for pose in poses:
        camera = Camera.from_params(world.camera).with_tilt(rng.uniform(-2, 2, 2))
        frame = render(world, pose, noise="realistic", rng=rng, camera=camera)
        R_cw = np.linalg.inv(frame.T_world_camera)[:3, :3]
        true_normal = R_cw @ np.array([0.0, 0.0, 1.0])
        true_dist = world.room.height - frame.T_world_camera[2, 3]
        for r in row_steps:
            plane = fit_ceiling_plane(frame.depth, camera.K, row_step=r)
            angle[r].append(math.acos(min(1.0, float(np.dot(plane.normal, true_normal)))))
            dist[r].append(plane.distance_m - true_dist)
    return {r: (np.array(angle[r]), np.array(dist[r])) for r in row_steps}


GAINS = list(itertools.product((0.7, 1.0, 1.3), repeat=3))
EXPOSURES = (0.3, 0.6, 1.0, 1.6)


def cast_sweep(worlds: dict, n_frames: int, seed: int) -> None:
    """Recall and wrong codes under every gain of GAINS at each exposure, with and without the balance,
    on the same ``n_frames`` realistic renders per world."""
    print(f"\ncolour constancy, realistic, {n_frames} frames per world, gains {{0.7, 1, 1.3}}^3 (27 casts) "
          "at each exposure:")
    print(f"{'world':36s} {'exposure':>8s} {'balance':>8s} {'recall min':>10s} {'recall all':>10s} {'wrong':>5s}")
    for name, world in worlds.items():
        rng = np.random.default_rng(seed)
        codes = [b.code for b in world.beacons]
        frames = []
        for pose in random_poses(world, n_frames, rng):
            frame = render(world, pose, noise="realistic", rng=rng)
            frames.append((frame, *truth(world, frame)))
        for exposure in EXPOSURES:
            for balance in ("auto", None):
                found = expected = wrong = 0
                worst = 1.0
                for gains in GAINS:
                    f_cast = e_cast = 0
                    for frame, uv, _, visible in frames:
                        rgb = camera_cast(frame.rgb, gains, exposure, 2.0, rng)
                        f, e, w = score_detections(detect(rgb, frame.depth, frame.camera.K, white_balance=balance),
                                                   uv, codes, visible)
                        f_cast, e_cast, wrong = f_cast + f, e_cast + e, wrong + w
                    found, expected = found + f_cast, expected + e_cast
                    worst = min(worst, f_cast / max(e_cast, 1))
                print(f"{name:36s} {exposure:8.1f} {str(balance):>8s} {100 * worst:9.2f}% "
                      f"{100 * found / max(expected, 1):9.2f}% {wrong:5d}")
    print("target (automatic balance): recall >= 99 % and no wrong code under every cast and exposure")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="frames per world and noise profile")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    worlds = {"default": default_world(), "other (6x4x3 m, 848x480, tilted)": other_world()}
    print(f"{'world':36s} {'noise':10s} {'visible':>7s} {'recall':>8s} {'wrong':>5s} "
          f"{'ctr RMS px':>10s} {'ctr max':>8s} {'rng RMS mm':>10s} {'rng mean':>9s}")
    for name, world in worlds.items():
        for noise in ("none", "realistic"):
            r = evaluate(world, args.frames, noise, args.seed)
            print(f"{name:36s} {noise:10s} {r['visible']:7d} {100 * r['recall']:7.2f}% {r['wrong_codes']:5d} "
                  f"{r['centre_rms_px']:10.4f} {r['centre_max_px']:8.4f} {r['range_rms_mm']:10.3f} "
                  f"{r['range_mean_mm']:9.3f}")
    print("targets: recall >= 99.9 %, no wrong code, centre RMS <= 0.05 px (none) / 0.15 px (realistic), "
          "range RMS <= 0.5 mm (none) / 2 mm (realistic)")
    cast_sweep(worlds, max(4, args.frames // 10), args.seed)
    n = max(20, args.frames // 5)
    print(f"\nceiling plane, default world, realistic, {n} frames anywhere in the room, tilt within +-2 deg:")
    for r, (a, d) in plane_figures(worlds["default"], n, args.seed).items():
        print(f"  depth_row_step={r}: normal error RMS {np.sqrt(np.mean(a**2)):.2e} rad, max {a.max():.2e} rad "
              f"(x 3.9 m = {3.9e3 * np.sqrt(np.mean(a**2)):.2f} / {3.9e3 * a.max():.2f} mm); "
              f"distance RMS {1e3 * np.sqrt(np.mean(d**2)):.2f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
