"""Accuracy over a whole room: render, detect and localize at every pose of a grid.

:func:`evaluate` renders a frame at every pose of a grid over the floor
(``margin`` from the walls, ``headings`` evenly spaced, ``trials`` noise draws
each), detects the beacons, estimates the pose with the nominal camera, and
compares it with the truth. The poses are cut into chunks, each chunk is one
task (:mod:`omniloc.parallel`), and every frame's random generator is derived
from ``(seed, pose index, trial)`` with :class:`numpy.random.SeedSequence`, so
the numbers do not depend on how the work was split or where it ran.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from ..geometry.se2 import wrap_angle
from ..geometry.camera import Camera
from ..world.model import World
from ..render.noise import NOISE_LEVELS
from ..errors import InputError

__all__ = ["EvalConfig", "EvalTask", "Evaluation", "evaluate", "evaluate_poses", "make_tasks", "aggregate",
           "NOISE_LEVELS"]



@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate and how.

    Attributes
    ----------
    step : float
        Grid spacing on the floor [m].
    headings : int
        Headings per position, evenly spaced over the full turn.
    margin : float
        Distance of the grid from the walls [m].
    trials : int
        Noise draws per pose; without noise one frame per pose is rendered (see ``draws``).
    noise : {"none", "realistic", "harsh"}
        Sensor noise of the renderer.
    depth_noise_scale, colour_noise_scale : float
        Multipliers of the realistic noise profile's depth and colour noise [-].
    tilt_deg : tuple of float
        Camera mount error (roll, pitch) [degrees] that the renderer applies and
        the estimator is not told about.
    render_distortion : tuple of 5 float or None
        Lens distortion ``(k1, k2, p1, p2, k3)`` the renderer applies; the
        estimator assumes the world's ``[camera] distortion``. None (default):
        the world's, a lens known exactly.
    method : str
        Localization method (:func:`omniloc.localize.estimate.estimate_pose`).
    seed : int
        Seed of every noise draw.
    map_error_m : float
        Per-axis standard deviation of each beacon's position in the map the
        estimator uses [m], drawn once from ``seed``; the estimator's outlier
        threshold is widened to match. 0 (default): the true map.
    """

    step: float = 0.25
    headings: int = 8
    margin: float = 0.25
    trials: int = 1
    noise: str = "none"
    depth_noise_scale: float = 1.0
    colour_noise_scale: float = 1.0
    tilt_deg: tuple[float, float] = (0.0, 0.0)
    render_distortion: tuple[float, float, float, float, float] | None = None
    method: str = "best"
    seed: int = 0
    map_error_m: float = 0.0

    def __post_init__(self):
        from ..errors import InputTypeError
        from ..validate import MAX_HEADINGS, check_int, check_number

        for name in ("step", "margin", "depth_noise_scale", "colour_noise_scale"):
            object.__setattr__(self, name, check_number(name, getattr(self, name)))
        check_int("headings", self.headings, 1, MAX_HEADINGS)
        check_int("trials", self.trials, 1)
        check_int("seed", self.seed, 0)
        if isinstance(self.tilt_deg, (str, bytes)) or not hasattr(self.tilt_deg, "__len__"):
            raise InputTypeError(f"tilt_deg: expected (roll, pitch) in degrees, got {self.tilt_deg!r}")
        for name in ("noise", "method"):
            if not isinstance(getattr(self, name), str):
                raise InputTypeError(f"{name}: expected a string, got {type(getattr(self, name)).__name__} "
                                     f"{getattr(self, name)!r}")
        if not (isinstance(self.step, (int, float)) and math.isfinite(self.step) and self.step > 0):
            raise InputError(f"step: must be a finite number of metres > 0, got {self.step!r}")
        if int(self.headings) != self.headings or self.headings < 1:
            raise InputError(f"headings: must be an integer >= 1, got {self.headings!r}")
        if int(self.trials) != self.trials or self.trials < 1:
            raise InputError(f"trials: must be an integer >= 1, got {self.trials!r}")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise InputError(f"margin: must be a finite number of metres >= 0, got {self.margin!r}")
        if self.noise not in NOISE_LEVELS:
            raise InputError(f"noise: expected one of {', '.join(NOISE_LEVELS)}, got {self.noise!r}")
        for name in ("depth_noise_scale", "colour_noise_scale"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"{name}: must be a finite number >= 0, got {v!r}")
        tilt = tuple(float(t) for t in self.tilt_deg)
        if len(tilt) != 2 or not all(math.isfinite(t) and abs(t) < 45 for t in tilt):
            raise InputError(f"tilt_deg: expected (roll, pitch), each within +-45 degrees, got {self.tilt_deg!r}")
        object.__setattr__(self, "tilt_deg", tilt)
        if self.render_distortion is not None:
            from ..geometry.distortion import check_coefficients

            object.__setattr__(self, "render_distortion",
                               check_coefficients(self.render_distortion, "render_distortion"))
        from ..localize import METHODS

        if self.method not in METHODS:
            raise InputError(f"method: expected one of {', '.join(METHODS)}, got {self.method!r}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise InputError(f"seed: must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "headings", int(self.headings))
        object.__setattr__(self, "trials", int(self.trials))
        object.__setattr__(self, "seed", int(self.seed))
        if not (math.isfinite(self.map_error_m) and 0 <= self.map_error_m <= 1):
            raise InputError(f"map_error: expected a standard deviation in [0, 1] m, got {self.map_error_m!r}")

    @property
    def draws(self) -> int:
        """Frames rendered per pose: ``trials``, or 1 without noise (every draw would be the same)."""
        return 1 if self.noise == "none" else self.trials


