"""``omniloc print``: the beacons at true scale (PDF, SVG) and the installation plan (PDF, CSV)."""

from __future__ import annotations

from pathlib import Path

from . import CLIError
from ._args import add_world_argument, check_outputs, load_world_arg

HELP = "print every beacon at true scale (--out PDF, --svg DIR) and the installation plan (--plan PDF, --plan-csv)"


def add_arguments(parser) -> None:
    from ..deploy.page import PAPER_MM

    add_world_argument(parser)
    parser.add_argument("--out", metavar="BEACONS.pdf", help="the beacons as a PDF, one or more per page")
    parser.add_argument("--svg", metavar="DIR", help="the same pages as SVG files DIR/beacons_001.svg, ...")
    parser.add_argument("--paper", default="A4", metavar="SIZE",
                        help=f"paper: {' | '.join(PAPER_MM)} (default A4); larger beacons are tiled across pages")
    parser.add_argument("--overlap", type=float, default=10.0, metavar="MM",
                        help="overlap of the tiles of a beacon larger than the page [mm] (default 10)")
    parser.add_argument("--plan", metavar="PLAN.pdf", help="the installation plan: map, corner, order, positions")
    parser.add_argument("--plan-csv", metavar="PLAN.csv", help="the plan as CSV (positions from the corner in mm)")


def run(args) -> int:
    from ..deploy.page import paper_size, write_pdf, write_svg
    from ..deploy.plan import plan_pages, write_plan_csv
    from ..deploy.printing import beacon_pages
    from ..io.output import atomic_path, check_output_dir

    if not any((args.out, args.svg, args.plan, args.plan_csv)):
        raise CLIError("nothing to write: give --out BEACONS.pdf, --svg DIR, --plan PLAN.pdf or --plan-csv PLAN.csv")
    check_outputs((args.out, "--out", (".pdf",)), (args.plan, "--plan", (".pdf",)),
                  (args.plan_csv, "--plan-csv", (".csv",)), inputs=[(args.world, "--world")])
    if args.svg is not None:
        check_output_dir(args.svg, "--svg")
    try:
        paper_size(args.paper)
    except ValueError as exc:
        raise CLIError(f"--{exc}") from None
    if not 5 <= args.overlap <= 50:
        raise CLIError(f"--overlap: must be in [5, 50] mm, got {args.overlap:g}")
    world = load_world_arg(args.world)
    if args.out or args.svg:
        pages = beacon_pages(world, args.paper, args.overlap)
        if args.out:
            with atomic_path(args.out) as tmp:
                write_pdf(pages, tmp)
            print(f"wrote {args.out}: {len(world.beacons)} beacons on {len(pages)} {args.paper} pages")
        if args.svg:
            paths = write_svg(pages, args.svg, stem="beacons")
            print(f"wrote {len(paths)} SVG pages to {Path(args.svg)}")
    if args.plan:
        pages = plan_pages(world, args.paper)
        with atomic_path(args.plan) as tmp:
            write_pdf(pages, tmp)
        print(f"wrote {args.plan}: installation plan on {len(pages)} pages")
    if args.plan_csv:
        with atomic_path(args.plan_csv) as tmp:
            write_plan_csv(world, tmp)
        print(f"wrote {args.plan_csv}: {len(world.beacons)} beacons")
    return 0
