"""``omniloc locate``: the robot's pose from one RGB-D frame, or a trajectory from a recorded sequence.

The camera's mount comes from camera.json's ``T_robot_camera`` when the file has
it, else from the world's ``[camera]`` (``--world``, or the default world).

One frame (``--rgb``, ``--depth``, ``--camera``): exit status 0 with a fix; 1 when the
frame gives no fix (too few or inconsistent beacons: not an error, the reason is
printed and, with ``--json``, written with ``"ok": false``); 2 for bad input
(missing or corrupt files, mismatched sizes, a broken world file).

A sequence (``--frames DIR``, the folder format of docs/conventions.md): one row per
frame in ``--out traj.csv``; a frame that cannot be read or gives no fix is a row
with ok = 0 and the run goes on. Exit status 0 when at least one frame gave a fix,
1 when none did, 2 for a bad folder.
"""

from __future__ import annotations

import math

from . import CLIError
from .._warmup import inputs_checked
from ._args import (add_world_argument, check_not_inputs, check_outputs, load_world_arg, sequence_inputs,
                    write_json)

HELP = "estimate the robot pose (x, y, theta) from an RGB image, a depth image and camera.json"


def add_arguments(parser) -> None:
    from ..localize import METHODS

    parser.add_argument("--rgb", metavar="FILE", help="8-bit RGB PNG (one frame)")
    parser.add_argument("--depth", metavar="FILE",
                        help="depth image: float32 .npy in metres or 16-bit PNG (camera.json depth_scale)")
    parser.add_argument("--camera", metavar="FILE",
                        help="camera.json (width, height, K; the mount T_robot_camera when known, else the "
                             "world's [camera] mount is used); with --frames: instead of DIR/camera.json, which then need "
                             "not exist (its depth_scale decodes the depth PNGs)")
    add_world_argument(parser)
    parser.add_argument("--method", choices=METHODS, default="best",
                        help="paper: closed-form trilateration of the best triple; lsq: range least squares; "
                             "pose: 3-D beacon points aligned with the map; best (default): the most accurate, pose")
    parser.add_argument("--json", metavar="PATH", help="write the result as JSON to PATH ('-' for stdout only)")
    add_frames_arguments(parser)
    parser.epilog = ("exit status: 0 fix (with --frames: at least one frame gave a fix), 1 no fix (reason printed), "
                     "2 bad input")


def add_frames_arguments(parser) -> None:
    """The options of a run over a recorded sequence (``--frames``)."""
    group = parser.add_argument_group("recorded sequence")
    group.add_argument("--frames", metavar="DIR",
                       help="a sequence folder: rgb_NNNNNN.png, depth_NNNNNN.png or .npy, camera.json, "
                            "optional times.csv (frame,t_s)")
    group.add_argument("--ekf", action="store_true", help="smooth the fixes with a constant-velocity Kalman filter")
    group.add_argument("--out", metavar="TRAJ.csv",
                       help="write the trajectory: t_s,x_m,y_m,theta_rad,std_x_m,std_y_m,std_theta_rad,ok,codes")
    group.add_argument("--plot", metavar="PATH.png", help="save the path over the map")


def run(args) -> int:
    if args.frames is not None:
        return run_frames(args)
    for option in ("rgb", "depth", "camera"):
        if getattr(args, option) is None:
            raise CLIError(f"--{option}: required for one frame (or give a sequence folder with --frames)")
    for option in ("ekf", "out", "plot"):
        if getattr(args, option):
            raise CLIError(f"--{option}: only with --frames (a recorded sequence)")
    from ..io.files import read_frame_files

    check_outputs((args.json, "--json", None),
                  inputs=[(args.rgb, "--rgb"), (args.depth, "--depth"), (args.camera, "--camera"), (args.world, "--world")])
    world = load_world_arg(args.world)
    rgb, depth, camera = read_frame_files(args.rgb, args.depth, args.camera)
    camera = camera.or_mount_of(world.camera)
    ceiling = world.room.height - float(camera.T_robot_camera[2, 3])
    if not ceiling > 0:
        raise CLIError(
            f"{args.camera}: the camera sits {camera.T_robot_camera[2, 3]:g} m above the floor, "
            f"not below the world's ceiling at {world.room.height:g} m"
        )
    inputs_checked(world=world, distortion=camera.distortion, method=args.method)
    from ..localize.estimate import estimate_pose  # after the cold path's notice: they import numba
    from ..vision.detect import detect

    detections = detect(rgb, depth, camera.K, distortion=camera.distortion, ceiling_distance_m=ceiling,
                        rings=world.ring_counts)
    fix = estimate_pose(detections, world, camera, method=args.method)
    data = fix.to_dict()
    if args.json:
        write_json(data, args.json)
    if args.json != "-":
        print(_format(fix, data, [d.code for d in detections]))
    return 0 if fix.ok else 1