# --------------------------------------------------------------------------- one chunk


def _noise_profile(config: EvalConfig):
    """What ``render(noise=...)`` gets: "none", or the realistic profile with scaled noise.

    ``depth_noise_scale`` multiplies the depth noise sd (``depth_sd_coeff``),
    ``colour_noise_scale`` both colour noise sds; the illumination terms stay.
    """
    if config.noise == "none":
        return "none"
    from dataclasses import replace

    from ..render.noise import REALISTIC

    if config.depth_noise_scale == 1.0 and config.colour_noise_scale == 1.0:
        return REALISTIC
    return replace(
        REALISTIC,
        name=f"realistic (depth x{config.depth_noise_scale:g}, colour x{config.colour_noise_scale:g})",
        depth_sd_coeff=REALISTIC.depth_sd_coeff * config.depth_noise_scale,
        colour_sd=REALISTIC.colour_sd * config.colour_noise_scale,
        colour_sd_rel=REALISTIC.colour_sd_rel * config.colour_noise_scale,
    )


def _frame_rng(seed: int, index: int, trial: int) -> np.random.Generator:
    """The generator of one frame: a function of (seed, pose index, trial) only."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, trial)))


def evaluate_poses(world: World, poses, start: int, config: EvalConfig, map_world: World | None = None) -> dict:
    """Render, detect and localize at ``poses``; the per-frame and per-pose numbers.

    Parameters
    ----------
    world : World
    poses : array_like (P, 3)
        True robot poses (x, y, theta) [m, m, rad].
    start : int
        Global index of ``poses[0]`` in the whole evaluation (seeds the noise).
    config : EvalConfig
    map_world : World, optional
        The map the estimator uses (default ``world``), plus ``config.map_error_m``;
        frames are always rendered from ``world``.

    Returns
    -------
    dict of ndarray
        ``ok`` (P, T) bool; ``position_error_m``, ``heading_error_rad`` (P, T),
        NaN without a fix; ``detected`` (P, T) beacons detected; ``visible`` (P,)
        beacons completely in view; ``dop`` (P,) range DOP of those (inf below 3).
    """
    from ..localize.estimate import estimate_pose
    from ..render.renderer import render
    from ..localize.trilateration import dop
    from ..vision.detect import detect
    from ..deploy.map_error import believed_map, localizer_config
    from ..world.coverage import visible_mask

    belief = believed_map(world, config.map_error_m, config.seed, map_world)
    loc_config = localizer_config(config.map_error_m)  # the estimator knows how far off its map is
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    nominal = Camera.from_params(world.camera)
    actual = nominal.with_tilt(config.tilt_deg) if any(config.tilt_deg) else nominal
    if config.render_distortion is not None:
        actual = actual.with_distortion(config.render_distortion)
    noise = _noise_profile(config)
    options = {"rings": world.ring_counts} if world.beacons else {}  # the world decides what to look for
    P, T = len(poses), config.draws
    out = {
        "ok": np.zeros((P, T), dtype=bool),
        "position_error_m": np.full((P, T), np.nan),
        "heading_error_rad": np.full((P, T), np.nan),
        "detected": np.zeros((P, T), dtype=np.int16),
    }
    for k, pose in enumerate(poses):
        for t in range(T):
            rng = _frame_rng(config.seed, start + k, t) if config.noise != "none" else None
            frame = render(world, pose, noise=noise, rng=rng, camera=actual)
            dets = detect(frame.rgb, frame.depth, nominal.K, distortion=nominal.distortion, **options)
            fix = estimate_pose(dets, belief, nominal, method=config.method, config=loc_config)
            out["detected"][k, t] = len(dets)
            if fix.ok:
                out["ok"][k, t] = True
                out["position_error_m"][k, t] = math.hypot(fix.x - pose[0], fix.y - pose[1])
                out["heading_error_rad"][k, t] = abs(wrap_angle(fix.theta - pose[2]))
    vis = visible_mask(world, poses, actual) if P else np.zeros((0, len(world.beacons)), dtype=bool)
    out["visible"] = vis.sum(axis=1).astype(np.int16)
    beacons = np.array([[b.x, b.y, world.room.height] for b in world.beacons]).reshape(-1, 3)
    d = np.full(P, np.inf)
    for k in np.flatnonzero(out["visible"] >= 3):
        centre = actual.T_world_camera(poses[k])[:3, 3]
        d[k] = dop(beacons[vis[k]], centre)
    out["dop"] = d
    return out


@dataclass(frozen=True, eq=False)
class EvalTask:
    """One chunk of poses: a picklable zero-argument callable for :func:`omniloc.parallel.run_tasks`."""

    world: World
    poses: np.ndarray
    start: int
    config: EvalConfig
    map_world: World | None = None

    def __call__(self) -> dict:
        return evaluate_poses(self.world, self.poses, self.start, self.config, self.map_world)

    @property
    def frames(self) -> int:
        return len(self.poses) * self.config.draws


def make_tasks(world: World, config: EvalConfig, workers: int = 1, chunk: int | None = None,
               map_world: World | None = None):
    """The grid and its tasks: ``(xs, ys, thetas, tasks)``.

    Parameters
    ----------
    world, config
        As for :func:`evaluate`.
    workers : int
        Workers that will share the tasks (sets the chunk size).
    chunk : int, optional
        Poses per task; default from :func:`omniloc.parallel.split`.
    map_world : World, optional
        The believed map (see :func:`evaluate_poses`).
    """
    from .parallel import split
    from ..world.coverage import pose_grid  # imports numba: here, not when a config is checked

    xs, ys, thetas, grid = pose_grid(world, config.step, config.headings, config.margin)
    flat = np.ascontiguousarray(grid.reshape(-1, 3))
    if chunk is not None:
        if int(chunk) < 1:
            raise InputError(f"chunk: must be >= 1 poses, got {chunk!r}")
        ranges = [range(a, min(a + int(chunk), len(flat))) for a in range(0, len(flat), int(chunk))]
    else:
        ranges = split(len(flat), workers, min_chunk=max(1, 16 // config.draws), max_chunk=max(1, 256 // config.draws))
    tasks = [EvalTask(world, flat[r.start : r.stop], r.start, config, map_world) for r in ranges]
    return xs, ys, thetas, tasks


# --------------------------------------------------------------------------- result


def _stats(values: np.ndarray) -> tuple[float, float, float]:
    """(RMS, 95th percentile, max) of finite values; NaN when there are none."""
    v = values[np.isfinite(values)]
    if v.size == 0:
        return math.nan, math.nan, math.nan
    return float(np.sqrt(np.mean(v**2))), float(np.percentile(v, 95)), float(v.max())


def _json(v):
    """NaN/inf -> None, numpy scalars and arrays -> Python, recursively."""
    if isinstance(v, dict):
        return {k: _json(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return [_json(x) for x in v.tolist()] if v.ndim else _json(v.item())
    if isinstance(v, (list, tuple)):
        return [_json(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Accuracy of localization over a grid of poses.

    Attributes
    ----------
    config : EvalConfig
    xs, ys, thetas : ndarray
        Grid axes [m, m, rad].
    ok : ndarray of bool (nx, ny, nh, trials)
        A fix was found.
    position_error_m, heading_error_rad : ndarray (nx, ny, nh, trials)
        Distance [m] and absolute heading difference [rad] from the truth; NaN without a fix.
    detected : ndarray of int (nx, ny, nh, trials)
        Beacons the detector returned.
    visible : ndarray of int (nx, ny, nh)
        Beacons completely in view (geometry).
    dop : ndarray (nx, ny, nh)
        Range DOP of the visible beacons (inf below three).
    fix_rate : float
        Fraction of frames with a fix.
    position_rms_m, position_p95_m, position_max_m : float
        Over the frames with a fix [m].
    heading_rms_deg, heading_p95_deg, heading_max_deg : float
        Over the frames with a fix [degrees].
    wall_time_s : float
        Time the evaluation took [s].
    workers : str
        How it ran ("serial", "4 processes", "dask tcp://...").
    """

    config: EvalConfig
    xs: np.ndarray
    ys: np.ndarray
    thetas: np.ndarray
    ok: np.ndarray
    position_error_m: np.ndarray
    heading_error_rad: np.ndarray
    detected: np.ndarray
    visible: np.ndarray
    dop: np.ndarray
    fix_rate: float
    position_rms_m: float
    position_p95_m: float
    position_max_m: float
    heading_rms_deg: float
    heading_p95_deg: float
    heading_max_deg: float
    wall_time_s: float = math.nan
    workers: str = ""

    @property
    def poses(self) -> int:
        return int(self.visible.size)

    @property
    def frames(self) -> int:
        return int(self.ok.size)

    # worst over headings (and trials) of each floor cell
    def cell_position_error_m(self) -> np.ndarray:
        """(nx, ny) largest position error [m] over headings and trials; NaN where no frame had a fix."""
        return _nanmax(self.position_error_m, axis=(2, 3))

    def cell_heading_error_deg(self) -> np.ndarray:
        """(nx, ny) largest heading error [degrees] over headings and trials; NaN without fixes."""
        return np.degrees(_nanmax(self.heading_error_rad, axis=(2, 3)))

    def cell_fix_rate(self) -> np.ndarray:
        """(nx, ny) fraction of frames with a fix."""
        return self.ok.mean(axis=(2, 3))

    def cell_visible(self) -> np.ndarray:
        """(nx, ny) fewest beacons completely in view over headings."""
        return self.visible.min(axis=2)

    def cell_dop(self) -> np.ndarray:
        """(nx, ny) largest DOP over headings (inf where fewer than three are in view at some heading)."""
        return self.dop.max(axis=2)

    def summary(self) -> dict:
        """The headline numbers (JSON-ready, None for NaN)."""
        return _json({
            "poses": self.poses,
            "frames": self.frames,
            "fix_rate": self.fix_rate,
            "position_rms_m": self.position_rms_m,
            "position_p95_m": self.position_p95_m,
            "position_max_m": self.position_max_m,
            "heading_rms_deg": self.heading_rms_deg,
            "heading_p95_deg": self.heading_p95_deg,
            "heading_max_deg": self.heading_max_deg,
        })

    def to_dict(self) -> dict:
        """Summary, settings and the grid with per-cell maps (``[ix][iy]``), JSON-ready."""
        cfg = asdict(self.config)
        cfg["step_m"], cfg["margin_m"] = cfg.pop("step"), cfg.pop("margin")
        return _json({
            **self.summary(),
            "config": cfg,
            "wall_time_s": self.wall_time_s,
            "workers": self.workers,
            "grid": {
                "x_m": self.xs,
                "y_m": self.ys,
                "headings_deg": np.degrees(self.thetas),
                "position_error_max_m": self.cell_position_error_m(),
                "heading_error_max_deg": self.cell_heading_error_deg(),
                "fix_rate": self.cell_fix_rate(),
                "visible_min": self.cell_visible(),
                "dop_max": self.cell_dop(),
            },
        })


