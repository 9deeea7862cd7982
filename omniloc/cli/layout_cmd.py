"""``omniloc layout``: propose a ceiling beacon layout for a room and write it as a world file."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from . import CLIError
from .._warmup import inputs_checked
from ._args import check_outputs, parse_vector, write_json

HELP = "propose a ceiling layout with >= 3 usable beacons everywhere, as few as possible; write a world file"


def add_arguments(parser) -> None:
    parser.add_argument("--room", required=True, metavar="L,W,H", help="room length, width, ceiling height [m]")
    parser.add_argument("--camera", metavar="WIDTH,HEIGHT,HFOV",
                        help="image size [px] and horizontal field of view [deg] (default 640,480,60)")
    parser.add_argument("--mount-height", type=float, metavar="M", help="camera height above the floor [m] (default 0.1)")
    parser.add_argument("--rings", type=int, default=None, metavar="N",
                        help="disks per beacon: 3 * 2^(N-1) codes (default: the fewest that work, from 2)")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S",
                        help="finish within about S seconds: every stage (lattice, repair, removal, unique-view "
                             "rounds) stops early enough for the final coverage pass, timed from the first pass "
                             "over the check grid; writes the best layout that meets the coverage guarantees "
                             "(exit 1 when none does yet)")
    parser.add_argument("--radii", metavar="R1,R2,...", help="disk radii [m], outer first (default 0.20,0.13,0.06 for 3 rings)")
    parser.add_argument("--margin", type=float, default=0.25, metavar="M",
                        help="cover every pose this far from the walls [m] (default 0.25)")
    parser.add_argument("--min-spread", type=float, default=0.1, metavar="M",
                        help="smallest RMS distance of the visible beacons from a line [m] (default 0.1)")
    parser.add_argument("--iterations", type=int, default=3000, metavar="N",
                        help="most beacons tried for removal once every pose is covered (default 3000)")
    parser.add_argument("--lattices", type=int, default=1, metavar="N",
                        help="in rooms whose first lattice has at most 60 beacons, also thin the next N-1 denser "
                             "lattices and keep the fewest beacons (default 1)")
    parser.add_argument("--seed", type=int, default=0, metavar="N",
                        help="seed of the removal order and of the code changes for unique views (default 0)")
    parser.add_argument("--out", required=True, metavar="WORLD.toml", help="world file to write")
    parser.add_argument("--plot", metavar="PATH.png", help="save the layout over its coverage map")
    parser.add_argument("--json", metavar="PATH", help="write the summary and beacons as JSON to PATH ('-' for stdout)")


def run(args) -> int:
    from ..io.output import atomic_path
    from ..world.layout_config import LayoutConfig, LayoutTimeLimit
    from ..world.model import RING_COUNTS, CameraParams, Room, load_world, world_to_dict, world_to_toml

    length, width, height = parse_vector(args.room, 3, "--room")
    room = Room(length, width, height)
    cam = {}
    if args.camera is not None:
        w, h, hfov = parse_vector(args.camera, 3, "--camera")
        if w != int(w) or h != int(h):
            raise CLIError(f"--camera: width and height must be whole pixels, got {args.camera!r}")
        cam.update(width=int(w), height=int(h), hfov_deg=hfov)
    if args.mount_height is not None:
        cam["mount_height"] = args.mount_height
    camera = CameraParams(**cam)
    if camera.mount_height >= room.height:
        raise CLIError(f"--mount-height: {camera.mount_height} m is not below the ceiling ({room.height} m)")
    if args.rings is not None and args.rings not in RING_COUNTS:
        raise CLIError(f"--rings: must be {RING_COUNTS[0]} to {RING_COUNTS[-1]} (the ring counts world files accept), "
                       f"got {args.rings}")
    if args.time_limit is not None and not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise CLIError(f"--time-limit: expected a number of seconds > 0, got {args.time_limit}")
    radii = None
    if args.radii is not None:
        parts = args.radii.split(",")
        radii = parse_vector(args.radii, len(parts), "--radii")
        _check_radii(radii, args.rings)
    check_outputs((args.out, "--out", (".toml",)), (args.plot, "--plot", (".png",)), (args.json, "--json", None))
    if args.iterations < 1:
        raise CLIError(f"--iterations: must be >= 1, got {args.iterations}")
    if args.lattices < 1:
        raise CLIError(f"--lattices: must be >= 1, got {args.lattices}")
    if args.seed < 0:
        raise CLIError(f"--seed: must be >= 0, got {args.seed}")
    try:
        config = LayoutConfig(margin=args.margin, min_spread=args.min_spread, iterations=args.iterations,
                              lattices=args.lattices, seed=args.seed)
    except ValueError as exc:  # name the option as typed: "min_spread: ..." -> "--min-spread: ..."
        name, _, rest = str(exc).partition(":")
        raise CLIError(f"--{name.replace('_', '-')}:{rest}") from None
    inputs_checked()
    from ..world.layout import propose_layout  # after the cold path's notice: it imports numba

    status = _status_line() if sys.stderr.isatty() else None
    try:
        layout = propose_layout(room, camera, rings=args.rings, radii=radii, config=config,
                                time_limit=args.time_limit, progress=status)
    except LayoutTimeLimit as exc:
        if status is not None:
            status.end()
        print(f"omniloc layout: {exc} (--time-limit {args.time_limit:g} s)", file=sys.stderr)
        return 1
    if status is not None:
        status.end()
    out = Path(args.out)
    text = world_to_toml(layout.world)
    with atomic_path(out) as tmp:
        tmp.write_text(text)
        load_world(tmp)  # what we write must read back
    if args.plot:
        from ..io.plots import plot_layout

        with atomic_path(args.plot) as tmp:
            plot_layout(layout, tmp)
    summary = layout.summary()
    if args.json:
        write_json({"out": str(out), **summary, "world": world_to_dict(layout.world)}, args.json)
        if args.json == "-":
            return 0
    print(f"{summary['beacons']} beacons of {'/'.join(map(str, summary['rings']))} rings "
          f"({summary['distinct_codes']} distinct codes"
          f"{', codes reused' if summary['codes_reused'] else ''}) for a {length:g} x {width:g} m room, "
          f"ceiling {height:g} m; regular lattice needed {summary['lattice_beacons']}")
    print(f"check grid ({config.check_step:g} m, {config.check_headings} headings, {config.margin:g} m from the walls): "
          f"{summary['poses']} poses, min {summary['min_visible']} / median {summary['median_visible']:g} in full view, "
          f"{100 * summary['fraction_at_least_3']:.2f} % with >= 3 spread >= {config.min_spread:g} m")
    views = summary.get("views")
    if views is not None:
        margin = views["margin_beacons"]
        print(f"views: {views['views']} distinct on the check grid; "
              + ("every one identifies its pose" if views["unique"] else f"{views['ambiguous_views']} ambiguous (a prior is needed there)")
              + (f"; any {margin} beacons seen together identify it" if margin else ""))
    print(f"wrote {out}")
    return 0


def _check_radii(radii, rings) -> None:
    """``--radii`` gets the checks of a world file's beacon radii (``Beacon``), before any compile."""
    from ..world.model import RING_COUNTS, Beacon, WorldError, valid_codes

    if len(radii) not in RING_COUNTS or (rings is not None and len(radii) != rings):
        wanted = f"{rings} (--rings)" if rings is not None else f"{RING_COUNTS[0]} to {RING_COUNTS[-1]}"
        raise CLIError(f"--radii: {len(radii)} radii given; one per disk is needed: {wanted}")
    try:
        Beacon(valid_codes(len(radii))[0], 0.0, 0.0, tuple(radii))
    except WorldError as exc:
        raise CLIError(f"--radii: {str(exc).removeprefix('beacon radii: ')}") from None


class _status_line:
    """One self-rewriting status line on stderr (a terminal): the search stage and the seconds spent."""

    def __init__(self):
        self.start = time.monotonic()
        self.width = 0

    def __call__(self, text: str) -> None:
        line = f"layout [{time.monotonic() - self.start:6.1f} s] {text}"
        sys.stderr.write("\r" + line.ljust(self.width))
        sys.stderr.flush()
        self.width = len(line)

    def end(self) -> None:
        sys.stderr.write("\r" + " " * self.width + "\r")
        sys.stderr.flush()
