"""The ``omniloc`` command line: ``main(argv=None) -> int``.

Each subcommand lives in its own module ``omniloc/cli/<name>_cmd.py`` with a
one-line ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``. Bad input
of any kind exits with status 2 and one line on stderr, never a traceback; a bug
exits with status 3 and one line (``omniloc --debug ...`` shows the traceback).
"""

from __future__ import annotations

import argparse
import gc
import importlib
import importlib.util
import os
import re
import sys
import traceback
import warnings

from ..errors import InputError, InputTypeError

__all__ = ["main", "console", "CLIError", "exit_status"]

# Subcommands in the order ``omniloc --help`` lists them.
_COMMANDS = ("simulate", "world", "render", "detect", "locate", "evaluate", "sweep", "layout", "survey", "print",
             "compile")


class CLIError(InputError):
    """Bad command-line input: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # A word that starts with a minus and a digit (or ".digit") is a value, not an option:
        # "--target -3,1,0" as well as "--seed -3". argparse's own pattern takes only single
        # numbers ("-3", "-0.5") so; no option of omniloc looks like a number.
        self._negative_number_matcher = re.compile(r"^-\.?\d")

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
    parser.add_argument("--debug", action="store_true",
                        help="on an internal error, print the traceback (and show warnings); anywhere on the line")
    parser.epilog = "exit status: 0 done, 1 no fix / target not reached, 2 bad input, 3 internal error (a bug)"
    sub = parser.add_subparsers(dest="command", metavar="SUBCOMMAND", parser_class=_Parser)
    for name, module in _available():
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        if only is None or name == only:
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


def main(argv=None) -> int:
    """Run the command line with ``argv`` (default: ``sys.argv[1:]``) and return the exit status.

    Exit status: 0 done; 1 "no fix" / "not reached" (the command says which); 2 bad input
    (options, files, values: one line on stderr naming the option or file and the value);
    3 an internal error, a bug (one line; ``--debug`` shows the traceback and warnings);
    130 interrupted.
    """
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(only=command if command in _COMMANDS else "")
    prefix = f"omniloc {command}" if command in _COMMANDS else "omniloc"
    quiet = {} if debug else {"PYTHONWARNINGS": "ignore"}  # for worker processes started by this run
    saved = {k: os.environ.get(k) for k in quiet}
    os.environ.update(quiet)
    try:
        with warnings.catch_warnings():
            if not debug:  # a warning is never an extra line: input problems are errors, the rest is noise
                warnings.simplefilter("ignore")
            args = parser.parse_args(argv)
            if not getattr(args, "_run", None):
                parser.print_usage(sys.stderr)
                raise CLIError(f"a subcommand is needed, one of: {', '.join(n for n, _ in _available())}")
            from .._warmup import run_command  # compiles the command's kernels ahead when they are not cached

            return int(run_command(args._run, args, command, prefix) or 0)
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted", file=sys.stderr)
        return 130
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    except BaseException as exc:
        status = exit_status(exc)
        if debug:
            traceback.print_exc(file=sys.stderr)
        print(_message(prefix, exc, status), file=sys.stderr)
        return status
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def exit_status(exc: BaseException) -> int:
    """2 for an exception that means bad input (or an unreadable / unwritable file), 3 for a bug."""
    if isinstance(exc, (InputError, InputTypeError)):
        return 2
    if isinstance(exc, OSError) and not isinstance(exc, (BlockingIOError, ChildProcessError)):
        return 2  # missing file, permission denied, disk full: the environment, not a bug
    if type(exc) is ValueError:
        # Every validation in omniloc raises InputError; a plain ValueError comes from numpy or the
        # standard library refusing a value that reached it, which is still the input's fault.
        return 2
    return 3


def _message(prefix: str, exc: BaseException, status: int) -> str:
    message = " ".join(str(exc).split())
    if len(message) > 400:
        message = message[:400] + " ..."
    if status == 2:
        return f"{prefix}: error: {message}"
    what = type(exc).__name__ + (f": {message}" if message else "")
    return f"{prefix}: internal error (a bug; run again with --debug for the traceback): {what}"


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

