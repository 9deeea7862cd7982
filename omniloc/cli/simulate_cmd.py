"""``omniloc simulate``: drive the robot to a target in closed loop and report like the paper's Tables 2 and 3."""

from __future__ import annotations

import math
import sys

from . import CLIError
from .._warmup import inputs_checked
from ._args import add_world_argument, check_outputs, load_map_arg, load_world_arg, parse_pose_deg, parse_seed, parse_vector, write_json

HELP = "drive the robot to --target in closed loop (camera, detection, localization, EKF, control) and report"


def add_arguments(parser) -> None:
    parser.add_argument("--target", required=True, metavar="X,Y,THETA_DEG",
                        help="target pose [m, m, degrees], e.g. 3,1,-11.6 or -1,0,0")
    parser.add_argument("--start", default="0,0,0", metavar="X,Y,THETA_DEG", help="start pose (default 0,0,0)")
    add_world_argument(parser)
    parser.add_argument("--noise", default="realistic", help="none | realistic (default) | harsh: image noise (harsh: real cameras' troubles too) and wheel slip")
    parser.add_argument("--seed", default="0", help="seed of all randomness (default 0)")
    parser.add_argument("--controller", default="paper",
                        help="paper (default: rotate, drive, rotate) | holonomic (translate and rotate at once)")
    parser.add_argument("--estimator", default="ekf", help="ekf (default: odometry fused with fixes) | raw (latest fix)")
    parser.add_argument("--camera-rate", default="30", metavar="HZ", help="camera frames per second (default 30)")
    parser.add_argument("--latency", default="1", metavar="FRAMES",
                        help="camera periods before a frame's fix steers the robot: 1 (default; detection "
                             "overlaps the next frame) or 0")
    parser.add_argument("--max-time", default="120", metavar="S", help="simulated time limit [s] (default 120)")
    parser.add_argument("--tolerance", default="3,0.3", metavar="MM,DEG",
                        help="the true pose counts as on target within these (default 3 mm, 0.3 degrees)")
    parser.add_argument("--tilt-error", default="0,0", metavar="ROLL,PITCH",
                        help="mount error of the true camera [degrees]; the estimator assumes none (default 0,0)")
    add_map_arguments(parser)
    parser.add_argument("--render-distortion", metavar="K1,K2,P1,P2,K3",
                        help="render through this lens instead of the world's [camera] distortion, which the "
                             "localizer assumes (a miscalibrated lens; 0,0,0,0,0 renders a pinhole)")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH ('-' for stdout)")
    parser.add_argument("--plot", metavar="PATH.png", help="save heading, x and y against time and the map")
    parser.add_argument("--animate", metavar="PATH.gif", help="save an animation of the run")
    parser.add_argument("--log", metavar="PATH.csv", help="write one CSV row per camera frame")


def add_map_arguments(parser) -> None:
    """``--map`` and ``--map-error``: the believed map the robot localizes against (simulate, evaluate)."""
    parser.add_argument("--map", metavar="W.toml",
                        help="world file whose beacons are the map the robot localizes against (for example "
                             "a surveyed one); the camera still sees --world (default: the map is --world)")
    parser.add_argument("--map-error", default="0", metavar="SIGMA_M",
                        help="add a random error of this standard deviation [m] per beacon and axis to the map, "
                             "drawn from --seed (default 0)")


def map_error_arg(text: str) -> float:
    """``--map-error`` as metres, CLIError unless a number in [0, 1]."""
    value = parse_vector(text, 1, "--map-error")[0]
    if not 0 <= value <= 1:
        raise CLIError(f"--map-error: expected a standard deviation in [0, 1] m, got {text!r}")
    return value


def _number(text: str, name: str) -> float:
    return parse_vector(text, 1, name)[0]


def _seed(text: str) -> int:
    return parse_seed(text, "--seed")


def _latency(text: str) -> int:
    if str(text).strip() not in ("0", "1"):
        raise CLIError(f"--latency: expected 0 or 1 camera periods, got {text!r}")
    return int(text)


def config_from_args(args):
    """The SimConfig the command line describes (CLIError / ValueError on bad input)."""
    from ..sim.simulation import SimConfig

    check_outputs((args.json, "--json", None), (args.plot, "--plot", (".png",)), (args.animate, "--animate", (".gif",)),
                  (args.log, "--log", (".csv",)), inputs=[(args.world, "--world"), (args.map, "--map")])
    tol_mm, tol_deg = parse_vector(args.tolerance, 2, "--tolerance")
    try:
        return SimConfig(
            target=parse_pose_deg(args.target, "--target"),
            start=parse_pose_deg(args.start, "--start"),
            controller=args.controller,
            estimator=args.estimator,
            noise=args.noise,
            seed=_seed(args.seed),
            camera_rate=_number(args.camera_rate, "--camera-rate"),
            latency_frames=_latency(args.latency),
            max_time_s=_number(args.max_time, "--max-time"),
            tilt_error_deg=parse_vector(args.tilt_error, 2, "--tilt-error"),
            render_distortion=None if args.render_distortion is None else parse_vector(
                args.render_distortion, 5, "--render-distortion"),
            position_tol_m=tol_mm / 1000.0,
            heading_tol_deg=tol_deg,
            map_error_m=map_error_arg(args.map_error),
        )
    except CLIError:
        raise
    except ValueError as exc:  # name the option as typed
        message = str(exc)
        for field, option in (("camera_rate", "--camera-rate"), ("max_time", "--max-time"),
                              ("tilt_error", "--tilt-error"), ("position_tol_m", "--tolerance"),
                              ("heading_tol_deg", "--tolerance")):
            if message.startswith(field + ":"):
                message = option + message[len(field):]
        if message.split(":")[0] in ("target", "start", "controller", "estimator", "noise", "seed"):
            message = "--" + message
        raise CLIError(message) from None


