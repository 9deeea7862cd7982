"""``omniloc sweep``: localization error against one parameter (values on the command line or a TOML file)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from . import CLIError
from .._warmup import inputs_checked
from ._args import check_outputs, load_world_arg, write_json
from .evaluate_cmd import add_eval_arguments, check_grid, config_from_args, make_progress

HELP = "vary one parameter (noise, hfov, image size, heights, disk radii, tilt) and report error against it"


def add_arguments(parser) -> None:
    from ..sim.sweep import PARAMETERS

    parser.add_argument("param", metavar="PARAM|FILE.toml",
                        help="one of: " + ", ".join(PARAMETERS) + "; or a TOML sweep file")
    parser.add_argument("values", nargs="*", metavar="VALUE",
                        help="values of PARAM, e.g. 50 60 70, or 320x240 640x480 for image-size")
    add_eval_arguments(parser, grid_default=0.5)
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = "parameters:\n" + "\n".join(f"  {k:<15} {v}" for k, v in PARAMETERS.items())


def run(args) -> int:
    from ..io.output import atomic_path
    from ..io.plots import plot_sweep
    from ..sim.sweep import apply_parameter, load_sweep_file, parse_value, run_sweep

    sweep_file = args.param if args.param.lower().endswith(".toml") else None
    check_outputs((args.plot, "--plot", (".png",)), (args.json, "--json", None),
                  inputs=[(args.world, "--world"), (sweep_file, "PARAM")])
    if args.param.lower().endswith(".toml"):
        if args.values:
            raise CLIError(f"values: give them in the sweep file {args.param}, not on the command line")
        spec = load_sweep_file(args.param)
        param, values = spec.param, spec.values
        renamed = {"grid": "step"}
        config = config_from_args(args, **{renamed.get(k, k): v for k, v in spec.settings.items()})
        world = load_world_arg(args.world if args.world is not None else spec.world)
        source = Path(args.param).name
    else:
        if not args.values:
            raise CLIError(f"values: give one or more values of {args.param}")
        param = args.param
        try:
            values = [parse_value(param, v) for v in args.values]
        except ValueError as exc:
            message = str(exc)
            raise CLIError(message if message.startswith(param) else f"{param}: {message}") from None
        config = config_from_args(args)
        world = load_world_arg(args.world)
        source = None
    for v in values:  # every value gives a valid world and grid before any work
        w, c = apply_parameter(world, config, param, v)
        check_grid(w, c)
    inputs_checked(world=world, render_distortion=config.render_distortion, method=config.method,
                   noise=config.noise)
    poses = check_grid(world, config)
    total = poses * (config.trials if param in ("depth-noise", "colour-noise") else config.draws)
    with make_progress(args, total * len(values), "sweep") as bar:
        sweep = run_sweep(world, param, values, config, workers=args.workers, scheduler=args.scheduler, progress=bar)
    if args.plot:
        with atomic_path(args.plot) as tmp:
            plot_sweep(sweep, tmp)
    if args.json:
        data = sweep.to_dict()
        if source:
            data["file"] = source
        write_json(data, args.json)
        if args.json == "-":
            return 0
    print(format_sweep(sweep))
    return 0


def format_sweep(sweep) -> str:
    """A table: one row per value."""
    rows = sweep.to_dict()["results"]
    width = max(len("value"), *(len(r["value"]) for r in rows))
    lines = [
        f"sweep of {sweep.param} ({sweep.to_dict()['description']})",
        f"{'value':>{width}}  {'fix %':>7}  {'pos RMS mm':>10}  {'pos p95 mm':>10}  {'pos max mm':>10}  "
        f"{'head RMS deg':>12}  {'head max deg':>12}",
    ]
    for r in rows:
        lines.append(
            f"{r['value']:>{width}}  {100 * r['fix_rate']:7.2f}  {_mm(r['position_rms_m']):>10}  "
            f"{_mm(r['position_p95_m']):>10}  {_mm(r['position_max_m']):>10}  "
            f"{_deg(r['heading_rms_deg']):>12}  {_deg(r['heading_max_deg']):>12}"
        )
    return "\n".join(lines)


def _mm(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{1000 * v:.2f}"


def _deg(v) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.3f}"