def _nanmax(a: np.ndarray, axis) -> np.ndarray:
    has = np.isfinite(a).any(axis=axis)
    return np.where(has, np.max(np.where(np.isfinite(a), a, -np.inf), axis=axis), np.nan)


def aggregate(xs, ys, thetas, results: list[dict], config: EvalConfig, wall_time_s: float = math.nan,
              workers: str = "") -> Evaluation:
    """Join the per-chunk results of :func:`evaluate_poses` (in pose order) into an :class:`Evaluation`."""
    shape = (len(xs), len(ys), len(thetas))
    trials = config.draws

    def cat(key, per_frame):
        arrays = [r[key] for r in results]
        a = np.concatenate(arrays) if arrays else np.zeros((0, trials) if per_frame else 0)
        return a.reshape(shape + ((trials,) if per_frame else ()))

    frames = sum(r["ok"].size for r in results)
    if frames != math.prod(shape) * trials:
        raise InputError(f"results: cover {frames} frames, the grid has {math.prod(shape) * trials}")
    ok = cat("ok", True)
    pos = cat("position_error_m", True)
    head = cat("heading_error_rad", True)
    p_rms, p95, p_max = _stats(pos)
    h_rms, h95, h_max = _stats(head)
    return Evaluation(
        config=config, xs=np.asarray(xs), ys=np.asarray(ys), thetas=np.asarray(thetas),
        ok=ok, position_error_m=pos, heading_error_rad=head, detected=cat("detected", True),
        visible=cat("visible", False), dop=cat("dop", False),
        fix_rate=float(ok.mean()) if ok.size else math.nan,
        position_rms_m=p_rms, position_p95_m=p95, position_max_m=p_max,
        heading_rms_deg=math.degrees(h_rms), heading_p95_deg=math.degrees(h95), heading_max_deg=math.degrees(h_max),
        wall_time_s=wall_time_s, workers=workers,
    )


