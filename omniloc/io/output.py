"""Output files: checked before any work, written atomically.

Every file omniloc writes goes through :func:`atomic_path`: the content is
written to a temporary file beside the target and renamed over it only when
complete, so a failed or interrupted run never leaves a half-written file.
Commands call :func:`check_output` on every output path before they start
work, so a bad path fails at once and nothing is written.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path

from ..errors import InputError, InputTypeError

__all__ = ["OutputPathError", "check_output", "check_output_dir", "atomic_path", "write_text"]


class OutputPathError(InputError):
    """An output path cannot be written: missing parent directory, a directory in its place, wrong suffix."""


def _path(path, what: str) -> Path:
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not isinstance(path, (str, os.PathLike)):
        raise InputTypeError(f"{what}: expected a file path, got {type(path).__name__} {path!r}")
    p = Path(path)
    if str(p) in ("", "."):
        raise OutputPathError(f"{what}: expected a file path, got {str(path)!r}")
    return p


def check_output(path, what: str = "output", suffixes: tuple[str, ...] | None = None) -> Path:
    """Check that ``path`` can be written as a file, without creating anything.

    Parameters
    ----------
    path : str or Path
        The file to write.
    what : str
        The option or parameter that names it (``"--json"``), for the message.
    suffixes : tuple of str, optional
        Allowed file name endings (``(".png",)``), compared case-insensitively.

    Returns
    -------
    Path

    Raises
    ------
    OutputPathError
        When the parent directory does not exist (it is not created), is not writable,
        the path is a directory, or the suffix is not one of ``suffixes``.
    """
    p = _path(path, what)
    if suffixes and not p.name.lower().endswith(tuple(s.lower() for s in suffixes)):
        raise OutputPathError(f"{what}: expected a {' or '.join(suffixes)} file name, got {str(path)!r}")
    if p.is_dir():
        raise OutputPathError(f"{what}: {p} is a directory, expected a file name")
    parent = p.parent
    if not parent.is_dir():
        raise OutputPathError(f"{what}: directory {parent} does not exist (for {p})")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what}: directory {parent} is not writable (for {p})")
    return p


def check_output_dir(path, what: str = "output directory") -> Path:
    """Check that ``path`` is an existing directory or can be created as one (its parent exists).

    Raises
    ------
    OutputPathError
        When ``path`` is a file, or neither it nor its parent is an existing writable directory.
    """
    p = _path(path, what)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{what}: {p} exists and is not a directory")
    target = p if p.is_dir() else p.parent
    if not target.is_dir():
        raise OutputPathError(f"{what}: directory {p.parent} does not exist (for {p})")
    if not os.access(target, os.W_OK | os.X_OK):
        raise OutputPathError(f"{what}: directory {target} is not writable")
    return p


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path`` (same suffix); on success rename it to ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was.

    Examples
    --------
    >>> with atomic_path("out.png") as tmp:  # doctest: +SKIP
    ...     fig.savefig(tmp, format="png")
    """
    target = _path(path, "output")
    tmp = target.with_name(f".{target.stem}.{secrets.token_hex(4)}.tmp{target.suffix}")
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
