"""Compiling ahead: the kernels a command uses, in two processes at once, before its clock starts.

numba compiles a kernel for the argument types of its first call, so a kernel
is compiled ahead by calling the public function that uses it on a small input
of the same types. Each *task* here does that for one group of kernels:

==================  =============================================================
``render``          :func:`omniloc.render.render` on this process's thread (noise none and realistic)
``render-threads``  the same, and on numba's threads when they pay (``omniloc._jit.threads_pay``)
``vision``          the detector's blob half: :func:`omniloc.vision.detect` without depth, balance or refinement
``vision-depth``    its depth half: the white balance, :func:`omniloc.vision.refine_centres` and
                    :func:`omniloc.vision.fit_ceiling_plane` from the disks (``detect``'s array types)
``localize``        :func:`omniloc.localize.estimate_pose` on exact detections, the EKF
``track``           the constant-velocity filter of :mod:`omniloc.localize.track` (``locate --frames --ekf``)
``control``         the wheel drive and the odometry
``world``           the coverage kernels of :mod:`omniloc.world.coverage` (``omniloc world``)
==================  =============================================================

The vision task detects a frame drawn here with numpy (the beacons of the
default world, as the camera sees them), so it needs no renderer, and the
localize task uses detections computed from the geometry: no task needs
another's kernels, so they split freely between processes. :func:`run_tasks`
gives the longest tasks to a child process (``python -m omniloc._warmup TASK
...``) and runs the rest itself; whatever a task does not cover compiles on
first use, as always.

:func:`prepare` is a command's cold path: when a task the command needs has not
run to the end with the current kernel sources (:func:`missing_tasks`), it prints the compile notice at once, compiles the
command's tasks in two processes and returns the seconds it took.
"""

from __future__ import annotations

import io
import math
import os
import subprocess
import sys
import time

from . import _cache
from .errors import InputError

__all__ = ["TASKS", "COMMAND_TASKS", "run_tasks", "prepare", "run_command", "inputs_checked", "missing_tasks", "used_kernel_modules",
           "estimate_s"]

#: Seconds each task takes to compile on a quiet 2-core x86-64 machine, longest first: the
#: notice's estimate and the split between processes (``benchmarks/bench_startup.py --tasks``
#: measures them).
TASKS = {
    "vision": 11.0,
    "vision-depth": 8.5,
    "render": 8.5,
    "render-threads": 11.5,
    "localize": 7.0,
    "track": 2.5,
    "control": 1.0,
    "world": 4.5,
}

#: The tasks of each command that compiles kernels (the others never do).
COMMAND_TASKS = {
    "simulate": ("vision", "vision-depth", "render", "localize", "control"),
    "render": ("render-threads",),  # its threads run the serial row kernel: one task compiles both
    "detect": ("vision", "vision-depth"),
    "locate": ("vision", "vision-depth", "localize", "track"),
    "survey": ("vision", "vision-depth", "localize"),
    "evaluate": ("vision", "vision-depth", "render", "localize"),
    "sweep": ("vision", "vision-depth", "render", "localize"),
    "world": ("world",),
    "layout": ("world",),
}


def _marker(task: str) -> str:
    return os.path.join(_cache.cache_root(), f"task-{task}-py{sys.version_info[0]}{sys.version_info[1]}.json")


def used_kernel_modules() -> dict:
    """{module: source key} of the omniloc modules whose kernels this process has compiled or loaded."""
    from numba.core.registry import CPUDispatcher

    out = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith("omniloc.") or module is None:
            continue
        for value in list(vars(module).values()):
            if isinstance(value, CPUDispatcher) and value.overloads and value.py_func.__module__ == name:
                out[name] = _cache.source_key(name)
                break
    return out


def missing_tasks(tasks) -> list[str]:
    """The tasks among ``tasks`` not yet run to the end with the current sources.

    A task that ends writes a marker file in the cache with the source key of
    every kernel module the process used; an edit to any of them makes it missing again.
    """
    import json

    out = []
    for task in tasks:
        try:
            with open(_marker(task), encoding="utf-8") as fh:
                keys = json.load(fh)["modules"]
            fresh = bool(keys) and all(_cache.source_key(m) == k for m, k in keys.items())
        except (OSError, ValueError, KeyError, TypeError):
            fresh = False
        if not fresh:
            out.append(task)
    return out


