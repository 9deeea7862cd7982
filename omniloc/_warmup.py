"""Compiling ahead: the kernels a command uses, in two processes at once, before its clock starts.

numba compiles a kernel for the argument types of its first call, so a kernel
is compiled ahead by calling the public function that uses it on a small input
of the same types. Each *task* here does that for one group of kernels:

=======================  ========================================================
``render``               :func:`omniloc.render.render` on this process's thread (noise none and realistic)
``render-threads``       the same, and on numba's threads when they pay (``omniloc._jit.threads_pay``)
``render-lens``          the lens renderer (a camera with distortion, or ceiling objects) on this thread
``render-lens-threads``  the lens renderer as ``omniloc render`` runs it (on numba's threads when they pay)
``render-harsh``         the depth holes and flying pixels of the harsh noise profile
``vision``               the detector's blob half: :func:`omniloc.vision.detect` without depth, balance or
                         refinement
``vision-depth``         its depth half: the white balance, :func:`omniloc.vision.refine_centres` and
                         :func:`omniloc.vision.fit_ceiling_plane` from the disks (``detect``'s array types)
``lens``                 ``detect`` through a lens: the undistorted geometry of :mod:`omniloc.vision.lens`
``localize``             :func:`omniloc.localize.estimate_pose` with ``method="best"`` (with and without a
                         prior) on exact detections, the EKF: what ``simulate`` uses
``localize-methods``     the other methods, ``"paper"`` and ``"lsq"`` (``--method``)
``associate``            the association search of :mod:`omniloc.localize.association` (a map that reuses
                         codes)
``track``                the constant-velocity filter of :mod:`omniloc.localize.track` (``locate --frames
                         --ekf``)
``control``              the wheel drive and the odometry
``world``                the coverage kernels of :mod:`omniloc.world.coverage` (``omniloc world``)
``uniqueness``           the view check of :mod:`omniloc.world.uniqueness` (``world --views``, ``layout``)
=======================  ========================================================

The vision task detects a frame drawn here with numpy (the beacons of the
default world, as the camera sees them), so it needs no renderer, and the
localize task uses detections computed from the geometry: no task needs
another's kernels, so they split freely between processes. :func:`run_tasks`
gives the longest tasks to a child process (``python -m omniloc._warmup TASK
...``) and runs the rest itself; whatever a task does not cover compiles on
first use, as always.

A command's tasks are its own (:data:`COMMAND_TASKS`) and those its inputs add
(:func:`input_tasks`: a lens, ceiling objects, a map that reuses codes, a
method other than ``"best"``, harsh noise, the view check), so that a command
compiles only what it uses. A task that compiles some of another's top-level
kernels runs in that one's process, after it (:data:`SHARES`).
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

__all__ = ["TASKS", "COMMAND_TASKS", "SHARES", "input_tasks", "command_tasks", "run_tasks", "prepare", "run_command",
           "inputs_checked", "missing_tasks", "used_kernel_modules", "estimate_s", "reused_codes_world"]

#: Seconds each task takes to compile on a quiet 2-core x86-64 machine, longest first: the
#: notice's estimate and the split between processes (``benchmarks/bench_startup.py --tasks``
#: measures them).
TASKS = {
    "vision": 11.0,
    "vision-depth": 8.5,
    "render": 8.5,
    "render-threads": 11.5,
    "render-lens": 10.5,
    "render-lens-threads": 12.5,
    "render-harsh": 1.5,
    "lens": 5.0,
    "localize": 6.5,
    "localize-methods": 4.0,
    "associate": 10.0,
    "track": 2.5,
    "control": 1.0,
    "world": 4.5,
    "uniqueness": 10.0,
}

#: The tasks of each command that compiles kernels (the others never do), whatever its inputs.
COMMAND_TASKS = {
    "simulate": ("vision", "vision-depth", "render", "localize", "control"),
    "render": ("render-threads",),  # its threads run the serial row kernel: one task compiles both
    "detect": ("vision", "vision-depth"),
    "locate": ("vision", "vision-depth", "localize"),  # and "track" with --ekf (input_tasks)
    "survey": ("vision", "vision-depth", "localize"),
    "evaluate": ("vision", "vision-depth", "render", "localize"),
    "sweep": ("vision", "vision-depth", "render", "localize"),
    "world": ("world",),
    "layout": ("world", "uniqueness"),
}

# What each command does with its inputs: renders (the lens task it renders through), detects, localizes.
_RENDERS = {"simulate": "render-lens", "evaluate": "render-lens", "sweep": "render-lens",
            "render": "render-lens-threads"}
_DETECTS = ("simulate", "detect", "locate", "survey", "evaluate", "sweep")
_LOCALIZES = ("simulate", "locate", "survey", "evaluate", "sweep")


def input_tasks(command: str, world=None, *, map_world=None, distortion=None, render_distortion=None,
                method: str = "best", noise: str = "none", views: bool = False,
                ekf: bool = False) -> tuple[str, ...]:
    """The tasks ``command``'s inputs add to its own (:data:`COMMAND_TASKS`).

    Parameters
    ----------
    command : str
        The subcommand (``"simulate"``, ``"locate"``, ...).
    world : World, optional
        The world the command renders and, unless ``map_world`` is given, localizes in.
    map_world : World, optional
        The world whose beacons are the map (``--map``); default ``world``.
    distortion : sequence of 5 float, optional
        The lens the detector undistorts (``camera.json``'s); default the world camera's.
    render_distortion : sequence of 5 float, optional
        The lens the command renders through (``--render-distortion``); default ``distortion``.
    method : str
        The localizer's method (``--method``); any but ``"best"`` and ``"pose"`` adds
        ``localize-methods``.
    noise : str
        The image noise rendered (``--noise``); ``"harsh"`` adds ``render-harsh``.
    views : bool
        ``omniloc world --views``: adds ``uniqueness``.
    ekf : bool
        ``omniloc locate --frames --ekf``: adds ``track``.

    Returns
    -------
    tuple of str
        Among ``render-lens`` / ``render-lens-threads`` (rendering through a lens or ceiling
        objects), ``render-harsh``, ``lens`` (detecting through a lens), ``associate`` (a map
        that reuses a code, or a lens rendered other than the localizer assumes it, whose
        detections miss the map so that the outlier search runs), ``localize-methods``,
        ``uniqueness`` and ``track``.
    """
    from .geometry.distortion import is_zero

    if distortion is None and world is not None:
        distortion = world.camera.distortion
    if render_distortion is None:
        render_distortion = distortion
    lens = distortion is not None and not is_zero(distortion)
    miscalibrated = render_distortion is not None and tuple(render_distortion) != tuple(distortion or (0.0,) * 5)
    out = []
    if command in _RENDERS and world is not None and (world.objects or (
            render_distortion is not None and not is_zero(render_distortion))):
        out.append(_RENDERS[command])
    if command in _RENDERS and noise == "harsh":
        out.append("render-harsh")
    if command in _DETECTS and lens:
        out.append("lens")
    the_map = map_world if map_world is not None else world
    if command in _LOCALIZES:
        codes = [] if the_map is None else [b.code for b in the_map.beacons]
        if len(codes) > len(set(codes)) or (command in _RENDERS and miscalibrated):
            out.append("associate")
        if method not in ("best", "pose"):
            out.append("localize-methods")
    if command == "world" and views:
        out.append("uniqueness")
    if command == "locate" and ekf:
        out.append("track")
    return tuple(out)


def command_tasks(command: str, **inputs) -> tuple[str, ...]:
    """Every task ``command`` uses with ``inputs`` (the keywords of :func:`input_tasks`), in order."""
    return tuple(dict.fromkeys(COMMAND_TASKS.get(command, ()) + input_tasks(command, **inputs)))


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


#: Tasks that compile some kernels of another task (its callees' top-level kernels): when both
#: are to run, they run in one process, that one first, so that nothing compiles twice.
SHARES = {"localize-methods": "localize", "render-lens-threads": "render-lens", "render-threads": "render"}


def _split(tasks, processes: int) -> list[list[str]]:
    """Longest unit first, each to the process with the least so far; a unit is a task and the
    tasks that share its kernels (:data:`SHARES`), in that order."""
    units = {}
    for task in tasks:
        units.setdefault(SHARES[task] if SHARES.get(task) in tasks else task, []).append(task)
    for head, unit in units.items():
        unit.sort(key=lambda t: t != head)
    parts = [[] for _ in range(processes)]
    load = [0.0] * processes
    for unit in sorted(units.values(), key=lambda u: -sum(TASKS[t] for t in u)):
        i = load.index(min(load))
        parts[i].extend(unit)
        load[i] += sum(TASKS[t] for t in unit)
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

#: The lens the lens tasks compile through (Brown-Conrady ``(k1, k2, p1, p2, k3)``, mild barrel).
LENS = (-0.05, 0.01, 0.0005, -0.0005, 0.0)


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


def _task_lens() -> None:
    from .vision.lens import undistort_detections

    _, depth, K = frame(False)
    dets, _, _ = detections()
    if not undistort_detections(dets, depth, K, LENS, None):  # detect's arrays: a read-only float32 depth
        raise RuntimeError("the exact detections gave none through the lens: the lens kernels were not all compiled")


def _task_render_lens(threads: bool) -> None:
    import numpy as np

    from .render.renderer import render

    world, camera, pose = _scene()
    lens = camera.with_distortion(LENS)
    for noise in ("none", "realistic"):  # parallel=None: as omniloc render decides for the default camera
        render(world, pose, noise=noise, rng=np.random.default_rng(0), camera=lens, parallel=None if threads else False)


def _task_localize() -> None:
    import numpy as np

    from .localize.ekf import make_estimator
    from .localize.estimate import estimate_pose

    dets, world, camera = detections()
    fix = estimate_pose(dets, world, camera, method="best")
    estimate_pose(dets, world, camera, method="best", prior=(fix.x, fix.y, fix.theta) if fix.ok else None)
    ekf = make_estimator("ekf")
    if fix.ok:
        ekf.update(fix)
        ekf.predict(np.zeros(3))
        ekf.update(fix)


def _task_localize_methods() -> None:
    from .localize.estimate import estimate_pose

    dets, world, camera = detections()
    for method in ("paper", "lsq"):
        estimate_pose(dets, world, camera, method=method)


def reused_codes_world():
    """The default world and its beacons mirrored across the x axis one room length further on (a
    room three times as long): every code is on two beacons that are never in view together, and
    no view of one half fits the other (a mirror image is no rigid motion of it)."""
    from dataclasses import replace

    world, _, _ = _scene()
    shift = world.room.length
    return replace(world, room=replace(world.room, length=3 * world.room.length),
                   beacons=world.beacons + tuple(replace(b, x=b.x + shift, y=-b.y) for b in world.beacons))


def _task_associate() -> None:
    from .localize.association import OK, associate, map_index

    twins = reused_codes_world()
    index, ids = map_index([b.code for b in twins.beacons], [(b.x, b.y) for b in twins.beacons])
    world, camera, pose = _scene()  # at the origin the levelled robot frame is the world frame
    seen = [b for b, *_ in _beacons_in_view(world, camera, pose)]
    src = [(b.x, b.y) for b in seen]
    codes = [ids[b.code] for b in seen]
    associate(src, codes, index, 0.05)
    if associate(src, codes, index, 0.05, prior=(0.0, 0.0, 0.0), gate=0.5).status != OK:
        raise RuntimeError("the prior did not decide between the places of the reused codes: the association "
                           "was not all compiled")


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


def _task_render_harsh() -> None:
    import numpy as np

    from .render.effects import depth_holes, flying_pixels

    depth = np.full((48, 64), 3.9, np.float32)
    depth[:, 32:] = 2.0  # an edge for the flying pixels
    rng = np.random.default_rng(0)
    flying_pixels(depth_holes(depth, 0.01, 3.0, rng), 0.01, rng)


def _task_uniqueness() -> None:
    from .world.uniqueness import view_uniqueness

    world, _, _ = _scene()
    view_uniqueness(world, step=1.0, headings=2, margin=0.3)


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
     "render-lens": lambda: _task_render_lens(False), "render-lens-threads": lambda: _task_render_lens(True),
     "vision": _task_vision, "vision-depth": _task_vision_depth, "lens": _task_lens,
     "localize": _task_localize, "localize-methods": _task_localize_methods, "associate": _task_associate,
     "render-harsh": _task_render_harsh, "uniqueness": _task_uniqueness,
     "track": _task_track, "control": _task_control, "world": _task_world}[name]()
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


def prepare(command: str, prog: str, stream=None, tasks=None) -> float:
    """The cold path of ``command``: compile its kernels ahead when the cache lacks any of them.

    ``tasks`` are the command's tasks (default :data:`COMMAND_TASKS`' for it; with its inputs,
    :func:`command_tasks`). Prints the compile notice (and a progress line on a terminal) on
    ``stream`` (default stderr) and returns the seconds spent; 0.0 when nothing was missing.
    """
    from . import _compile

    tasks = COMMAND_TASKS.get(command, ()) if tasks is None else tuple(tasks)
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


def inputs_checked(**inputs) -> None:
    """Say that the running command has checked its inputs: run its cold path now, once.

    ``inputs`` are the keywords of :func:`input_tasks` (``world``, ``map_world``,
    ``distortion``, ``render_distortion``, ``method``, ``noise``, ``views``, ``ekf``): what the
    command read, which decides the tasks beyond its own (a lens, ceiling objects, reused codes,
    another method, harsh noise, the view check, the filter). A command imports its kernel
    modules after this call: they import numba, which would hold the notice back.
    Outside :func:`run_command` (a library user calling the functions directly) it does nothing.
    """
    from . import _compile

    if not _cold_path:
        return
    command, prog, quiet = _cold_path.pop()
    tasks = command_tasks(command, **inputs)
    _compile.watch(None)  # prepare prints its own notice: one line, not one per compiling kernel
    _compile.note_ahead(prepare(command, prog, stream=io.StringIO() if quiet else None, tasks=tasks))
    if not quiet:
        _compile.watch(_compile.Notice(prog, estimate_s(tasks) or 5.0))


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
