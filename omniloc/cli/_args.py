"""Parsing helpers shared by the subcommands."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from . import CLIError

__all__ = ["parse_vector", "parse_pose_deg", "load_world_arg", "write_json", "add_world_argument"]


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


def write_json(data, target: str) -> None:
    """Write ``data`` as JSON to ``target`` (a path, or ``-`` for stdout)."""
    text = json.dumps(data, indent=2, allow_nan=False)
    if target == "-":
        sys.stdout.write(text + "\n")
    else:
        Path(target).write_text(text + "\n")
