"""``omniloc survey``: the beacon map, ceiling height and mount tilt from a recorded sequence.

The camera's mount comes from camera.json's ``T_robot_camera`` when the file has
it, else from the nominal world's ``[camera]``, as for ``locate --frames``.

Exit status: 0 when the survey ran (moved or unseen beacons are reported, not
errors); 2 for bad input (a missing or broken sequence folder or world file, a
bad option, frames that never localize against the nominal map).
"""

from __future__ import annotations

import math
import sys

from .._warmup import inputs_checked
from . import CLIError
from ._args import check_not_inputs, check_outputs, load_world_arg, parse_vector, sequence_inputs, write_json

HELP = "survey the beacon positions, ceiling height and camera tilt from a recorded sequence (--frames DIR)"


def add_arguments(parser) -> None:
    parser.add_argument("--frames", required=True, metavar="DIR",
                        help="recorded sequence folder: rgb_NNNNNN.png, depth_NNNNNN.png|.npy, camera.json (without "
                             "T_robot_camera, the --world's [camera] mount is used)")
    parser.add_argument("--world", required=True, metavar="NOMINAL.toml",
                        help="the nominal map (design or tape-measured): codes, rough positions, ceiling height")
    parser.add_argument("--out", required=True, metavar="SURVEYED.toml", help="write the surveyed world here")
    parser.add_argument("--anchor", action="append", default=[], metavar="INDEX=X,Y",
                        help="beacon INDEX (its place in the world file, from 0) is at X,Y [m]; repeat for more; "
                             "default: the surveyed map keeps the nominal map's centroid and orientation")
    parser.add_argument("--nominal-std", default="0.02", metavar="M",
                        help="how far off the nominal map is, per beacon and axis [m] (default 0.02)")
    parser.add_argument("--moved", default="10,5", metavar="MM,SIGMA",
                        help="a beacon moved when further than MM millimetres and SIGMA standard deviations "
                             "from its nominal position (default 10,5)")
    parser.add_argument("--min-views", type=int, default=5, metavar="N",
                        help="beacons seen in fewer frames are not surveyed (default 5)")
    parser.add_argument("--no-tilt", action="store_true",
                        help="hold the camera tilt at the nominal world's instead of estimating it")
    parser.add_argument("--json", metavar="PATH", help="write the report as JSON to PATH ('-' for stdout)")
    parser.epilog = "exit status: 0 surveyed, 2 bad input"


def parse_anchor(text: str) -> tuple[int, tuple[float, float]]:
    """``"3=1.5,-0.2"`` -> (3, (1.5, -0.2)); CLIError otherwise."""
    index, sep, xy = str(text).partition("=")
    if not sep:
        raise CLIError(f"--anchor: expected INDEX=X,Y (e.g. 3=1.5,-0.2), got {text!r}")
    try:
        i = int(index.strip())
    except ValueError:
        raise CLIError(f"--anchor: {index!r} is not a beacon index (in {text!r})") from None
    if i < 0:
        raise CLIError(f"--anchor: the beacon index must be >= 0, got {i} (in {text!r})")
    return i, parse_vector(xy, 2, "--anchor")


def _config(args):
    from ..localize.survey import SurveyConfig

    (nominal_std,) = parse_vector(args.nominal_std, 1, "--nominal-std")
    moved_mm, moved_sigma = parse_vector(args.moved, 2, "--moved")
    if not nominal_std > 0:
        raise CLIError(f"--nominal-std: must be > 0 m, got {args.nominal_std!r}")
    if not (moved_mm > 0 and moved_sigma > 0):
        raise CLIError(f"--moved: both numbers must be > 0, got {args.moved!r}")
    if args.min_views < 1:
        raise CLIError(f"--min-views: must be >= 1, got {args.min_views}")
    return SurveyConfig(nominal_std_m=nominal_std, moved_min_m=moved_mm / 1000.0, moved_sigma=moved_sigma,
                        min_views=args.min_views, estimate_tilt=not args.no_tilt)


def _detections(seq, world):
    """Detections of every frame; frames that cannot be read are skipped and counted."""
    from ..io.sequence import FrameError
    from ..vision.detect import detect

    rings = world.ring_counts
    options = {} if rings == (3,) else {"rings": rings}
    frames, skipped = [], []
    for i in range(len(seq)):
        try:
            rgb, depth = seq.frame(i)
        except FrameError as exc:
            skipped.append(str(exc))
            frames.append([])
            continue
        frames.append(detect(rgb, depth, seq.camera.K, distortion=seq.camera.distortion, **options))
    if len(skipped) == len(seq):
        raise CLIError(f"--frames: no frame of {seq.path} could be read ({skipped[0]})")
    return frames, skipped