def evaluate(world: World, config: EvalConfig | None = None, workers: int | None = None, scheduler=None,
             progress=None, chunk: int | None = None, map_world: World | None = None) -> Evaluation:
    """Localization accuracy of ``world`` over a grid of poses.

    Parameters
    ----------
    world : World
        Room, beacons and camera.
    config : EvalConfig, optional
        Grid, noise, trials, method, seed; default ``EvalConfig()``.
    workers : int, optional
        Local processes; default all cores; 1 runs in this process.
    scheduler : str or distributed.Client, optional
        Dask scheduler address: run the tasks there instead.
    progress : Progress, optional
        Told about every finished frame (a tqdm bar, :func:`omniloc.sim.progress.Progress`).
    chunk : int, optional
        Poses per task (default: a few tasks per worker).
    map_world : World, optional
        The map the estimator uses, for example a surveyed one (default
        ``world``); ``config.map_error_m`` adds its error to it. Frames are
        rendered from ``world``.

    Returns
    -------
    Evaluation
        Identical numbers for the same world, config and seed however it ran.

    Examples
    --------
    >>> from omniloc.world import default_world
    >>> ev = evaluate(default_world(), EvalConfig(step=2.0, headings=1), workers=1)  # doctest: +SKIP
    >>> ev.fix_rate  # doctest: +SKIP
    1.0
    """
    from .parallel import available_cores, run_tasks

    config = config or EvalConfig()
    n_workers = available_cores() if workers is None else int(workers)
    if n_workers < 1:
        raise InputError(f"workers: must be >= 1, got {workers!r}")
    if map_world is not None or config.map_error_m > 0:  # a bad map fails here, not in a worker
        from ..deploy.map_error import believed_map

        believed_map(world, config.map_error_m, config.seed, map_world)
    xs, ys, thetas, tasks = make_tasks(world, config, 1 if scheduler is not None else n_workers, chunk, map_world)
    if scheduler is not None:
        label = f"dask {scheduler if isinstance(scheduler, str) else 'client'}"
    else:
        label = "serial" if n_workers == 1 or len(tasks) <= 1 else f"{min(n_workers, len(tasks))} processes"

    def done(i):
        if progress is not None:
            progress.update(tasks[i].frames)

    t0 = time.perf_counter()
    results = run_tasks(tasks, workers=n_workers, scheduler=scheduler, on_done=done)
    return aggregate(xs, ys, thetas, results, config, time.perf_counter() - t0, label)