def estimate_s(tasks) -> float:
    """The expected compile time of ``tasks`` in two processes [s]."""
    return max(sum(TASKS[t] for t in part) for part in _split(tasks, 2) if part) if tasks else 0.0


def _split(tasks, processes: int) -> list[list[str]]:
    """Longest task first, each to the process with the least so far."""
    parts = [[] for _ in range(processes)]
    load = [0.0] * processes
    for task in sorted(tasks, key=lambda t: -TASKS[t]):
        i = load.index(min(load))
        parts[i].append(task)
        load[i] += TASKS[task]
    return parts


# --------------------------------------------------------------------------- inputs


def _scene():
    from .geometry.camera import Camera
    from .world.model import default_world

    world = default_world()
    return world, Camera.from_params(world.camera), (0.0, 0.0, 0.0)


def _beacons_in_view(world, camera, pose):
    """(beacon, u, v, depth [m], camera-frame point) of every beacon whose outer disk is in the image."""
    import numpy as np

    T = camera.T_world_camera(pose)
    R, t = T[:3, :3], T[:3, 3]
    K = camera.K
    for b in world.beacons:
        pc = R.T @ (np.array([b.x, b.y, world.room.height]) - t)
        if pc[2] <= 0:
            continue
        u, v = (K @ pc)[:2] / pc[2]
        r = b.outer_radius * K[0, 0] / pc[2] + 2
        if r <= u <= camera.width - 1 - r and r <= v <= camera.height - 1 - r:
            yield b, u, v, pc[2], pc


def frame(writable_depth: bool):
    """An RGB-D frame of the default world at the origin, drawn with numpy (flat ceiling, no walls).

    Returns (rgb (H, W, 3) uint8, depth (H, W) float32 [m], K); the rgb image is read-only
    (as rendered frames and PNG files give it), the depth image too unless ``writable_depth``
    (``detect`` passes the kernels read-only arrays either way).
    """
    import numpy as np

    from .render.renderer import CEILING_RGB, DISK_RGB

    world, camera, pose = _scene()
    h, w = camera.height, camera.width
    K = camera.K
    rgb = np.empty((h, w, 3), np.uint8)
    rgb[:] = CEILING_RGB
    rows, cols = np.mgrid[0:h, 0:w]
    z = None
    for b, u, v, z, _ in _beacons_in_view(world, camera, pose):
        r2 = (cols - u) ** 2 + (rows - v) ** 2
        for radius, digit in zip(b.radii, b.colours):  # largest first
            rgb[r2 <= (radius * K[0, 0] / z) ** 2] = DISK_RGB[digit]
    ceiling = world.room.height - float(camera.T_robot_camera[2, 3]) if z is None else z
    depth = np.full((h, w), ceiling, np.float32)
    rgb.setflags(write=False)
    depth.setflags(write=writable_depth)
    return rgb, depth, K


def detections():
    """Exact detections of the default world's beacons at the origin, and the world and camera."""
    import numpy as np

    from .vision.detection import Detection

    world, camera, pose = _scene()
    T = camera.T_world_camera(pose)
    up = tuple(float(c) for c in T[:3, :3].T @ np.array([0.0, 0.0, 1.0]))
    out = []
    for b, u, v, z, pc in _beacons_in_view(world, camera, pose):
        rng = float(np.linalg.norm(pc))
        out.append(Detection(code=b.code, u=float(u), v=float(v),
                             radii_px=tuple(r * camera.K[0, 0] / z for r in b.radii),
                             bearing=tuple(float(c) for c in pc / rng), point_camera=tuple(float(c) for c in pc),
                             range_m=rng, normal_camera=up, n_pixels=1000))
    return out, world, camera


# --------------------------------------------------------------------------- tasks


