"""``omniloc render``: render one RGB-D frame at a pose (rgb.png, depth.png, depth.npy, camera.json),
or a recorded sequence along a path (``--path traj.csv``: the folder format ``locate --frames`` reads)."""

from __future__ import annotations

import contextlib
import math
import os

import numpy as np

from . import CLIError
from .._warmup import inputs_checked
from ._args import add_world_argument, check_not_inputs, check_outputs, load_world_arg, parse_pose_deg, parse_seed, parse_vector

HELP = "render the camera's RGB and depth images at a robot pose and write them as files"


def add_arguments(parser) -> None:
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--pose", metavar="X,Y,THETA_DEG", help="robot pose: x, y [m] and heading [degrees]")
    where.add_argument("--path", metavar="TRAJ.csv",
                       help="render a sequence: one frame per row of t_s,x_m,y_m,theta_rad (further columns "
                            "ignored, e.g. a trajectory from locate --frames) into --out as rgb_NNNNNN.png, "
                            "depth_NNNNNN.png, camera.json, times.csv")
    add_world_argument(parser)
    from ..render.noise import NOISE_LEVELS

    parser.add_argument("--noise", choices=NOISE_LEVELS, default="none",
                        help="camera model (default: none, exact images); harsh adds white-balance and exposure "
                             "drift, motion blur (with --velocity), JPEG 4:2:0, depth holes and flying pixels")
    parser.add_argument("--velocity", metavar="VX,VY,OMEGA_DEG",
                        help="the robot's body velocity during the exposure [m/s, m/s, deg/s], for motion blur "
                             "(one frame only, not with --path)")
    parser.add_argument("--time", type=float, metavar="S",
                        help="time of the frame [s]: white balance and exposure follow their drift path (one frame "
                             "only; with --path each frame's time is its t_s)")
    parser.add_argument("--render-distortion", metavar="K1,K2,P1,P2,K3",
                        help="render through this lens instead of the world's [camera] distortion; camera.json "
                             "still gets the world's (a miscalibrated lens, as the localizer would see it); "
                             "with --pose or --path")
    parser.add_argument("--seed", default="0", metavar="N",
                        help="seed of the noise (default 0); the same seed gives the same images")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="directory for rgb.png, depth.png, depth.npy and camera.json (created if needed; "
                             "its parent must exist)")
    parser.add_argument("--preview", metavar="PNG",
                        help="also write one picture with the RGB image and the depth map side by side")
    parser.add_argument("--depth-format", choices=("png", "npy"), default="png",
                        help="with --path: depth as 16-bit PNG in mm (default) or float32 .npy in metres")


_FRAME_FILES = ("rgb.png", "depth.png", "depth.npy", "camera.json")  # what --pose writes into --out


def write_preview(path, rgb: np.ndarray, depth: np.ndarray, title: str = "") -> None:
    """Save RGB and depth [m] side by side, with a colour bar in metres, as a PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = depth.shape
    fig = Figure(figsize=(11, 4.4 * h / w + 0.8), dpi=100)
    FigureCanvasAgg(fig)
    ax_rgb, ax_depth = fig.subplots(1, 2)
    ax_rgb.imshow(rgb)
    ax_rgb.set_title("RGB")
    from matplotlib import colormaps

    shown = np.ma.masked_equal(depth, 0.0)
    im = ax_depth.imshow(shown, cmap=colormaps["viridis"].with_extremes(bad="black"))
    ax_depth.set_title("depth (black: invalid)")
    for ax in (ax_rgb, ax_depth):
        ax.set_xlabel("u [px]")
        ax.set_ylabel("v [px]")
    fig.colorbar(im, ax=ax_depth, label="depth [m]", fraction=0.046, pad=0.04)
    if title:
        fig.suptitle(title)
    from ..io.output import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def run(args) -> int:
    from ..geometry.camera import Camera
    from ..io.files import write_camera_json, write_depth, write_rgb
    from ..io.output import check_output_dir

    if args.path is not None:
        return run_path(args)
    pose = parse_pose_deg(args.pose, "--pose")
    seed = parse_seed(args.seed)
    out = check_output_dir(args.out, "--out")
    check_outputs((args.preview, "--preview", (".png",)), inputs=[(args.world, "--world")])
    check_not_inputs([(out / f, "--out") for f in _FRAME_FILES], [(args.world, "--world")])
    world = load_world_arg(args.world)
    camera = Camera.from_params(world.camera)  # what camera.json says: the localizer's lens
    check_pose_in_room(world, camera, pose, "--pose")
    velocity = None
    if args.velocity is not None:
        vx, vy, w = parse_vector(args.velocity, 3, "--velocity")
        velocity = (vx, vy, math.radians(w))
    if args.time is not None and not math.isfinite(args.time):
        raise CLIError(f"--time: expected a finite time in seconds, got {args.time!r}")
    lens = render_lens(camera, args.render_distortion)
    inputs_checked(world=world, render_distortion=lens.distortion, noise=args.noise)
    from ..render import render  # after the cold path's notice: it imports numba

    rng = np.random.default_rng(seed)
    frame = render(world, pose, noise=args.noise, rng=rng, camera=lens, time_s=args.time, velocity=velocity)
    out.mkdir(exist_ok=True)
    write_rgb(out / "rgb.png", frame.rgb)
    write_depth(out / "depth.png", frame.depth, frame.camera.depth_scale)
    write_depth(out / "depth.npy", frame.depth)
    write_camera_json(out / "camera.json", camera, frame.T_world_camera)
    written = list(_FRAME_FILES)
    if args.preview is not None:
        x, y, th = pose
        write_preview(args.preview, frame.rgb, frame.depth,
                      f"pose ({x:g} m, {y:g} m, {np.degrees(th):g} deg), noise {args.noise}")
        written.append(str(args.preview))
    print(f"wrote {', '.join(written[:4])} to {out}" + (f" and {written[4]}" if len(written) > 4 else ""))
    return 0


def check_pose_in_room(world, camera, pose, where: str) -> None:
    """CLIError naming ``where`` unless the robot at ``pose`` and its camera's optical centre are strictly
    inside the room, as the renderer needs (a pose on a wall is refused here, before anything is written)."""
    x, y, _ = pose
    room = world.room
    if not room.contains(x, y):
        raise CLIError(f"{where}: ({x:g}, {y:g}) m is outside the {room.length:g} x {room.width:g} m room")
    cx, cy, cz = (float(c) for c in camera.T_world_camera(pose)[:3, 3])
    if not (abs(cx) < room.length / 2 and abs(cy) < room.width / 2 and 0.0 < cz < room.height):
        raise CLIError(f"{where}: at ({x:g}, {y:g}) m the camera's optical centre ({cx:g}, {cy:g}, {cz:g}) m is not "
                       f"strictly inside the {room.length:g} x {room.width:g} x {room.height:g} m room (|x| < "
                       f"{room.length / 2:g}, |y| < {room.width / 2:g}, 0 < z < {room.height:g})")


def render_lens(camera, text):
    """The camera to render through: ``camera``, or with ``--render-distortion``'s coefficients."""
    if text is None:
        return camera
    return camera.with_distortion(parse_vector(text, 5, "--render-distortion"))


