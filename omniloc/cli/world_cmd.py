"""``omniloc world``: print the effective world and how well its beacons cover the room."""

from __future__ import annotations

from . import CLIError
from .._warmup import inputs_checked
from ._args import add_world_argument, check_grid_poses, check_outputs, load_world_arg, parse_int, parse_vector, write_json

HELP = "print the world (default corridor or a TOML file) and its beacon coverage; --check validates a file"


def add_arguments(parser) -> None:
    add_world_argument(parser)
    parser.add_argument("--check", metavar="FILE", help="only validate FILE; print 'ok' and exit 0 when it is valid")
    parser.add_argument("--json", metavar="PATH", help="write the world and coverage as JSON to PATH ('-' for stdout)")
    parser.add_argument("--step", default="0.25", metavar="M", help="coverage grid spacing [m] (default 0.25)")
    parser.add_argument("--headings", default="16", metavar="N", help="headings per grid position (default 16)")
    parser.add_argument("--margin", default="0.25", metavar="M",
                        help="distance kept from the walls [m] (default 0.25)")
    parser.add_argument("--views", action="store_true",
                        help="also check that every view of the grid identifies its pose (localization without a prior)")


def run(args) -> int:
    from ..world.model import load_world, world_to_dict

    check_outputs((args.json, "--json", None), inputs=[(args.check, "--check"), (args.world, "--world")])
    if args.check:
        world = load_world(args.check)
        print(f"{args.check}: ok ({len(world.beacons)} beacons, room {world.room.length} x {world.room.width} x {world.room.height} m)")
        return 0
    from ..validate import MAX_HEADINGS

    args.step = parse_vector(args.step, 1, "--step")[0]
    args.margin = parse_vector(args.margin, 1, "--margin")[0]
    args.headings = parse_int(args.headings, "--headings", 1, MAX_HEADINGS)
    if not args.step > 0:
        raise CLIError(f"--step: must be > 0 metres, got {args.step:g}")
    if args.margin < 0:
        raise CLIError(f"--margin: must be >= 0 metres, got {args.margin:g}")
    world = load_world_arg(args.world)
    check_grid_poses(world, args.step, args.headings, args.margin, "--step/--headings/--margin")
    inputs_checked(views=args.views)
    from ..world.coverage import coverage  # after the cold path's notice: it imports numba

    cov = coverage(world, step=args.step, headings=args.headings, margin=args.margin)
    data = world_to_dict(world)
    data["coverage"] = {"step_m": args.step, "headings": args.headings, "margin_m": args.margin, **cov.summary()}
    if args.views:
        from ..world.uniqueness import view_uniqueness

        data["views"] = view_uniqueness(world, step=args.step, headings=args.headings, margin=args.margin).summary()
    if args.json:
        write_json(data, args.json)
        if args.json == "-":
            return 0
    print(_format(data))
    return 0


def _format(data: dict) -> str:
    room, cam, cov = data["room"], data["camera"], data["coverage"]
    lines = [
        f"room: {room['length']} x {room['width']} m, ceiling {room['height']} m",
        f"camera: {cam['width']} x {cam['height']} px, hfov {cam['hfov_deg']} deg, "
        f"{cam['mount_height']} m above the floor, tilt {cam['tilt_deg']} deg",
        f"beacons ({len(data['beacons'])}):",
        "  code      x [m]     y [m]  radii [m]",
    ]
    for b in data["beacons"]:
        radii = ", ".join(f"{r:.3f}" for r in b["radii"])
        lines.append(f"  {b['code']:<5} {b['x']:>8.3f}  {b['y']:>8.3f}  {radii}")
    lines.append(
        f"coverage over {cov['poses']} poses ({cov['step_m']} m grid, {cov['headings']} headings, "
        f"{cov['margin_m']} m from the walls): min {cov['min_visible']} / median {cov['median_visible']:g} "
        f"beacons in full view; {100 * cov['fraction_at_least_3']:.1f} % of poses see >= 3 non-collinear"
    )
    views = data.get("views")
    if views is not None:
        margin = views["margin_beacons"]
        lines.append(
            f"views: {views['views']} distinct; "
            + ("every one identifies its pose" if views["unique"]
               else f"{views['ambiguous_views']} ambiguous at {views['ambiguous_poses']} poses (a prior is needed there)")
            + (f"; any {margin} beacons seen together identify it" if margin else "")
        )
    return "\n".join(lines)
