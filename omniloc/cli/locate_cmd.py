"""``omniloc locate``: the robot's pose from one RGB-D frame (image files and camera.json).

The camera's mount comes from camera.json's ``T_robot_camera`` when the file has
it, else from the world's ``[camera]`` (``--world``, or the default world).

Exit status: 0 with a fix; 1 when the frame gives no fix (too few or
inconsistent beacons: not an error, the reason is printed and, with ``--json``,
written with ``"ok": false``); 2 for bad input (missing or corrupt files,
mismatched sizes, a broken world file).
"""

from __future__ import annotations

import math

from . import CLIError
from ._args import add_world_argument, check_outputs, load_world_arg, write_json

HELP = "estimate the robot pose (x, y, theta) from an RGB image, a depth image and camera.json"


def add_arguments(parser) -> None:
    from ..localize import METHODS

    parser.add_argument("--rgb", metavar="FILE", required=True, help="8-bit RGB PNG")
    parser.add_argument("--depth", metavar="FILE", required=True,
                        help="depth image: float32 .npy in metres or 16-bit PNG (camera.json depth_scale)")
    parser.add_argument("--camera", metavar="FILE", required=True,
                        help="camera.json (width, height, K; the mount T_robot_camera when known, "
                             "else the world's [camera] mount is used)")
    add_world_argument(parser)
    parser.add_argument("--method", choices=METHODS, default="best",
                        help="paper: closed-form trilateration of the best triple; lsq: range least squares; "
                             "pose: 3-D beacon points aligned with the map; best (default): the most accurate, pose")
    parser.add_argument("--json", metavar="PATH", help="write the result as JSON to PATH ('-' for stdout only)")
    parser.epilog = "exit status: 0 fix, 1 no fix (reason printed), 2 bad input"


def run(args) -> int:
    from ..io.files import read_frame_files
    from ..localize.estimate import estimate_pose
    from ..vision.detect import detect

    check_outputs((args.json, "--json", None))
    world = load_world_arg(args.world)
    rgb, depth, camera = read_frame_files(args.rgb, args.depth, args.camera)
    if not camera.has_mount:  # an intrinsics-only camera file: the mount is the world's [camera]
        from ..geometry.camera import Camera

        camera = camera.with_mount(Camera.from_params(world.camera).T_robot_camera)
    ceiling = world.room.height - float(camera.T_robot_camera[2, 3])
    if not ceiling > 0:
        raise CLIError(
            f"{args.camera}: the camera sits {camera.T_robot_camera[2, 3]:g} m above the floor, "
            f"not below the world's ceiling at {world.room.height:g} m"
        )
    detections = detect(rgb, depth, camera.K, ceiling_distance_m=ceiling)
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
