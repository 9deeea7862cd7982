"""``omniloc render``: render one RGB-D frame at a pose and write rgb.png, depth.png, depth.npy, camera.json."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import CLIError
from ._args import add_world_argument, load_world_arg, parse_pose_deg, parse_vector

HELP = "render the camera's RGB and depth images at a robot pose and write them as files"


def add_arguments(parser) -> None:
    parser.add_argument("--pose", required=True, metavar="X,Y,THETA_DEG",
                        help="robot pose: x, y [m] and heading [degrees]")
    add_world_argument(parser)
    parser.add_argument("--noise", choices=("none", "realistic", "harsh"), default="none",
                        help="camera model (default: none, exact images); harsh adds white-balance and exposure "
                             "drift, motion blur (with --velocity), JPEG 4:2:0, depth holes and flying pixels")
    parser.add_argument("--velocity", metavar="VX,VY,OMEGA_DEG",
                        help="the robot's body velocity during the exposure [m/s, m/s, deg/s], for motion blur")
    parser.add_argument("--time", type=float, metavar="S",
                        help="time of the frame [s]: white balance and exposure follow their drift path")
    parser.add_argument("--render-distortion", metavar="K1,K2,P1,P2,K3",
                        help="render through this lens instead of the world's [camera] distortion; camera.json "
                             "still gets the world's (a miscalibrated lens, as the localizer would see it)")
    parser.add_argument("--seed", type=int, default=0, metavar="N",
                        help="seed of the noise (default 0); the same seed gives the same images")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="directory for rgb.png, depth.png, depth.npy and camera.json (created if needed)")
    parser.add_argument("--preview", metavar="PNG",
                        help="also write one picture with the RGB image and the depth map side by side")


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
    fig.savefig(path, format="png")


def run(args) -> int:
    from ..geometry.camera import Camera
    from ..io.files import write_camera_json, write_depth, write_rgb
    from ..render import render

    pose = parse_pose_deg(args.pose, "--pose")
    world = load_world_arg(args.world)
    if args.preview is not None and not str(args.preview).lower().endswith(".png"):
        raise CLIError(f"--preview: expected a .png file name, got {args.preview!r}")
    rng = np.random.default_rng(args.seed)
    velocity = None
    if args.velocity is not None:
        vx, vy, w = parse_vector(args.velocity, 3, "--velocity")
        velocity = (vx, vy, math.radians(w))
    if args.time is not None and not math.isfinite(args.time):
        raise CLIError(f"--time: expected a finite time in seconds, got {args.time!r}")
    camera = Camera.from_params(world.camera)
    lens = camera
    if args.render_distortion is not None:
        lens = camera.with_distortion(parse_vector(args.render_distortion, 5, "--render-distortion"))
    frame = render(world, pose, noise=args.noise, rng=rng, camera=lens, time_s=args.time, velocity=velocity)

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CLIError(f"--out: {out} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    write_rgb(out / "rgb.png", frame.rgb)
    write_depth(out / "depth.png", frame.depth, frame.camera.depth_scale)
    write_depth(out / "depth.npy", frame.depth)
    write_camera_json(out / "camera.json", camera, frame.T_world_camera)
    written = ["rgb.png", "depth.png", "depth.npy", "camera.json"]
    if args.preview is not None:
        x, y, th = pose
        write_preview(args.preview, frame.rgb, frame.depth,
                      f"pose ({x:g} m, {y:g} m, {np.degrees(th):g} deg), noise {args.noise}")
        written.append(str(args.preview))
    print(f"wrote {', '.join(written[:4])} to {out}" + (f" and {written[4]}" if len(written) > 4 else ""))
    return 0
