"""The ``omniloc`` command line: ``main(argv=None) -> int``.

Each subcommand lives in its own module ``omniloc/cli/<name>_cmd.py`` with a
one-line ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``. Bad input
of any kind exits with status 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import importlib.util
import sys

from ..errors import InputError

__all__ = ["main", "console", "CLIError"]

# Subcommands in the order ``omniloc --help`` lists them.
_COMMANDS = ("simulate", "world", "render", "detect", "locate", "evaluate", "sweep", "layout", "compile")


class CLIError(InputError):
    """Bad command-line input: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2 (docs/conventions.md)
        raise CLIError(message)


def _available():
    for name in _COMMANDS:
        module = f"omniloc.cli.{name}_cmd"
        if importlib.util.find_spec(module) is not None:
            yield name, importlib.import_module(module)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The top-level parser with every installed subcommand.

    With ``only`` (a name, or "" for none), just that subcommand's options are added (the others keep
    their one-line help): some subcommands import heavy modules to build their
    options, and a run should pay only for its own.
    """
    parser = _Parser(prog="omniloc", description="Ceiling-beacon localization for an omni-wheel robot with an RGB-D camera.")
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", parser_class=_Parser)
    for name, module in _available():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        if only is None or name == only:
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


def main(argv=None) -> int:
    """Run the command line with ``argv`` (default: ``sys.argv[1:]``) and return the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(only=command if command in _COMMANDS else "")
    prefix = f"omniloc {command}" if command else "omniloc"
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "_run", None):
            parser.print_help()
            return 2
        from .._warmup import run_command  # compiles the command's kernels ahead when they are not cached

        return int(run_command(args._run, args, command, prefix) or 0)
    except (ValueError, OSError) as exc:  # WorldError, CLIError, bad files ...
        message = " ".join(str(exc).split())
        print(f"{prefix}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return 130


def console() -> int:
    """The ``omniloc`` executable: :func:`main`, then a quick exit.

    The process is about to end, so the interpreter's last garbage collection
    over every object numba and llvmlite made (compiled functions, LLVM
    modules) is skipped by freezing them: files are closed and exit handlers
    run as usual, and a run ends 0.15-0.2 s sooner. Only the executable does
    this; :func:`main` called from Python leaves the collector alone.
    """
    status = main()
    gc.freeze()
    return status