def run_path(args) -> int:
    """``render --path``: a sequence folder along the poses of a trajectory CSV.

    Every pose is checked before anything is written, and the frames are written to a
    temporary folder beside ``--out`` that is moved into place only when all are done."""
    from ..geometry.camera import Camera
    from ..io.files import write_camera_json
    from ..io.output import check_output_dir
    from ..io.sequence import write_frame, write_times
    from ..io.trajectory import read_path

    for option, why in (("preview", "only for one frame (--pose)"),
                        ("velocity", "only for one frame (--pose); --path renders each frame without motion blur"),
                        ("time", "only for one frame (--pose); with --path each frame's time is its t_s")):
        if getattr(args, option) is not None:
            raise CLIError(f"--{option}: {why}")
    seed = parse_seed(args.seed)
    out = check_output_dir(args.out, "--out")
    if out.is_dir() and any(out.glob("rgb_*.png")) or (out / "times.csv").exists():
        raise CLIError(f"--out: {out} already holds a sequence; give an empty or new directory")
    check_not_inputs([(out / "camera.json", "--out"), (out / "times.csv", "--out")],
                     [(args.path, "--path"), (args.world, "--world")])
    times, poses = read_path(args.path)
    world = load_world_arg(args.world)
    camera = Camera.from_params(world.camera)  # what camera.json says: the localizer's lens
    lens = render_lens(camera, args.render_distortion)
    for i, pose in enumerate(poses):
        check_pose_in_room(world, lens, tuple(pose), f"--path: {args.path}, line {i + 2}")
    inputs_checked(world=world, render_distortion=lens.distortion, noise=args.noise)
    from ..render import render  # after the cold path's notice: it imports numba

    rng = np.random.default_rng(seed)
    with _staging_dir(out) as tmp:
        for i, pose in enumerate(poses):  # white balance and exposure drift along the sequence's times
            frame = render(world, tuple(pose), noise=args.noise, rng=rng, camera=lens, time_s=float(times[i]))
            write_frame(tmp, i, frame.rgb, frame.depth, args.depth_format, camera.depth_scale)
        write_times(tmp, times)
        write_camera_json(tmp / "camera.json", camera)
    print(f"wrote {len(poses)} frames ({args.depth_format} depth), camera.json and times.csv to {out}")
    return 0


@contextlib.contextmanager
def _staging_dir(out):
    """A new folder beside ``out`` to write into; on success its files move into ``out`` (created if
    needed), on an error it is removed and ``out`` is left as it was."""
    import secrets
    import shutil

    name = f".{out.name}.{secrets.token_hex(4)}.tmp"
    tmp = out / name if out.exists() else out.with_name(name)  # where check_output_dir found it writable
    tmp.mkdir()
    try:
        yield tmp
        if not out.exists():
            os.replace(tmp, out)
            return
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
        tmp.rmdir()
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
