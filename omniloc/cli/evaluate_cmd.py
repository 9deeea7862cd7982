"""``omniloc evaluate``: localization accuracy over a grid of poses covering the room."""

from __future__ import annotations

import math
import sys

from . import CLIError
from ..io.output import atomic_path
from .._warmup import inputs_checked
from ._args import (add_world_argument, check_grid_poses, check_outputs, load_map_arg, load_world_arg, parse_int,
                    parse_seed, parse_vector, write_json)

HELP = "render, detect and localize over a grid of poses; report fix rate and error RMS / p95 / max"


def add_eval_arguments(parser, grid_default: float = 0.25) -> None:
    """The options ``evaluate`` and ``sweep`` share."""
    from ..localize import METHODS
    from ..sim.evaluate import NOISE_LEVELS

    add_world_argument(parser)
    parser.add_argument("--noise", choices=NOISE_LEVELS, default="realistic",
                        help="sensor noise (default realistic, as simulate; none gives exact images)")
    parser.add_argument("--method", choices=METHODS, default="best", help="localization method (default best)")
    parser.add_argument("--grid", type=float, default=grid_default, metavar="STEP_M",
                        help=f"grid spacing on the floor [m] (default {grid_default})")
    parser.add_argument("--headings", default="8", metavar="N", help="headings per position (default 8)")
    parser.add_argument("--margin", type=float, default=0.25, metavar="M",
                        help="distance of the grid from the walls [m] (default 0.25)")
    parser.add_argument("--trials", default="1", metavar="N",
                        help="noise draws per pose (default 1; always 1 with --noise none)")
    parser.add_argument("--seed", default="0", metavar="N", help="seed of the noise (default 0)")
    parser.add_argument("--render-distortion", metavar="K1,K2,P1,P2,K3",
                        help="render through this lens instead of the world's [camera] distortion, which the "
                             "localizer assumes (a miscalibrated lens; 0,0,0,0,0 renders a pinhole)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", metavar="N", help="local worker processes (default: all cores)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="Dask scheduler address (tcp://host:8786); needs the 'dask' extra")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON to PATH ('-' for stdout)")
    parser.add_argument("--plot", metavar="PATH.png", help="save a figure of the results")


def config_from_args(args, **overrides):
    """EvalConfig from the shared options; a bad value becomes one-line CLI error."""
    from ..sim.evaluate import EvalConfig

    from ..validate import MAX_HEADINGS

    args.workers = None if args.workers is None else parse_int(args.workers, "--workers", 1, 1024)
    args.headings = parse_int(args.headings, "--headings", 1, MAX_HEADINGS)
    args.trials = parse_int(args.trials, "--trials", 1, 100_000)
    args.seed = parse_seed(args.seed)
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    for name in ("grid", "margin"):
        value = getattr(args, name)
        if not math.isfinite(value):
            raise CLIError(f"--{name}: must be a finite number of metres, got {value}")
    if not args.grid > 0:
        raise CLIError(f"--grid: must be > 0 metres, got {args.grid}")
    if args.margin < 0:
        raise CLIError(f"--margin: must be >= 0 metres, got {args.margin}")
    kwargs = dict(step=args.grid, headings=args.headings, margin=args.margin, trials=args.trials,
                  noise=args.noise, method=args.method, seed=args.seed)
    if args.render_distortion is not None:
        kwargs["render_distortion"] = parse_vector(args.render_distortion, 5, "--render-distortion")
    kwargs.update(overrides)
    try:
        return EvalConfig(**kwargs)
    except ValueError as exc:  # a value from a sweep file's [evaluate] table
        raise CLIError(str(exc)) from None


def check_scheduler(address: str) -> str:
    """A Dask scheduler address ``tcp://HOST:PORT`` (or ``HOST:PORT``, ``tls://...``); CLIError naming --scheduler."""
    import re

    m = re.fullmatch(r"(?:(tcp|tls|inproc|ucx|ws|wss)://)?(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})/?", address.strip())
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise CLIError(f"--scheduler: expected an address such as tcp://HOST:8786, got {address!r}")
    return address


def check_grid(world, config) -> int:
    """Poses on the grid (without the trials); CLIError when the margin leaves no floor or beyond the limit."""
    frames = check_grid_poses(world, config.step, config.headings, config.margin, "--grid/--headings/--margin/--trials",
                              trials=config.trials)
    return frames // config.trials


def make_progress(args, total: int, label: str):
    """A progress bar on stderr: only when stdout and stderr are terminals and the JSON does not go to stdout."""
    from ..sim.progress import Progress

    enabled = args.json != "-" and _isatty(sys.stdout) and _isatty(sys.stderr)
    return Progress(total, label=label, enabled=enabled, stream=sys.stderr)


def _isatty(stream) -> bool:
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


def check_plot_path(path) -> None:
    check_outputs((path, "--plot", (".png",)))


def add_arguments(parser) -> None:
    from .simulate_cmd import add_map_arguments

    add_eval_arguments(parser)
    add_map_arguments(parser)


def run(args) -> int:
    from ..io.plots import plot_evaluation
    from ..sim.evaluate import evaluate

    check_outputs((args.plot, "--plot", (".png",)), (args.json, "--json", None),
                  inputs=[(args.world, "--world"), (args.map, "--map")])
    from .simulate_cmd import map_error_arg

    world = load_world_arg(args.world)
    config = config_from_args(args, map_error_m=map_error_arg(args.map_error))
    map_world = load_map_arg(args.map, world)
    poses = check_grid(world, config)
    inputs_checked(world=world, map_world=map_world, render_distortion=config.render_distortion, method=config.method,
                   noise=config.noise)
    with make_progress(args, poses * config.draws, "evaluate") as bar:
        try:
            ev = evaluate(world, config, workers=args.workers, scheduler=args.scheduler, progress=bar,
                          map_world=map_world)
        except ValueError as exc:
            if str(exc).startswith("map:"):
                raise CLIError(f"--{exc}") from None
            raise
    if args.plot:
        with atomic_path(args.plot) as tmp:
            plot_evaluation(ev, world, tmp)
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