def _task_render(threads: bool) -> None:
    import numpy as np

    from ._jit import threads_pay
    from .render.renderer import render

    world, camera, pose = _scene()
    for parallel in (False, True) if threads and threads_pay(None) else (False,):
        for noise in ("none", "realistic"):
            render(world, pose, noise=noise, rng=np.random.default_rng(0), parallel=parallel)


def _task_vision() -> None:
    from .vision.detect import detect

    rgb, _, K = frame(False)
    if not detect(rgb, None, K, white_balance=None, refine_centre=False):
        raise RuntimeError("the drawn frame gave no detection: the blob pass was not all compiled")


def _task_vision_depth() -> None:
    from .vision.detect import DetectOptions
    from .vision.measure import fit_ceiling_plane, refine_centres

    rgb, depth, K = frame(False)
    world, camera, pose = _scene()
    views = [(u, v, b.radii[0] * K[0, 0] / z, b.radii[1] * K[0, 0] / z)
             for b, u, v, z, _ in _beacons_in_view(world, camera, pose)]
    DetectOptions().colour_rule(rgb)
    refine_centres(rgb, [(u, v) for u, v, _, _ in views], [(r0, r1) for _, _, r0, r1 in views])
    if fit_ceiling_plane(depth, K, seeds=[(u, v, r0) for u, v, r0, _ in views]) is None:
        raise RuntimeError("the drawn frame's depth gave no ceiling plane: the plane fit was not all compiled")


def _task_localize() -> None:
    import numpy as np

    from .localize.ekf import make_estimator
    from .localize.estimate import estimate_pose

    dets, world, camera = detections()
    fix = estimate_pose(dets, world, camera, method="best")
    estimate_pose(dets, world, camera, method="best", prior=(fix.x, fix.y, fix.theta) if fix.ok else None)
    for method in ("paper", "lsq", "pose"):
        estimate_pose(dets, world, camera, method=method)
    ekf = make_estimator("ekf")
    if fix.ok:
        ekf.update(fix)
        ekf.predict(np.zeros(3))
        ekf.update(fix)


class _Fix:
    """A pose fix as the filters read it (``x``, ``y``, ``theta`` [m, m, rad], ``covariance`` (3, 3))."""

    def __init__(self, x, y, theta):
        import numpy as np

        self.x, self.y, self.theta = x, y, theta
        self.covariance = np.diag([1e-6, 1e-6, 1e-6])


def _task_track() -> None:
    from .localize.track import ConstantVelocityFilter

    f = ConstantVelocityFilter()
    for i in range(3):  # the first fix starts the filter; the next ones predict and fuse
        if not f.update(i / 30, _Fix(0.01 * i, 0.0, 0.0)):
            raise RuntimeError("the constant-velocity filter refused a consistent fix")


def _task_control() -> None:
    import numpy as np

    from .control.motors import Drive
    from .control.odometry import Odometry

    world, _, pose = _scene()
    drive = Drive(world.robot, pose, dt=1e-3, max_steps=40)
    odometry = Odometry(world.robot, 0.0, np.random.default_rng(0))
    increments = drive.run(np.zeros(3), 0)
    odometry.delta(increments)
    odometry.delta(drive.run(np.ones(3), 34))


def _task_world() -> None:
    from .world.coverage import coverage

    world, _, _ = _scene()
    coverage(world, step=1.0, headings=2, margin=0.3)


def run_task(name: str) -> None:
    """Compile the kernels of task ``name`` (see the module's table) in this process."""
    if name not in TASKS:
        raise InputError(f"task: expected one of {', '.join(TASKS)}, got {name!r}")
    t0 = time.perf_counter()
    {"render": lambda: _task_render(False), "render-threads": lambda: _task_render(True),
     "vision": _task_vision, "vision-depth": _task_vision_depth,
     "localize": _task_localize, "track": _task_track, "control": _task_control, "world": _task_world}[name]()
    import json

    path = _marker(name)
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w", encoding="utf-8") as fh:
            json.dump({"seconds": round(time.perf_counter() - t0, 1), "modules": used_kernel_modules()}, fh, indent=1)
    except OSError:  # a read-only cache: the task simply runs again next time
        pass