def run(args) -> int:
    from ..io.output import write_text
    from ..io.sequence import open_sequence
    from ..localize.survey import survey
    from ..world.model import world_to_toml

    config = _config(args)
    anchors = dict(parse_anchor(a) for a in args.anchor)
    check_outputs((args.out, "--out", (".toml",)), (args.json, "--json", None), inputs=[(args.world, "--world")])
    nominal = load_world_arg(args.world)
    for i in anchors:
        if i >= len(nominal.beacons):
            raise CLIError(f"--anchor: beacon index {i} is not in {args.world} "
                           f"({len(nominal.beacons)} beacons, 0-{len(nominal.beacons) - 1})")
    seq = open_sequence(args.frames)
    check_not_inputs([(args.out, "--out"), (args.json, "--json")], sequence_inputs(seq))
    camera = seq.camera.or_mount_of(nominal.camera)  # an intrinsics-only camera.json: the world's [camera] mount
    inputs_checked(world=nominal, distortion=camera.distortion)
    frames, skipped = _detections(seq, nominal)
    result = survey(frames, nominal, camera=camera, anchors=anchors, config=config)
    write_text(args.out, world_to_toml(result.world))
    if args.json:
        data = result.to_dict()
        data["unreadable_frames"] = len(skipped)
        write_json(data, args.json)
    if args.json != "-":
        print(format_report(result, args.out, len(skipped)))
    for message in skipped[:3]:
        print(f"omniloc survey: skipped {message}", file=sys.stderr)
    return 0


def _mm(v: float, digits: int = 2) -> str:
    return f"{1000 * v:.{digits}f}" if math.isfinite(v) else "-"


def format_report(result, out: str, unreadable: int = 0) -> str:
    """The survey's summary and per-beacon table."""
    nominal = result.nominal
    lines = [
        f"omniloc survey: {len(result.poses)} frames ({result.frames_used} used"
        + (f", {unreadable} unreadable" if unreadable else "") + f"), {result.observations} beacon observations, "
        f"{int(result.estimated.sum())} of {len(nominal.beacons)} beacons surveyed in {result.wall_time_s:.1f} s",
        f"RMS residual: {result.rms_pixel:.3f} px bearing, {_mm(result.rms_range_m)} mm range; "
        f"{result.outliers} measurements beyond 5 sigma; {result.unmatched} detections matched no nominal beacon",
        f"ceiling height {result.ceiling_height:.4f} m +- {_mm(result.ceiling_height_std, 3)} mm "
        f"(nominal {nominal.room.height:g} m)",
    ]
    if math.isfinite(result.tilt_std_deg[0]):
        lines.append(f"camera tilt (roll, pitch) {result.tilt_deg[0]:.3f}, {result.tilt_deg[1]:.3f} deg "
                     f"+- {result.tilt_std_deg[0]:.3f}, {result.tilt_std_deg[1]:.3f}")
    gauge = ("anchors " + ", ".join(str(a) for a in sorted(result.anchors)) if result.anchors
             else "the nominal map's beacons that did not move")
    lines += [f"gauge: {gauge}", "",
              "index  code    x [m]    y [m]  std x [mm]  std y [mm]  views  shift [mm]  note"]
    for i, b in enumerate(nominal.beacons):
        note = ("MOVED" if i in result.moved else "never seen" if result.views[i] == 0
                else "too few views: nominal kept" if not result.estimated[i] else "")
        lines.append(f"{i:>5}  {b.code:<6} {result.xy[i, 0]:>7.4f}  {result.xy[i, 1]:>7.4f}  "
                     f"{_mm(result.std[i, 0], 3):>10}  {_mm(result.std[i, 1], 3):>10}  {int(result.views[i]):>5}  "
                     f"{_mm(result.shift_m[i], 1):>10}  {note}".rstrip())
    lines += ["", f"moved: {', '.join(str(i) for i in result.moved) or 'none'}; "
              f"never seen: {', '.join(str(i) for i in result.unseen) or 'none'}; "
              f"too few views: {', '.join(str(i) for i in result.rarely_seen) or 'none'}",
              f"surveyed world written to {out}"]
    return "\n".join(lines)
