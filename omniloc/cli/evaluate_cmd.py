"""``omniloc evaluate``: localization accuracy over a grid of poses covering the room."""

from __future__ import annotations

import math
import sys

from . import CLIError
from ._args import add_world_argument, load_world_arg, write_json

HELP = "render, detect and localize over a grid of poses; report fix rate and error RMS / p95 / max"


def add_eval_arguments(parser, grid_default: float = 0.25) -> None:
    """The options ``evaluate`` and ``sweep`` share."""
    from ..localize import METHODS

    add_world_argument(parser)
    parser.add_argument("--noise", choices=("none", "realistic"), default="none", help="sensor noise (default none)")
    parser.add_argument("--method", choices=METHODS, default="best", help="localization method (default best)")
    parser.add_argument("--grid", type=float, default=grid_default, metavar="STEP_M",
                        help=f"grid spacing on the floor [m] (default {grid_default})")
    parser.add_argument("--headings", type=int, default=8, metavar="N", help="headings per position (default 8)")
    parser.add_argument("--margin", type=float, default=0.25, metavar="M",
                        help="distance of the grid from the walls [m] (default 0.25)")
    parser.add_argument("--trials", type=int, default=1, metavar="N",
                        help="noise draws per pose (default 1; always 1 with --noise none)")
    parser.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the noise (default 0)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: all cores)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="Dask scheduler address (tcp://host:8786); needs the 'dask' extra")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH ('-' for stdout)")
    parser.add_argument("--plot", metavar="PATH.png", help="save a figure of the results")


def config_from_args(args, **overrides):
    """EvalConfig from the shared options; a bad value becomes one-line CLI error."""
    from ..sim.evaluate import EvalConfig

    if args.workers is not None and args.workers < 1:
        raise CLIError(f"--workers: must be >= 1, got {args.workers}")
    for name in ("grid", "margin"):
        value = getattr(args, name)
        if not math.isfinite(value):
            raise CLIError(f"--{name}: must be a finite number of metres, got {value}")
    if not args.grid > 0:
        raise CLIError(f"--grid: must be > 0 metres, got {args.grid}")
    if args.margin < 0:
        raise CLIError(f"--margin: must be >= 0 metres, got {args.margin}")
    for name in ("headings", "trials"):
        if getattr(args, name) < 1:
            raise CLIError(f"--{name}: must be >= 1, got {getattr(args, name)}")
    if args.seed < 0:
        raise CLIError(f"--seed: must be >= 0, got {args.seed}")
    kwargs = dict(step=args.grid, headings=args.headings, margin=args.margin, trials=args.trials,
                  noise=args.noise, method=args.method, seed=args.seed)
    kwargs.update(overrides)
    return EvalConfig(**kwargs)


def check_grid(world, config) -> int:
    """Poses on the grid; CLIError when the margin leaves no floor."""
    from ..world.coverage import pose_grid

    try:
        return pose_grid(world, config.step, config.headings, config.margin)[3].reshape(-1, 3).shape[0]
    except ValueError as exc:
        raise CLIError(f"--margin: {exc}") from None


def make_progress(args, total: int, label: str):
    """A progress bar on stderr: only when stdout and stderr are terminals and the JSON does not go to stdout."""
    from ..sim.progress import Progress

    enabled = args.json != "-" and _isatty(sys.stdout) and _isatty(sys.stderr)
    return Progress(total, label=label, enabled=enabled, stream=sys.stderr)


def _isatty(stream) -> bool:
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


def check_plot_path(path) -> None:
    if path is not None and not str(path).lower().endswith(".png"):
        raise CLIError(f"--plot: expected a .png file name, got {path!r}")


def add_arguments(parser) -> None:
    from .simulate_cmd import add_map_arguments

    add_eval_arguments(parser)
    add_map_arguments(parser)


def run(args) -> int:
    from ..sim.evaluate import evaluate, plot_evaluation

    check_plot_path(args.plot)
    from .simulate_cmd import map_error_arg

    world = load_world_arg(args.world)
    config = config_from_args(args, map_error_m=map_error_arg(args.map_error))
    map_world = None if args.map is None else load_world_arg(args.map)
    poses = check_grid(world, config)
    with make_progress(args, poses * config.draws, "evaluate") as bar:
        try:
            ev = evaluate(world, config, workers=args.workers, scheduler=args.scheduler, progress=bar,
                          map_world=map_world)
        except ValueError as exc:
            if str(exc).startswith("map:"):
                raise CLIError(f"--{exc}") from None
            raise
    if args.plot:
        plot_evaluation(ev, world, args.plot)
    if args.json:
        write_json(ev.to_dict(), args.json)
        if args.json == "-":
            return 0
    print(format_evaluation(ev))
    return 0


def format_evaluation(ev) -> str:
    """The human-readable summary of an Evaluation."""
    c = ev.config
    lines = [
        f"{ev.poses} poses ({len(ev.xs)} x {len(ev.ys)} positions, {c.step:g} m grid, {c.headings} headings, "
        f"{c.margin:g} m from the walls), {ev.frames} frames, noise {c.noise}, method {c.method}, seed {c.seed}",
        f"ran in {ev.wall_time_s:.1f} s ({ev.workers}), {ev.frames / max(ev.wall_time_s, 1e-9):.0f} frames/s",
        f"fix rate: {100 * ev.fix_rate:.2f} %",
        f"position error [mm]: RMS {_mm(ev.position_rms_m)}  p95 {_mm(ev.position_p95_m)}  max {_mm(ev.position_max_m)}",
        f"heading error [deg]: RMS {_deg(ev.heading_rms_deg)}  p95 {_deg(ev.heading_p95_deg)}  max {_deg(ev.heading_max_deg)}",
        f"beacons in full view: min {int(ev.visible.min()) if ev.visible.size else 0}; "
        f"poses seeing >= 3: {100 * float((ev.visible >= 3).mean()) if ev.visible.size else 0:.1f} %",
    ]
    return "\n".join(lines)


def _mm(v: float) -> str:
    return f"{1000 * v:.2f}" if math.isfinite(v) else "n/a"


def _deg(v: float) -> str:
    return f"{v:.3f}" if math.isfinite(v) else "n/a"
