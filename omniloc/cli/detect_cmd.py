"""``omniloc detect``: find and decode the ceiling beacons in one RGB-D frame.

Prints one line per beacon (code, centre, range), or with ``--json`` writes
``{"beacons": [Detection.to_dict(), ...]}``; ``--overlay`` writes the image with
the detections drawn on it. Exit status 0 (also when no beacon is found), 2 for
bad input.
"""

from __future__ import annotations


from . import CLIError
from .._warmup import inputs_checked
from ._args import check_outputs, load_world_arg, write_json
from ..errors import InputError

HELP = "find and decode the ceiling beacons in an RGB image (+ depth): centres, bearings, ranges"


def _ceiling_distance(text: str) -> float:
    """``--ceiling-distance`` [m]: a number within ``validate.CEILING_DISTANCE_RANGE_M``. argparse
    shows an ArgumentTypeError's own text (any other error as "invalid <function> value")."""
    import argparse

    from ..validate import check_ceiling_distance

    try:
        return check_ceiling_distance(float(text), "distance")
    except ValueError as exc:
        message = (f"expected a number, got {text!r:.60}" if str(exc).startswith("could not convert")
                   else str(exc).partition(": ")[2])  # check_ceiling_distance names "distance: ..."
        raise argparse.ArgumentTypeError(message) from None


def add_arguments(parser) -> None:
    parser.add_argument("--rgb", metavar="FILE", required=True, help="8-bit RGB PNG")
    parser.add_argument("--depth", metavar="FILE",
                        help="depth image: float32 .npy in metres or 16-bit PNG (camera.json depth_scale); "
                             "optional")
    parser.add_argument("--camera", metavar="FILE", required=True,
                        help="camera.json (K, size; optional depth_scale and distortion, which bearings, points "
                             "and normals are undistorted with)")
    parser.add_argument("--json", metavar="PATH", help="write the detections as JSON to PATH ('-' for stdout only)")
    parser.add_argument("--overlay", metavar="PNG", help="write the image with the detections drawn on it")
    parser.add_argument("--ceiling-distance", metavar="M", type=_ceiling_distance,
                        help="distance camera -> ceiling [m] to use when there is no usable depth")
    parser.add_argument("--min-saturation", metavar="S", type=float,
                        help="least (max - min) / max of a coloured pixel, 0..1 (default 0.3)")
    parser.add_argument("--min-chroma", metavar="LEVELS", type=int,
                        help="least max - min of a coloured pixel, 1..255 (default 40)")
    parser.add_argument("--hue-tolerance", metavar="DEG", type=float,
                        help="largest hue distance from pure red / green / blue, degrees (default 40)")
    parser.add_argument("--min-blob-pixels", metavar="N", type=int, help="ignore smaller blobs (default 12)")
    look_for = parser.add_mutually_exclusive_group()
    look_for.add_argument("--world", metavar="FILE",
                          help="world file (TOML): look only for the ring counts of its beacons")
    look_for.add_argument("--rings", metavar="N[,N...]",
                          help="look only for beacons of these disk counts (default: every count a world may hold)")


def _ring_counts(args) -> tuple[int, ...] | None:
    """The ring counts to look for: from ``--rings``, from the ``--world`` file's beacons, or None (every count)."""
    from ..world.model import RING_COUNTS

    allowed = ", ".join(str(r) for r in RING_COUNTS)
    if args.rings is not None:
        counts = []
        for part in str(args.rings).split(","):
            try:
                n = int(part.strip())
            except ValueError:
                raise CLIError(f"--rings: {part.strip()!r} is not an integer (in {args.rings!r}); "
                               f"allowed disk counts: {allowed}") from None
            if n not in RING_COUNTS:
                raise CLIError(f"--rings: {n} disks is not a beacon's disk count (in {args.rings!r}); "
                               f"allowed: {allowed}")
            counts.append(n)
        return tuple(sorted(set(counts)))
    if args.world is not None:  # a world file holds at least one beacon
        return load_world_arg(args.world).ring_counts
    return None


def _options(args) -> dict:
    options = {
        "rings": _ring_counts(args),
        "ceiling_distance_m": args.ceiling_distance,
        "min_saturation": args.min_saturation,
        "min_chroma": args.min_chroma,
        "hue_tolerance_deg": args.hue_tolerance,
        "min_blob_pixels": args.min_blob_pixels,
    }
    return {k: v for k, v in options.items() if v is not None}


def _read(args):
    from ..io import files as imageio

    if args.depth is not None:
        return imageio.read_frame_files(args.rgb, args.depth, args.camera)
    rgb = imageio.read_rgb(args.rgb)
    camera, _ = imageio.read_camera_json(args.camera)
    if rgb.shape[:2] != (camera.height, camera.width):
        raise CLIError(f"{args.rgb}: image is {rgb.shape[1]} x {rgb.shape[0]} but {args.camera} says "
                         f"{camera.width} x {camera.height}")
    return rgb, None, camera


def run(args) -> int:
    check_outputs((args.json, "--json", None), (args.overlay, "--overlay", (".png",)),
                  inputs=[(args.rgb, "--rgb"), (args.depth, "--depth"), (args.camera, "--camera"), (args.world, "--world")])
    options = _options(args)
    rgb, depth, camera = _read(args)
    inputs_checked(distortion=camera.distortion)
    from ..vision.detect import detect  # after the cold path's notice: it imports numba

    detections = detect(rgb, depth, camera.K, distortion=camera.distortion, **options)
    if args.overlay:
        from ..io import files as imageio
        from ..io.overlay import draw_detections

        imageio.write_rgb(args.overlay, draw_detections(rgb, detections))
    if args.json:
        write_json({"beacons": [d.to_dict() for d in detections]}, args.json)
    if args.json != "-":
        print(_format(detections))
    return 0


def _format(detections) -> str:
    if not detections:
        return "no beacons found"
    lines = [f"{len(detections)} beacon(s):", f"{'code':>6s} {'u px':>9s} {'v px':>9s} {'range m':>9s} {'pixels':>7s}"]
    for d in detections:
        rng = "-" if d.range_m is None else f"{d.range_m:.4f}"
        lines.append(f"{d.code:>6s} {d.u:9.3f} {d.v:9.3f} {rng:>9s} {d.n_pixels:7d}")
    return "\n".join(lines)
