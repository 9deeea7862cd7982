"""``omniloc compile``: compile every kernel the commands use, ahead (Docker images, CI), and say how long it took."""

from __future__ import annotations

import sys

from . import CLIError

HELP = "compile omniloc's numba kernels for this CPU ahead of the first run, in parallel processes"


def add_arguments(parser) -> None:
    parser.add_argument("--jobs", default="2", metavar="N", help="processes to compile in (default 2)")
    parser.add_argument("--tasks", metavar="A,B", help="only these groups of kernels (default: all; e.g. "
                        "vision,vision-depth,localize; every name is in docs/architecture.md)")
    parser.add_argument("--prune", action="store_true",
                        help="also delete cache directories left by earlier versions of the sources")


def _jobs(text: str) -> int:
    try:
        jobs = int(str(text).strip())
    except ValueError:
        jobs = 0
    if not 1 <= jobs <= 64:
        raise CLIError(f"--jobs: expected a whole number of processes from 1 to 64, got {text!r}")
    return jobs


def run(args) -> int:
    from .. import _cache, _warmup

    jobs = _jobs(args.jobs)
    tasks = list(_warmup.TASKS)
    if args.tasks is not None:
        tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
        unknown = [t for t in tasks if t not in _warmup.TASKS]
        if unknown or not tasks:
            raise CLIError(f"--tasks: expected names from {', '.join(_warmup.TASKS)}, got {args.tasks!r}")
    missing = _warmup.missing_tasks(tasks)
    if missing:
        print(f"omniloc compile: compiling {len(missing)} of {len(tasks)} kernel groups in {jobs} processes, "
              f"about {max(1, round(_warmup.estimate_s(missing)))} s (cache: {_cache.describe()})", file=sys.stderr)
    seconds = _warmup.run_tasks(tasks, jobs)
    from .. import _compile

    print(f"omniloc compile: {'compiled' if missing else 'loaded (already compiled)'} "
          f"{len(tasks)} kernel groups in {seconds:.1f} s ({_compile.seconds():.1f} s compiling in this process)")
    if args.prune:
        print(f"omniloc compile: deleted {_cache.prune()} stale cache directories")
    return 0