def _format(fix, data, detected) -> str:
    seen = ", ".join(detected) or "none"
    if not fix.ok:
        return f"no fix ({fix.method}): {fix.reason}\nbeacons detected: {seen}"
    return "\n".join(
        [
            f"x = {fix.x:.4f} m   y = {fix.y:.4f} m   theta = {math.degrees(fix.theta):.3f} deg",
            f"std: x {1e3 * data['std_x_m']:.2f} mm, y {1e3 * data['std_y_m']:.2f} mm, "
            f"theta {data['std_theta_deg']:.3f} deg",
            f"method {fix.method}, residual {1e3 * fix.residual_m:.2f} mm, "
            f"codes used: {', '.join(fix.codes_used)} (detected: {seen})",
            f"camera tilt from the ceiling plane: roll {fix.tilt_deg[0]:.3f} deg, pitch {fix.tilt_deg[1]:.3f} deg",
        ]
    )


def run_frames(args) -> int:
    """``locate --frames DIR``: a trajectory from a recorded sequence."""
    from ..io.sequence import open_sequence

    if args.rgb is not None or args.depth is not None:
        raise CLIError("--frames: reads the sequence folder; leave out --rgb and --depth")
    outputs = [(args.out, "--out"), (args.plot, "--plot"), (args.json, "--json")]
    check_outputs(*((v, o, s) for (v, o), s in zip(outputs, ((".csv",), (".png",), None))),
                  inputs=[(args.camera, "--camera"), (args.world, "--world")])
    world = load_world_arg(args.world)
    sequence = open_sequence(args.frames, args.camera)  # --camera: instead of DIR/camera.json, depth_scale too
    check_not_inputs(outputs, sequence_inputs(sequence))
    if args.camera is not None:
        size = _image_size(sequence.rgb_files[0])
        if size is not None and size != (sequence.camera.width, sequence.camera.height):
            raise CLIError(f"--camera: {args.camera} is {sequence.camera.width} x {sequence.camera.height} but the "
                           f"frames of {args.frames} are {size[0]} x {size[1]} ({sequence.rgb_files[0].name})")
    return report_frames(args, sequence, world, sequence.camera.or_mount_of(world.camera))


def _image_size(path):
    """(width, height) of an image from its header, or None when it cannot be read (that frame's row says why)."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return im.size
    except Exception:  # noqa: BLE001 - any unreadable file: Sequence.frame reports it per frame
        return None


def report_frames(args, sequence, world, camera) -> int:
    """Run the sequence, write --out / --plot / --json and print the summary; the exit status."""
    from ..io.output import atomic_path
    from ..io.trajectory import write_trajectory
    from ..localize.track import locate_sequence

    if not world.room.height - float(camera.T_robot_camera[2, 3]) > 0:
        raise CLIError(f"{args.frames}: the camera sits {camera.T_robot_camera[2, 3]:g} m above the floor, "
                       f"not below the world's ceiling at {world.room.height:g} m")
    inputs_checked(world=world, distortion=camera.distortion, method=args.method, ekf=args.ekf)
    traj = locate_sequence(sequence, world, camera, method=args.method, smooth=args.ekf)
    if args.out:
        write_trajectory(args.out, traj)
    if args.plot:
        from ..io.plots import plot_trajectory

        with atomic_path(args.plot) as tmp:
            plot_trajectory(traj, world, tmp)
    summary = frames_summary(traj, args.frames)
    if args.json:
        write_json(summary, args.json)
    if args.json != "-":
        print(format_frames(summary))
    return 0 if traj.fixes else 1


def frames_summary(traj, folder) -> dict:
    """JSON-ready summary of a sequence run (counts, rates, the first reason a frame had no fix)."""
    n = len(traj)
    unread = sum(1 for e, ok in zip(traj.errors, traj.ok) if not ok and e.startswith("frame "))
    first = next((f"frame {i}: {e}" if not e.startswith("frame ") else e
                  for i, (e, ok) in enumerate(zip(traj.errors, traj.ok)) if not ok), None)
    return {
        "frames_dir": str(folder),
        "frames": n,
        "fixes": traj.fixes,
        "unreadable": unread,
        "smoothed": traj.smoothed,
        "process_s": traj.process_s,
        "read_s": traj.read_s,
        "frames_per_s": traj.frames_per_s() if n and traj.process_s > 0 else None,
        "wall_time_s": traj.wall_s,
        "frames_per_s_with_decoding": n / traj.wall_s if traj.wall_s > 0 else None,
        "first_problem": first,
    }


def _format_rate(v) -> str:
    return "-" if v is None else f"{v:.0f}"


def format_frames(s: dict) -> str:
    lines = [
        f"{s['frames']} frames from {s['frames_dir']}: {s['fixes']} with a fix, {s['frames'] - s['fixes']} without"
        + (f" ({s['unreadable']} unreadable)" if s["unreadable"] else "")
        + (", constant-velocity smoothing" if s["smoothed"] else ""),
        f"{_format_rate(s['frames_per_s'])} frames/s decoding excluded (after the first frame; "
        f"{s['process_s']:.3f} s in all), "
        f"{_format_rate(s['frames_per_s_with_decoding'])} frames/s with reading and decoding "
        f"({s['wall_time_s']:.3f} s)",
    ]
    if s["first_problem"]:
        lines.append(f"first frame without a fix: {' '.join(s['first_problem'].split())[:200]}")
    return "\n".join(lines)