def _child_env() -> dict:
    env = dict(os.environ)
    parent = os.path.dirname(_cache.PACKAGE_DIR)
    env["PYTHONPATH"] = parent + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def run_tasks(tasks, processes: int = 2) -> float:
    """Compile ``tasks``, split over this process and ``processes - 1`` children; returns seconds.

    A child that fails leaves its tasks to this process (they then compile here).
    """
    tasks = list(dict.fromkeys(tasks))
    for t in tasks:
        if t not in TASKS:
            raise InputError(f"task: expected one of {', '.join(TASKS)}, got {t!r}")
    t0 = time.perf_counter()
    parts = [p for p in _split(tasks, max(1, int(processes))) if p]
    if not parts:
        return 0.0
    mine, others = parts[-1], parts[:-1]  # the shortest share here: the children start the long ones first
    children = [(subprocess.Popen([sys.executable, "-m", "omniloc._warmup", *part], env=_child_env(),
                                  stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE), part)
                for part in others]
    try:
        for t in mine:
            run_task(t)
    finally:
        failed = []
        for child, part in children:
            _, err = child.communicate()
            if child.returncode != 0:
                failed.extend(part)
    for t in failed:
        run_task(t)
    return time.perf_counter() - t0


def prepare(command: str, prog: str, stream=None) -> float:
    """The cold path of ``command``: compile its kernels ahead when the cache lacks any of them.

    Prints the compile notice (and a progress line on a terminal) on ``stream``
    (default stderr) and returns the seconds spent; 0.0 when nothing was missing.
    """
    from . import _compile

    tasks = COMMAND_TASKS.get(command, ())
    if not tasks or os.environ.get("OMNILOC_NO_PRECOMPILE"):
        return 0.0
    todo = missing_tasks(tasks)
    if not todo:
        return 0.0
    notice = _compile.Notice(prog, estimate_s(todo), stream=stream)
    notice.start()
    try:
        seconds = run_tasks(todo)
    finally:
        notice.stop()
    if notice.progress:
        print(f"{prog}: compiled in {math.ceil(seconds)} s", file=notice.stream)
    return seconds


# The cold path of the command being run, until the command says its inputs are checked.
_cold_path: list = []


def run_command(run, args, command: str, prog: str):
    """Run a subcommand's ``run(args)`` with its cold path armed and the compile notice watching.

    The cold path (:func:`prepare`: compiling the command's kernels ahead, in two processes)
    runs when the command calls :func:`inputs_checked`, after it has read and checked its
    input and output paths, so bad input is reported at once, never after a compile. Any
    kernel that still compiles during the run shows the notice as its compile starts.
    ``OMNILOC_QUIET_COMPILE=1`` in the environment keeps both quiet (the test suite sets it,
    so that a command's stderr holds only what the command says)."""
    from . import _compile

    if command == "compile":  # it says what it compiles itself
        return run(args)
    quiet = os.environ.get("OMNILOC_QUIET_COMPILE", "") not in ("", "0")
    _cold_path[:] = [(command, prog, quiet)]
    if not quiet:
        _compile.watch(_compile.Notice(prog, estimate_s(COMMAND_TASKS.get(command, ())) or 5.0))
    try:
        return run(args)
    finally:
        _cold_path.clear()
        _compile.watch(None)


def inputs_checked() -> None:
    """Say that the running command has checked its inputs: run its cold path now, once.

    Outside :func:`run_command` (a library user calling the functions directly) it does nothing.
    """
    from . import _compile

    if not _cold_path:
        return
    command, prog, quiet = _cold_path.pop()
    _compile.watch(None)  # prepare prints its own notice: one line, not one per compiling kernel
    _compile.note_ahead(prepare(command, prog, stream=io.StringIO() if quiet else None))
    if not quiet:
        _compile.watch(_compile.Notice(prog, estimate_s(COMMAND_TASKS.get(command, ())) or 5.0))


def _main(argv) -> int:
    try:
        for name in argv:
            run_task(name)
    except Exception as exc:  # the parent compiles what this child could not
        print(f"omniloc._warmup: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
