"""Recorded RGB-D sequences: a folder of numbered frames, ``camera.json`` and optional ``times.csv``.

Folder layout (docs/conventions.md)::

    camera.json                      the camera, as for one frame
    rgb_000000.png  depth_000000.png 8-bit RGB; depth as 16-bit PNG in depth units ...
    rgb_000001.png  depth_000001.npy ... or float32 .npy in metres
    ...
    times.csv                        optional: header ``frame,t_s``, one row per frame

Frames are numbered from 000000 without gaps (six digits, more only past
999999); without ``times.csv`` they are 1/30 s apart, starting at 0 s.
:func:`open_sequence` checks the folder's structure (names, numbering,
``camera.json``, ``times.csv``) at once and raises :class:`SequenceError` for
a folder that does not follow it; the images themselves are read one frame at a
time by :meth:`Sequence.frame`, which raises :class:`FrameError` naming the
frame and file, so a reader can skip a damaged frame and go on.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, InputTypeError
from ..geometry.camera import Camera
from ..validate import parse_finite
from .files import ImageFileError, read_camera_json, read_depth, read_rgb, write_depth, write_rgb

__all__ = [
    "FRAME_PERIOD_S",
    "Sequence",
    "SequenceError",
    "FrameError",
    "open_sequence",
    "frame_names",
    "write_frame",
    "write_times",
]

FRAME_PERIOD_S = 1.0 / 30.0
"""Time between frames [s] when the folder has no ``times.csv``."""

_NAME = re.compile(r"^(rgb|depth)_(\d{6,})\.(png|npy)$")
_TIMES_HEADER = ["frame", "t_s"]


class SequenceError(ImageFileError):
    """A sequence folder does not follow the format: missing files, gaps in the numbering, a bad times.csv."""


class FrameError(ImageFileError):
    """One frame of a sequence cannot be read; the message names the frame and the file."""


def frame_names(index: int, depth_format: str = "png") -> tuple[str, str]:
    """The file names of frame ``index``: ``("rgb_000012.png", "depth_000012.png")``.

    Parameters
    ----------
    index : int
        Frame number, >= 0.
    depth_format : {"png", "npy"}
        16-bit PNG in depth units or float32 ``.npy`` in metres.
    """
    index = _frame_index(index, "index")
    if depth_format not in ("png", "npy"):
        raise InputError(f"depth_format: must be 'png' or 'npy', got {depth_format!r}")
    return f"rgb_{index:06d}.png", f"depth_{index:06d}.{depth_format}"


def _frame_index(value, name: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InputTypeError(f"{name}: expected an integer frame number, got {type(value).__name__} {value!r}")
    if value < 0:
        raise InputError(f"{name}: frame numbers start at 0, got {value}")
    return int(value)


@dataclass(frozen=True, eq=False)
class Sequence:
    """An opened sequence folder; images are read on demand by :meth:`frame`.

    Attributes
    ----------
    path : Path
        The folder.
    camera : Camera
        From ``camera.json`` (or the camera file given to :func:`open_sequence`); its
        ``depth_scale`` decodes the depth PNGs and its size is the frames'.
    T_world_camera : ndarray (4, 4) or None
        From that file when present (a rendered sequence) [m].
    times : ndarray (N,) float64
        Time of each frame [s], strictly increasing.
    rgb_files, depth_files : tuple of Path
        The files of each frame.
    camera_file : Path or None
        The camera file read (``path / "camera.json"`` unless another was given).
    """

    path: Path
    camera: Camera
    T_world_camera: np.ndarray | None
    times: np.ndarray
    rgb_files: tuple
    depth_files: tuple
    camera_file: Path | None = None

    def __len__(self) -> int:
        return len(self.rgb_files)

    def frame(self, i) -> tuple[np.ndarray, np.ndarray]:
        """Read frame ``i``: ``(rgb, depth)``, (H, W, 3) uint8 and (H, W) float32 [m].

        Raises
        ------
        FrameError
            When a file of the frame is missing, corrupt or of another size than the camera file.
        InputError, InputTypeError
            For ``i`` outside ``0 .. len - 1`` or not an integer.
        """
        i = _frame_index(i, "i")
        if i >= len(self):
            raise InputError(f"i: frame {i} is past the end of {self.path} ({len(self)} frames, 0-{len(self) - 1})")
        rgb_file, depth_file = self.rgb_files[i], self.depth_files[i]
        try:
            rgb = read_rgb(rgb_file)
            depth = read_depth(depth_file, self.camera.depth_scale)
        except ImageFileError as exc:
            raise FrameError(f"frame {i}: {exc}") from None
        want = (self.camera.height, self.camera.width)
        said = self.camera_file if self.camera_file not in (None, self.path / "camera.json") else "camera.json"
        for file, shape in ((rgb_file, rgb.shape[:2]), (depth_file, depth.shape)):
            if shape != want:
                raise FrameError(
                    f"frame {i}: {file} is {shape[1]} x {shape[0]} but {said} says "
                    f"{self.camera.width} x {self.camera.height} (width x height)"
                )
        return rgb, depth


def _scan(folder: Path) -> tuple[dict, dict]:
    """{index: path} of the rgb and of the depth files; SequenceError for a duplicate or a misnumbered name."""
    rgb, depth = {}, {}
    for p in folder.iterdir():
        m = _NAME.match(p.name)
        if m is None:
            continue
        kind, digits, ext = m.groups()
        index = int(digits)
        if digits != f"{index:06d}":
            raise SequenceError(f"{p}: frame numbers have six digits without extra leading zeros ({index:06d})")
        if kind == "rgb" and ext != "png":
            raise SequenceError(f"{p}: RGB frames are 8-bit PNG files (rgb_{index:06d}.png)")
        table = rgb if kind == "rgb" else depth
        if index in table:
            raise SequenceError(f"{folder}: frame {index} has two depth files, {table[index].name} and {p.name}")
        table[index] = p
    return rgb, depth


def _check_numbering(folder: Path, rgb: dict, depth: dict) -> int:
    if not rgb:
        raise SequenceError(f"{folder}: no frames (expected rgb_000000.png, depth_000000.png or .npy, ...)")
    n = len(rgb)
    missing = next((i for i in range(n) if i not in rgb), None)
    if missing is not None:
        raise SequenceError(
            f"{folder}: rgb_{missing:06d}.png is missing; frames are numbered from 000000 without gaps "
            f"(found {n} RGB frames up to {max(rgb):06d})"
        )
    no_depth = next((i for i in range(n) if i not in depth), None)
    if no_depth is not None:
        raise SequenceError(f"{folder}: frame {no_depth} has no depth file (depth_{no_depth:06d}.png or .npy)")
    extra = sorted(set(depth) - set(rgb))
    if extra:
        raise SequenceError(f"{folder}: {depth[extra[0]].name} has no RGB frame rgb_{extra[0]:06d}.png")
    return n


def _read_times(path: Path, n: int) -> np.ndarray:
    """Frame times [s] from ``times.csv``: one row per frame, in order, finite and strictly increasing."""
    try:
        with open(path, newline="") as f:
            rows = [r for r in csv.reader(f) if r and any(c.strip() for c in r)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise SequenceError(f"{path}: not a readable CSV file ({exc})") from None
    if not rows or [c.strip() for c in rows[0]] != _TIMES_HEADER:
        raise SequenceError(f"{path}: the first line must be the header 'frame,t_s', got {','.join(rows[0]) if rows else 'an empty file'!r}")
    body = rows[1:]
    if len(body) != n:
        raise SequenceError(f"{path}: {len(body)} rows but the folder has {n} frames (one row per frame)")
    times = np.empty(n)
    for line, (i, row) in enumerate(enumerate(body), start=2):
        if len(row) != 2:
            raise SequenceError(f"{path}, line {line}: expected 'frame,t_s', got {','.join(row)!r}")
        frame_text, t_text = (c.strip() for c in row)
        if frame_text != str(i):
            raise SequenceError(f"{path}, line {line}: frame must be {i} (rows in frame order), got {frame_text!r}")
        t = parse_finite(t_text)
        if not math.isfinite(t):
            raise SequenceError(f"{path}, line {line}: t_s must be a finite number of seconds, got {t_text[:40]!r}")
        if i > 0 and not t > times[i - 1]:
            raise SequenceError(
                f"{path}, line {line}: times must increase strictly, got {t!r} s after {times[i - 1]!r} s"
            )
        times[i] = t
    return times


def open_sequence(folder, camera_file=None) -> Sequence:
    """Open a recorded sequence folder and check its structure (the images are read later, per frame).

    Parameters
    ----------
    folder : str or Path
        The folder with ``camera.json``, ``rgb_NNNNNN.png``, ``depth_NNNNNN.png`` or ``.npy``
        and optionally ``times.csv``.
    camera_file : str or Path, optional
        A camera file to use instead of ``folder/camera.json`` (which then need not exist): its
        intrinsics, lens, mount and ``depth_scale`` (for the depth PNGs) are the sequence's.

    Returns
    -------
    Sequence

    Raises
    ------
    SequenceError
        For a missing folder, no frames, gaps in the numbering, a frame without depth, or a bad ``times.csv``.
    ImageFileError
        For a missing or invalid ``camera.json`` (or ``camera_file``).
    InputTypeError
        When ``folder`` or ``camera_file`` is not a path.
    """
    for name, value in (("folder", folder), ("camera_file", camera_file)):
        if not isinstance(value, (str, Path)) and not (name == "camera_file" and value is None):
            raise InputTypeError(f"{name}: expected a path (str or Path), got {type(value).__name__} {value!r}")
    folder = Path(folder)
    if not folder.is_dir():
        raise SequenceError(f"{folder}: no such directory (expected a sequence folder)")
    rgb, depth = _scan(folder)
    n = _check_numbering(folder, rgb, depth)
    camera_file = folder / "camera.json" if camera_file is None else Path(camera_file)
    camera, T_wc = read_camera_json(camera_file)
    times_path = folder / "times.csv"
    times = _read_times(times_path, n) if times_path.exists() else np.arange(n) * FRAME_PERIOD_S
    times.setflags(write=False)
    return Sequence(
        path=folder,
        camera=camera,
        T_world_camera=T_wc,
        times=times,
        rgb_files=tuple(rgb[i] for i in range(n)),
        depth_files=tuple(depth[i] for i in range(n)),
        camera_file=camera_file,
    )


def write_frame(folder, index, rgb, depth_m, depth_format: str = "png", depth_scale: float = 0.001) -> tuple[Path, Path]:
    """Write frame ``index`` of a sequence: ``rgb_NNNNNN.png`` and ``depth_NNNNNN.png`` or ``.npy``.

    Parameters
    ----------
    folder : str or Path
        An existing folder.
    index : int
        Frame number, >= 0.
    rgb : array_like (H, W, 3) uint8
        Colour image, RGB order.
    depth_m : array_like (H, W)
        Planar depth [m], 0 where invalid.
    depth_format : {"png", "npy"}
        16-bit PNG in units of ``depth_scale`` metres, or float32 ``.npy`` in metres.
    depth_scale : float
        Metres per PNG unit; must equal the ``depth_scale`` of the folder's ``camera.json``.

    Returns
    -------
    (Path, Path)
        The RGB and depth files written.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise SequenceError(f"{folder}: no such directory")
    rgb_name, depth_name = frame_names(index, depth_format)
    write_rgb(folder / rgb_name, rgb)
    write_depth(folder / depth_name, depth_m, depth_scale)
    return folder / rgb_name, folder / depth_name


def write_times(folder, times) -> Path:
    """Write ``times.csv`` (header ``frame,t_s``): the time of each frame [s], finite and strictly increasing.

    Returns
    -------
    Path
        The file written.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise SequenceError(f"{folder}: no such directory")
    t = np.asarray(times, dtype=float) if not isinstance(times, str) else None
    if t is None or t.ndim != 1:
        raise InputError(f"times: expected a 1-D sequence of times in seconds, got {times!r:.60}")
    if not np.all(np.isfinite(t)):
        raise InputError("times: every time must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        k = int(np.argmax(~(np.diff(t) > 0)))
        raise InputError(f"times: must increase strictly, got {t[k + 1]!r} s after {t[k]!r} s (frame {k + 1})")
    lines = ["frame,t_s"] + [f"{i},{v!r}" for i, v in enumerate(t.tolist())]
    path = folder / "times.csv"
    path.write_text("\n".join(lines) + "\n")
    return path
