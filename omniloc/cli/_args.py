"""Parsing helpers shared by the subcommands."""

from __future__ import annotations

import json
import math
import sys

from . import CLIError

__all__ = ["parse_vector", "parse_pose_deg", "parse_int", "parse_seed", "load_world_arg", "load_map_arg",
           "write_json", "add_world_argument", "check_outputs", "check_grid_poses", "check_not_inputs",
           "sequence_inputs"]


def parse_vector(text: str, n: int, name: str) -> tuple[float, ...]:
    """``"3,1,-11.6"`` -> (3.0, 1.0, -11.6); CLIError naming ``name`` unless exactly ``n`` finite numbers."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != n:
        raise CLIError(f"{name}: expected {n} comma-separated numbers, got {text!r}")
    values = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise CLIError(f"{name}: {p!r} is not a number (in {text!r})") from None
        if not math.isfinite(v):
            raise CLIError(f"{name}: {p!r} is not a finite number (in {text!r})")
        values.append(v)
    return tuple(values)


def parse_pose_deg(text: str, name: str) -> tuple[float, float, float]:
    """``"X,Y,THETA_DEG"`` -> (x [m], y [m], theta [rad])."""
    x, y, th = parse_vector(text, 3, name)
    return x, y, math.radians(th)


def add_world_argument(parser) -> None:
    parser.add_argument("--world", metavar="FILE", help="world file (TOML); default: the paper's corridor")


def load_world_arg(path):
    """The world named by ``--world`` (a WorldError propagates as exit 2), or the default."""
    from ..world.model import default_world, load_world

    return default_world() if path is None else load_world(path)


def load_map_arg(path, world):
    """``--map``: the believed map's world (None without one), refused with the other input checks,
    before any compile, when it describes another room than ``world`` (``deploy.map_error``)."""
    if path is None:
        return None
    from ..deploy.map_error import check_same_room

    map_world = load_world_arg(path)
    try:
        check_same_room(world, map_world)
    except ValueError as exc:
        raise CLIError(f"--{exc}") from None
    return map_world


def write_json(data, target: str) -> None:
    """Write ``data`` as JSON to ``target`` (a path, written atomically, or ``-`` for stdout)."""
    from ..io.output import write_text

    text = json.dumps(data, indent=2, allow_nan=False)
    if target == "-":
        sys.stdout.write(text + "\n")
    else:
        write_text(target, text + "\n")


def check_outputs(*outputs, inputs=()) -> None:
    """Check output paths before any work: ``(value, option, suffixes)`` triples; None and ``-`` (stdout) skip.

    A missing parent directory is an error (nothing is created); see :func:`omniloc.io.output.check_output`.
    ``inputs`` are the command's input files, ``(value, option)`` pairs: an output that is one of
    them is refused (:func:`check_not_inputs`).
    """
    from ..io.output import check_output

    seen = {}
    for value, option, suffixes in outputs:
        if value is None or (value == "-" and option == "--json"):
            continue
        path = check_output(value, option, suffixes).resolve()
        if path in seen:
            raise CLIError(f"{option}: {value} is also the file of {seen[path]}")
        seen[path] = option
    check_not_inputs([(value, option) for value, option, _ in outputs], inputs)


def check_not_inputs(outputs, inputs) -> None:
    """CLIError when an output path is the same file as an input (it would be overwritten before or while
    it is read): ``outputs`` and ``inputs`` are ``(value, option)`` pairs; None and ``-`` skip.

    Same file means the same resolved path, or for files that exist, :func:`os.path.samefile`
    (hard links, symbolic links, another spelling of the path).
    """
    import os
    from pathlib import Path

    def key(value):
        p = Path(os.fsdecode(value))
        try:
            st = p.stat()
        except (OSError, ValueError):
            return None, os.path.realpath(p)
        return (st.st_dev, st.st_ino), os.path.realpath(p)

    outs = [(value, option, *key(value)) for value, option in outputs if value is not None and value != "-"]
    if not outs:
        return
    ids, names = {}, {}
    for value, option in inputs:
        if value is None or value == "-":
            continue
        ident, real = key(value)
        if ident is not None:
            ids.setdefault(ident, (value, option))
        names.setdefault(real, (value, option))
    for value, option, ident, real in outs:
        hit = ids.get(ident) if ident is not None else None
        hit = hit or names.get(real)
        if hit is not None:
            raise CLIError(f"{option}: {value} is the same file as {hit[1]}'s input {hit[0]}; writing it would "
                           "overwrite the input: give another path")


def sequence_inputs(sequence, option: str = "--frames"):
    """The input files of an opened sequence folder, as ``(path, option)`` pairs for :func:`check_not_inputs`."""
    files = [*sequence.rgb_files, *sequence.depth_files]
    if (sequence.path / "times.csv").exists():
        files.append(sequence.path / "times.csv")
    if sequence.camera_file is not None:
        files.append(sequence.camera_file)
    return [(f, option) for f in files]


def check_grid_poses(world, step: float, headings: int, margin: float, options: str, trials: int = 1) -> int:
    """Poses of the floor grid ``pose_grid`` would build, counted without building it, within the limit.

    Raises CLIError naming ``--margin`` when the margin leaves no floor, and ``options`` beyond
    :data:`omniloc.validate.MAX_GRID_POSES`.
    """
    from ..validate import check_grid_poses as check_limit

    counts = []
    for size in (world.room.length, world.room.width):
        half = size / 2 - margin
        if half < 0:
            raise CLIError(f"--margin: {margin:g} m leaves no floor in a {world.room.length:g} x {world.room.width:g} m room")
        # as omniloc.world.coverage.pose_grid samples an axis: ends included, spacing at most the step
        counts.append(math.ceil(2 * half / step - 1e-9) + 1 if half > 0 else 1)
    try:
        return check_limit(counts[0] * counts[1] * headings * trials, options)
    except ValueError as exc:
        raise CLIError(str(exc)) from None


def parse_int(text, name: str, minimum: int | None = None, maximum: int | None = None) -> int:
    """A whole number from an option's text, within [minimum, maximum]; an InputError naming ``name`` otherwise."""
    t = str(text).strip()
    if not t.lstrip("+-").isdigit() or len(t) > 30:
        raise CLIError(f"{name}: expected a whole number, got {text!r:.60}")
    from ..validate import check_int

    return check_int(name, int(t), minimum, maximum)


def parse_seed(text, name: str = "--seed") -> int:
    """A random seed: a whole number from 0 to 2**63 - 1."""
    return parse_int(text, name, 0, 2**63 - 1)
