"""Trajectory CSV files: what ``omniloc locate --frames`` writes and ``omniloc render --path`` reads.

Header ``t_s,x_m,y_m,theta_rad,std_x_m,std_y_m,std_theta_rad,ok,codes``; one row per frame;
``ok`` is 1 for a frame with a fix, else 0 (its pose is the filter's prediction, or ``nan``);
``codes`` are the beacon codes, space-separated. A path for rendering needs only the first four
columns (``t_s,x_m,y_m,theta_rad``), finite, with strictly increasing times.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..validate import parse_finite
from .output import write_text

__all__ = ["TRAJECTORY_HEADER", "PATH_HEADER", "PathFileError", "trajectory_csv", "write_trajectory", "read_path"]

TRAJECTORY_HEADER = ("t_s", "x_m", "y_m", "theta_rad", "std_x_m", "std_y_m", "std_theta_rad", "ok", "codes")
PATH_HEADER = TRAJECTORY_HEADER[:4]
MAX_PATH_ROWS = 1_000_000


class PathFileError(InputError):
    """A path (trajectory) CSV file is missing or not in the format."""


def _num(v: float) -> str:
    return repr(float(v)) if math.isfinite(v) else "nan"


def trajectory_csv(traj) -> str:
    """The CSV text of a :class:`~omniloc.localize.track.Trajectory`."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(TRAJECTORY_HEADER)
    for i in range(len(traj)):
        w.writerow([_num(traj.t_s[i]), *(_num(v) for v in traj.pose[i]), *(_num(v) for v in traj.std[i]),
                    int(bool(traj.ok[i])), traj.codes[i]])
    return buf.getvalue()


def write_trajectory(path, traj) -> None:
    """Write a trajectory as CSV (atomically); see the module docstring for the columns."""
    write_text(path, trajectory_csv(traj))


def read_path(path) -> tuple[np.ndarray, np.ndarray]:
    """Times (N,) [s] and poses (N, 3) [m, m, rad] from the first four columns of a trajectory CSV.

    The header must start with ``t_s,x_m,y_m,theta_rad``; further columns are ignored. Every
    value must be finite and the times must increase strictly.

    Raises
    ------
    PathFileError
        For a missing file, a wrong header, fewer than four values on a row, a value that is not
        a finite number, times that do not increase, no rows, or more than ``MAX_PATH_ROWS`` rows.
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    except FileNotFoundError:
        raise PathFileError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise PathFileError(f"{path}: not a readable CSV file ({exc})") from None
    if not rows or tuple(c.strip() for c in rows[0][:4]) != PATH_HEADER:
        got = ",".join(rows[0])[:60] if rows else "an empty file"
        raise PathFileError(f"{path}: the header must start with {','.join(PATH_HEADER)}, got {got!r}")
    body = rows[1:]
    if not body:
        raise PathFileError(f"{path}: no poses after the header")
    if len(body) > MAX_PATH_ROWS:
        raise PathFileError(f"{path}: {len(body):,} rows is beyond the limit of {MAX_PATH_ROWS:,}")
    values = np.empty((len(body), 4))
    for line, row in enumerate(body, start=2):
        if len(row) < 4:
            raise PathFileError(f"{path}, line {line}: expected at least 4 values, got {','.join(row)[:60]!r}")
        for j, text in enumerate(row[:4]):
            v = parse_finite(text)
            if not math.isfinite(v):
                raise PathFileError(f"{path}, line {line}: {PATH_HEADER[j]} must be a finite number, got {text[:40]!r}")
            values[line - 2, j] = v
    t = values[:, 0]
    bad = np.flatnonzero(~(np.diff(t) > 0))
    if bad.size:
        k = int(bad[0])
        raise PathFileError(f"{path}, line {k + 3}: t_s must increase strictly, got {t[k + 1]!r} after {t[k]!r}")
    return t, values[:, 1:]