def run(args) -> int:
    from ..io.output import atomic_path
    from ..sim.simulation import check_start_and_target, result_to_dict, simulate, write_log_csv

    config = config_from_args(args)
    world = load_world_arg(args.world)
    map_world = load_map_arg(args.map, world)
    try:
        check_start_and_target(world, config)
    except ValueError as exc:
        raise CLIError(f"--{exc}") from None
    inputs_checked(world=world, map_world=map_world, render_distortion=config.render_distortion,
                   noise=config.noise)
    try:
        result = simulate(world, config, map_world=map_world)
    except ValueError as exc:
        message = str(exc)
        if message.startswith(("target:", "start:", "map:")):
            message = "--" + message
        raise CLIError(message) from None

    if args.json:
        write_json(result_to_dict(result), args.json)
    if args.json != "-":
        print(format_report(result))
    if args.log:
        with atomic_path(args.log) as tmp:
            write_log_csv(result, tmp)
    if args.plot or args.animate:
        from ..io import plots

        if args.plot:
            with atomic_path(args.plot) as tmp:
                plots.plot_run(result, tmp)
        if args.animate:
            with atomic_path(args.animate) as tmp:
                plots.animate_run(result, tmp)
    if not result.reached:
        print(f"omniloc simulate: {result.reason}", file=sys.stderr)
        return 1
    return 0


def _f(v: float, digits: int = 4) -> str:
    return f"{v:.{digits}f}" if math.isfinite(v) else "-"


def format_report(result) -> str:
    """The table laid out like the paper's Tables 2 and 3, then a summary."""
    c = result.config
    head = (f"omniloc simulate: {c.controller} controller, {c.estimator} estimator, {c.noise} noise, seed {c.seed}, "
            f"latency {c.latency_frames} frame{'s' if c.latency_frames != 1 else ''}; "
            f"start ({c.start[0]:g}, {c.start[1]:g}, {math.degrees(c.start[2]):g} deg) -> "
            f"target ({c.target[0]:g}, {c.target[1]:g}, {math.degrees(c.target[2]):g} deg)")
    cols = ("point", "t [s]", "x true", "x est.", "y true", "y est.", "distance error [m]", "loc. error [mm]", "")
    rows = []
    for cp in result.checkpoints:
        rows.append((cp.label, f"{cp.t_s:.2f}", _f(cp.true[0]), _f(cp.estimate[0]), _f(cp.true[1]),
                     _f(cp.estimate[1]), _f(cp.distance_error_m), _f(1000 * cp.localization_error_m, 2), cp.note))
    widths = [max(len(str(r[i])) for r in (cols, *rows)) for i in range(len(cols))]
    align = ["<"] + [">"] * 7 + ["<"]

    def line(r):
        return "  ".join(f"{str(v):{a}{w}}" for v, a, w in zip(r, align, widths)).rstrip()

    lines = [head, "", line(cols), "  ".join("-" * w for w in widths[:-1])]
    lines += [line(r) for r in rows]
    lines += [
        "",
        "distance error: true position to target; loc. error: true to estimated position.",
        "",
        f"final distance to target  {1000 * result.final_distance_error_m:.2f} mm",
        f"final heading error       {result.final_heading_error_deg:.3f} deg",
        f"localization error        RMS {1000 * result.localization_rms_m:.2f} mm, "
        f"max {1000 * result.localization_max_m:.2f} mm",
        f"simulated time            {result.sim_time_s:.2f} s",
        f"wall time                 {result.wall_time_s:.2f} s",
        *([f"compile time              {result.compile_time_s:.1f} s (numba kernels for this CPU, once; "
           "not in the wall time)"] if result.compile_time_s >= 0.05 else []),
        f"frames processed          {result.frames} ({result.fixes} with a fix)",
        f"real-time factor          {result.real_time_factor:.1f}",
        "time per frame            " + ", ".join(
            f"{k} {1e3 * v / max(result.frames, 1):.3f} ms" for k, v in result.timing_s.items())
        + (" (detect and estimate beside the next render)" if c.latency_frames else ""),
        f"result                    {result.reason}",
    ]
    return "\n".join(lines)
