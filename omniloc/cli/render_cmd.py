"""``omniloc render``: render one RGB-D frame at a pose and write rgb.png, depth.png, depth.npy, camera.json."""

from __future__ import annotations


import numpy as np

from . import CLIError
from ._args import add_world_argument, check_outputs, load_world_arg, parse_pose_deg, parse_seed

HELP = "render the camera's RGB and depth images at a robot pose and write them as files"


def add_arguments(parser) -> None:
    parser.add_argument("--pose", required=True, metavar="X,Y,THETA_DEG",
                        help="robot pose: x, y [m] and heading [degrees]")
    add_world_argument(parser)
    parser.add_argument("--noise", choices=("none", "realistic"), default="none",
                        help="camera model (default: none, exact images)")
    parser.add_argument("--seed", default="0", metavar="N",
                        help="seed of the noise (default 0); the same seed gives the same images")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="directory for rgb.png, depth.png, depth.npy and camera.json (created if needed; "
                             "its parent must exist)")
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
    from ..io.output import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def run(args) -> int:
    from ..io.files import write_camera_json, write_depth, write_rgb
    from ..render import render

    from ..io.output import check_output_dir

    pose = parse_pose_deg(args.pose, "--pose")
    seed = parse_seed(args.seed)
    out = check_output_dir(args.out, "--out")
    check_outputs((args.preview, "--preview", (".png",)))
    world = load_world_arg(args.world)
    x, y, _ = pose
    if not world.room.contains(x, y):
        raise CLIError(f"--pose: ({x:g}, {y:g}) m is outside the {world.room.length:g} x {world.room.width:g} m room")
    rng = np.random.default_rng(seed)
    frame = render(world, pose, noise=args.noise, rng=rng)
    out.mkdir(exist_ok=True)
    write_rgb(out / "rgb.png", frame.rgb)
    write_depth(out / "depth.png", frame.depth, frame.camera.depth_scale)
    write_depth(out / "depth.npy", frame.depth)
    write_camera_json(out / "camera.json", frame.camera, frame.T_world_camera)
    written = ["rgb.png", "depth.png", "depth.npy", "camera.json"]
    if args.preview is not None:
        x, y, th = pose
        write_preview(args.preview, frame.rgb, frame.depth,
                      f"pose ({x:g} m, {y:g} m, {np.degrees(th):g} deg), noise {args.noise}")
        written.append(str(args.preview))
    print(f"wrote {', '.join(written[:4])} to {out}" + (f" and {written[4]}" if len(written) > 4 else ""))
    return 0
