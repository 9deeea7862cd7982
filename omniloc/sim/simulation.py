"""The closed loop: true robot at 1 kHz, camera frames at 30 Hz, estimate, control.

Each camera frame, at time ``t_k``:

1. render the ceiling from the true pose (with the true, possibly tilted, camera),
2. detect the beacons and estimate the pose from them (with the nominal camera),
3. fuse the fix into the estimator (EKF by default, or the raw fix),
4. the controller turns the estimate into a body twist, wheel-limited,
5. the wheel motors and PI loops track the matching wheel speeds for the
   1 kHz steps up to the next frame, in one compiled call
   (:class:`omniloc.control.Drive`); odometry from the encoder rotations
   (with slip noise) carries the estimate forward to the next frame.

Latency (``latency_frames``). With 1 (the default) the fix of frame k steers
the robot from t_{k+1}, one camera period after the frame was taken, as on a
real robot whose camera and vision take time: the command for [t_k, t_{k+1})
comes from the fixes of frames up to k - 1, carried forward by odometry. The
estimator still fuses each fix at the time its frame was taken (the state at
t_k, before odometry moves it on), so only the control sees the delay. This
lets the next frame be rendered while frame k is detected, on a second
thread: the two stages overlap. With 0 the fix of frame k acts at t_k and the
stages run one after the other. The run ends when the controller holds still and the *true* pose has been within
tolerance of the target for ``settle_s``, at ``max_time_s``, or with a failure
when there has been no beacon fix for ``lost_limit_s``. Randomness (image
noise, slip) comes from ``numpy.random.SeedSequence(seed)``: the same seed
gives the same run.
"""

from __future__ import annotations

import csv
import math
import queue
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ..geometry.se2 import wrap_angle
from ..render.noise import NOISE_LEVELS
from ..world.model import World
from ..errors import InputError

__all__ = ["SimConfig", "Checkpoint", "SimResult", "simulate", "check_start_and_target", "result_to_dict", "write_log_csv",
           "WALL_MARGIN_M", "NOISE_LEVELS"]

#: Targets and starts must keep this far from the walls [m] (the coverage guarantee).
WALL_MARGIN_M = 0.25
#: Per-wheel odometry slip (1 sigma, fraction of the rotation) with any noise but ``none``.
SLIP_STD = 0.01


def _pose3(value, name: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected (x, y, theta) numbers, got {value!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise InputError(f"{name}: expected three finite numbers (x [m], y [m], theta [rad]), got {value!r}")
    return (v[0], v[1], wrap_angle(v[2]))


def _positive(name: str, value, upper: float | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if not (v > 0 and math.isfinite(v)) or (upper is not None and v > upper):
        allowed = f"in (0, {upper:g}]" if upper is not None else "> 0 and finite"
        raise InputError(f"{name}: must be {allowed}, got {value!r}")
    return v


@dataclass(frozen=True)
class SimConfig:
    """What to simulate. Poses are (x [m], y [m], theta [rad]).

    Attributes
    ----------
    target, start : tuple of float
        Target and start poses.
    controller : str
        ``"paper"`` (rotate, drive, rotate) or ``"holonomic"``.
    estimator : str
        ``"ekf"`` (odometry fused with fixes) or ``"raw"`` (latest fix, odometry in between).
    noise : str
        ``"none"`` or ``"realistic"`` (image and depth noise, wheel slip).
    seed : int
        Seed of all randomness.
    camera_rate : float
        Camera frames per second [Hz]; also the control rate.
    physics_rate : float
        Steps of the true robot per second [Hz].
    max_time_s : float
        Simulated time limit [s].
    position_tol_m, heading_tol_deg : float
        The true pose counts as on target within these [m, degrees].
    settle_s : float
        ... for this long [s], with the controller holding still.
    lost_limit_s : float
        Longest time without a beacon fix before the run fails [s].
    checkpoint_every_s : float
        Interval of the regular checkpoints in the table [s].
    tilt_error_deg : tuple of float
        Mount error (roll, pitch) [degrees] of the true camera; the estimator
        assumes the nominal camera.
    render_distortion : tuple of 5 float or None
        Lens distortion ``(k1, k2, p1, p2, k3)`` of the true camera, which
        renders the frames; the estimator assumes the world's ``[camera]
        distortion``. None (default): the world's, a lens known exactly.
        A lens rendered but assumed zero shows what ignoring it costs.
    slip_std : float or None
        Odometry slip (fraction, 1 sigma); None: 0.01 with realistic noise, 0 without.
    latency_frames : int
        Camera periods between taking a frame and its fix steering the robot:
        1 (default; detection overlaps the next frame's rendering) or 0.
    map_error_m : float
        Per-axis standard deviation of each beacon's position in the map the
        robot localizes against [m], drawn from ``seed``
        (:func:`omniloc.deploy.map_error.believed_map`); the localizer's outlier
        threshold is widened to match. 0 (default): the true map.
    """

    target: tuple[float, float, float]
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    controller: str = "paper"
    estimator: str = "ekf"
    noise: str = "realistic"
    seed: int = 0
    camera_rate: float = 30.0
    physics_rate: float = 1000.0
    max_time_s: float = 120.0
    position_tol_m: float = 0.003
    heading_tol_deg: float = 0.3
    settle_s: float = 0.2
    lost_limit_s: float = 1.0
    checkpoint_every_s: float = 10.0
    tilt_error_deg: tuple[float, float] = (0.0, 0.0)
    render_distortion: tuple[float, float, float, float, float] | None = None
    slip_std: float | None = None
    latency_frames: int = 1
    map_error_m: float = 0.0

    def __post_init__(self):
        from ..control.controllers import CONTROLLERS
        from ..localize import ESTIMATORS

        object.__setattr__(self, "target", _pose3(self.target, "target"))
        object.__setattr__(self, "start", _pose3(self.start, "start"))
        if self.controller not in CONTROLLERS:
            raise InputError(f"controller: {self.controller!r} is not known; choose one of {', '.join(CONTROLLERS)}")
        if self.estimator not in ESTIMATORS:
            raise InputError(f"estimator: {self.estimator!r} is not known; choose one of {', '.join(ESTIMATORS)}")
        if self.noise not in NOISE_LEVELS:
            raise InputError(f"noise: {self.noise!r} is not known; choose one of {', '.join(NOISE_LEVELS)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(f"seed: expected an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "physics_rate", _positive("physics_rate", self.physics_rate, 100_000.0))
        object.__setattr__(self, "camera_rate", _positive("camera_rate", self.camera_rate, self.physics_rate))
        object.__setattr__(self, "max_time_s", _positive("max_time", self.max_time_s, 3600.0))
        for name in ("position_tol_m", "heading_tol_deg", "settle_s", "lost_limit_s", "checkpoint_every_s"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        try:
            tilt = tuple(float(t) for t in self.tilt_error_deg)
        except (TypeError, ValueError):
            raise InputError(f"tilt_error: expected (roll, pitch) in degrees, got {self.tilt_error_deg!r}") from None
        if len(tilt) != 2 or not all(math.isfinite(t) and abs(t) < 45 for t in tilt):
            raise InputError(f"tilt_error: expected (roll, pitch), each within +-45 degrees, got {self.tilt_error_deg!r}")
        object.__setattr__(self, "tilt_error_deg", tilt)
        if self.render_distortion is not None:
            from ..geometry.distortion import check_coefficients

            object.__setattr__(self, "render_distortion",
                               check_coefficients(self.render_distortion, "render_distortion"))
        if isinstance(self.latency_frames, bool) or self.latency_frames not in (0, 1):
            raise InputError(f"latency_frames: expected 0 or 1 camera periods, got {self.latency_frames!r}")
        object.__setattr__(self, "latency_frames", int(self.latency_frames))
        if self.slip_std is not None:
            s = float(self.slip_std)
            if not (s >= 0 and math.isfinite(s)):
                raise InputError(f"slip_std: must be a finite fraction >= 0, got {self.slip_std!r}")
            object.__setattr__(self, "slip_std", s)
        m = self.map_error_m
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not (math.isfinite(m) and 0 <= m <= 1):
            raise InputError(f"map_error: expected a standard deviation in [0, 1] m, got {m!r}")
        object.__setattr__(self, "map_error_m", float(m))

    @property
    def effective_slip_std(self) -> float:
        if self.slip_std is not None:
            return self.slip_std
        return 0.0 if self.noise == "none" else SLIP_STD


@dataclass(frozen=True)
class Checkpoint:
    """One row of the run's table.

    Attributes
    ----------
    label : str
        ``A`` (start), ``B``, ``C``, ... in time order, ``target`` for the end.
    note : str
        Why the row is there: ``start``, ``end of rotate``, ``t = 10 s``, ``end``.
    t_s : float
        Simulated time [s].
    true, estimate : tuple of float
        True and estimated pose (x [m], y [m], theta [rad]); the estimate is
        NaN before the first fix.
    target : tuple of float
        The target pose.
    """

    label: str
    note: str
    t_s: float
    true: tuple[float, float, float]
    estimate: tuple[float, float, float]
    target: tuple[float, float, float]

    @property
    def distance_error_m(self) -> float:
        """Distance from the true position to the target [m]."""
        return math.hypot(self.true[0] - self.target[0], self.true[1] - self.target[1])

    @property
    def localization_error_m(self) -> float:
        """Distance between the true and the estimated position [m] (NaN without an estimate)."""
        return math.hypot(self.true[0] - self.estimate[0], self.true[1] - self.estimate[1])


@dataclass(frozen=True, eq=False)
class Trace:
    """Per-frame record of a run; arrays have one row per camera frame.

    Attributes
    ----------
    t : ndarray (F,)
        Frame times [s].
    true, estimate, fix : ndarray (F, 3)
        True pose, estimate after the frame's update, and the raw fix (NaN when
        there was none) [m, m, rad].
    wheel_speeds : ndarray (F, 3)
        True wheel speeds at the frame [rad/s].
    twist : ndarray (F, 3)
        Commanded body twist after the frame [m/s, m/s, rad/s].
    seen : ndarray of int (F,)
        Beacons detected in the frame.
    codes_used : tuple of tuple of str
        Codes the fix used, per frame.
    detections : tuple of tuple of (code, u, v, outer radius)
        Detected beacons per frame [pixels], for the animation.
    stage : tuple of str
        Controller stage after the frame.
    """

    t: np.ndarray
    true: np.ndarray
    estimate: np.ndarray
    fix: np.ndarray
    wheel_speeds: np.ndarray
    twist: np.ndarray
    seen: np.ndarray
    codes_used: tuple
    detections: tuple
    stage: tuple


@dataclass(frozen=True, eq=False)
class SimResult:
    """The outcome of :func:`simulate`.

    Attributes
    ----------
    config : SimConfig
    status : str
        ``reached``, ``max_time``, ``no_fix`` (never localized) or ``lost_fix``.
    reason : str
        One line saying how the run ended.
    checkpoints : tuple of Checkpoint
    trace : Trace
    sim_time_s, wall_time_s : float
        Simulated time and wall time of the loop [s]; the wall time leaves out
        any time spent compiling kernels (that is ``compile_time_s``).
    frames, fixes : int
        Camera frames processed, frames that gave a pose fix.
    world : World
        The world the run used (what the camera saw).
    timing_s : dict
        Wall time of the loop by part [s]: ``render``, ``detect``, ``estimate``,
        ``loop`` (everything else: estimator, controller, wheels, records) and
        ``wait`` (for the vision thread). With one frame of latency detect and
        estimate run beside render on a second thread, so render + loop + wait
        is the wall time; without, render + detect + estimate + loop is.
    """

    config: SimConfig
    status: str
    reason: str
    checkpoints: tuple
    trace: Trace
    sim_time_s: float
    wall_time_s: float
    frames: int
    fixes: int
    world: World = field(repr=False, default=None)
    timing_s: dict = field(default_factory=dict)
    #: The map the robot localized against (``world`` unless a map or a map error was given).
    map: World = field(repr=False, default=None)
    #: Seconds spent compiling numba kernels for this run (0 when they load from the cache),
    #: including the command line's compiling ahead of it; never part of ``wall_time_s``.
    compile_time_s: float = 0.0

    @property
    def reached(self) -> bool:
        return self.status == "reached"

    @property
    def final_true(self) -> tuple:
        return tuple(float(v) for v in self.trace.true[-1])

    @property
    def final_estimate(self) -> tuple:
        return tuple(float(v) for v in self.trace.estimate[-1])

    @property
    def final_distance_error_m(self) -> float:
        """Distance from the final true position to the target [m]."""
        x, y, _ = self.final_true
        return math.hypot(x - self.config.target[0], y - self.config.target[1])

    @property
    def final_heading_error_deg(self) -> float:
        """|true heading - target heading| at the end [degrees]."""
        return abs(math.degrees(wrap_angle(self.final_true[2] - self.config.target[2])))

    @property
    def localization_errors_m(self) -> np.ndarray:
        """Position error of the estimate at every frame that had one [m]."""
        d = self.trace.estimate[:, :2] - self.trace.true[:, :2]
        err = np.hypot(d[:, 0], d[:, 1])
        return err[np.isfinite(err)]

    @property
    def localization_rms_m(self) -> float:
        e = self.localization_errors_m
        return float(np.sqrt(np.mean(e * e))) if len(e) else float("nan")

    @property
    def localization_max_m(self) -> float:
        e = self.localization_errors_m
        return float(e.max()) if len(e) else float("nan")

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second of the loop."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")


def check_start_and_target(world: World, config: SimConfig) -> None:
    """Raise ``ValueError`` (``target: ...`` / ``start: ...``) when either pose is outside the room or within
    ``WALL_MARGIN_M`` [m] of a wall; :func:`simulate` checks this first."""
    _check_pose_in_room(world, config.target, "target")
    _check_pose_in_room(world, config.start, "start")


def _check_pose_in_room(world: World, pose, name: str) -> None:
    if not world.room.contains(pose[0], pose[1], WALL_MARGIN_M):
        hx, hy = world.room.length / 2 - WALL_MARGIN_M, world.room.width / 2 - WALL_MARGIN_M
        raise InputError(
            f"{name}: ({pose[0]:g}, {pose[1]:g}) m is outside the room or closer than {WALL_MARGIN_M} m to a wall "
            f"(allowed |x| <= {hx:g}, |y| <= {hy:g})"
        )


def _labels():
    """A, B, ..., Z, AA, AB, ..."""
    n = 0
    while True:
        q, label = n, ""
        while True:
            label = chr(ord("A") + q % 26) + label
            q = q // 26 - 1
            if q < 0:
                break
        yield label
        n += 1


_NAN3 = (math.nan, math.nan, math.nan)


class _Recorder:
    """The per-frame record of a run and its table of checkpoints."""

    def __init__(self, config: SimConfig):
        self._config = config
        self._rows: list[tuple] = []
        self.checkpoints: list[Checkpoint] = []
        self._labels = _labels()
        self._next_interval = config.checkpoint_every_s

    def frame(self, t, pose, est, fix, wheels, twist, detections, stage) -> None:
        """Record one camera frame: times [s], poses [m, m, rad], wheel speeds [rad/s], twist."""
        self._rows.append((
            t, pose, est, (fix.x, fix.y, fix.theta) if fix.ok else _NAN3, wheels, twist, len(detections),
            tuple(fix.codes_used) if fix.ok else (),
            tuple((d.code, float(d.u), float(d.v), float(d.radii_px[0]) if d.radii_px else 0.0) for d in detections),
            stage,
        ))

    def checkpoint(self, k: int, t: float, pose, est, stage_before: str, stage: str, localized: bool) -> None:
        """Add a table row when frame ``k`` is the start, ends a controller stage, or passes the next interval."""
        true_t = tuple(pose.tolist())
        target = self._config.target
        if k == 0:
            note = "start"
        elif stage != stage_before and localized:
            note = f"end of {stage_before}"
        elif t >= self._next_interval - 1e-9:
            note = f"t = {self._next_interval:g} s"
        else:
            note = None
        if note is not None:
            self.checkpoints.append(Checkpoint(next(self._labels), note, t, true_t, est, target))
        while self._next_interval <= t + 1e-9:
            self._next_interval += self._config.checkpoint_every_s

    def finish(self) -> tuple[tuple, Trace]:
        """The checkpoints with the final row, and the trace."""
        t, true, est = self._rows[-1][0], self._rows[-1][1], self._rows[-1][2]
        end = Checkpoint("target", "end", t, tuple(float(v) for v in true), est, self._config.target)
        columns = list(zip(*self._rows))
        trace = Trace(
            t=np.array(columns[0]),
            true=np.array(columns[1]),
            estimate=np.array(columns[2], dtype=float),
            fix=np.array(columns[3], dtype=float),
            wheel_speeds=np.array(columns[4]),
            twist=np.array(columns[5]),
            seen=np.array(columns[6], dtype=int),
            codes_used=tuple(columns[7]),
            detections=tuple(columns[8]),
            stage=tuple(columns[9]),
        )
        return tuple(self.checkpoints) + (end,), trace


class _Stage:
    """A daemon thread that runs one call at a time for its owner: :meth:`start` hands it the
    call, :meth:`result` waits for what it returned (or raises what it raised). Two queues and
    no futures: the hand-over costs the owner's per-frame Python little."""

    def __init__(self, name: str):
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        self._results: queue.SimpleQueue = queue.SimpleQueue()
        self._name = name
        self._thread = None  # started by the first call

    def _work(self) -> None:
        while True:
            call = self._calls.get()
            if call is None:
                return
            fn, args = call
            try:
                self._results.put((True, fn(*args)))
            except BaseException as exc:  # the owner raises it
                self._results.put((False, exc))

    def start(self, fn, *args) -> None:
        """Run ``fn(*args)`` on the thread; at most one call is outstanding."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._work, name=self._name, daemon=True)
            self._thread.start()
        self._calls.put((fn, args))

    def result(self):
        """What the started call returned; re-raises what it raised."""
        ok, value = self._results.get()
        if not ok:
            raise value
        return value

    def shutdown(self) -> None:
        """End the thread after the call it is running, if any."""
        if self._thread is not None:
            self._calls.put(None)
            self._thread.join()
            self._thread = None


class _Camera:
    """Rendering, detection and pose estimation of the run's frames, with the time each takes.

    With one frame of latency (``pipelined``) detection and estimation of a frame run on a
    second thread while the next frame is rendered.
    """

    def __init__(self, world: World, config: SimConfig, render_options: dict, detect_options: dict,
                 belief: World, localizer_config):
        from ..geometry.camera import Camera
        from ..localize.estimate import estimate_pose
        from ..render.renderer import render
        from ..vision.detect import detect

        self._render, self._detect, self._estimate = render, detect, estimate_pose
        self.world, self.config = world, config
        self.belief, self.localizer_config = belief, localizer_config  # the map the robot localizes against
        self.camera = Camera.from_params(world.camera)
        self._distortion = self.camera.distortion if self.camera.distorted else None  # None: a pinhole lens
        tilt = config.tilt_error_deg
        self.true_camera = self.camera.with_tilt(tilt) if any(tilt) else self.camera
        if config.render_distortion is not None:
            self.true_camera = self.true_camera.with_distortion(config.render_distortion)
        self.pipelined = config.latency_frames == 1
        self.render_options = dict(render_options)
        if self.pipelined:  # the two stages take a core each: no numba threads inside them
            self.render_options.setdefault("parallel", False)
        self.detect_options = dict(detect_options)
        if world.beacons:  # the world decides which ring counts the detector looks for
            self.detect_options.setdefault("rings", world.ring_counts)
        self.spent = {"render": 0.0, "detect": 0.0, "estimate": 0.0, "wait": 0.0}  # [s]
        self._thread = None
        if self.pipelined:
            self._thread = _Stage("omniloc-sim-vision")

    def warm_up(self, start_pose) -> None:
        """Load the compiled kernels and build the noise table before the clock starts.

        Uses a noise-free frame of its own (the same compiled code as a noisy one), so the
        run's random streams are not touched; the table is drawn on the vision thread, if
        there is one, while the kernels load.
        """
        from ..render.noise import noise_profile, normal_table

        noisy = not noise_profile(self.config.noise).is_exact
        if noisy and self.pipelined:
            self._thread.start(normal_table)
        elif noisy:
            normal_table()
        self.look(self._render(self.world, start_pose, camera=self.true_camera, **self.render_options), None)
        if noisy and self.pipelined:
            self._thread.result()

    def take(self, pose, rng):
        """Render the frame the true camera sees at the true ``pose``."""
        c0 = time.perf_counter()
        frame = self._render(self.world, pose, noise=self.config.noise, rng=rng, camera=self.true_camera,
                             **self.render_options)
        self.spent["render"] += time.perf_counter() - c0
        return frame

    def look(self, frame, prior):
        """Detections and fix of one frame, and the seconds detection and estimation took."""
        c0 = time.perf_counter()
        detections = self._detect(frame.rgb, frame.depth, self.camera.K, distortion=self._distortion,
                                  **self.detect_options)
        c1 = time.perf_counter()
        fix = self._estimate(detections, self.belief, self.camera, method="best", prior=prior,
                             config=self.localizer_config)
        return detections, fix, c1 - c0, time.perf_counter() - c1

    def look_later(self, frame, prior) -> None:
        """Start :meth:`look` on the vision thread; :meth:`collect` gives its result."""
        self._thread.start(self.look, frame, prior)

    def collect(self):
        """The result of the :meth:`look` that :meth:`look_later` started (waiting for it)."""
        c0 = time.perf_counter()
        result = self._thread.result()
        self.spent["wait"] += time.perf_counter() - c0
        return result

    def count(self, dt_detect: float, dt_estimate: float) -> None:
        self.spent["detect"] += dt_detect
        self.spent["estimate"] += dt_estimate

    def timing(self, wall: float) -> dict:
        """Wall time by part [s]; "loop" is the rest (estimator, controller, wheels, records)."""
        s = self.spent
        overlapped = 0.0 if self.pipelined else s["detect"] + s["estimate"]
        return {"render": s["render"], "detect": s["detect"], "estimate": s["estimate"],
                "loop": max(0.0, wall - s["render"] - s["wait"] - overlapped), "wait": s["wait"]}

    def close(self) -> None:
        if self._thread is not None:
            self._thread.shutdown()


class _Referee:
    """Decides when the run ends: reached (settled on target), no fix, lost fix, or out of time."""

    def __init__(self, config: SimConfig, n_frames: int):
        self._config = config
        self._last_frame = n_frames - 1
        self._head_tol = math.radians(config.heading_tol_deg)
        self.last_fix_t = None
        self._settled_since = None

    def verdict(self, k: int, t: float, pose, fix, n_detections: int, controller_done: bool):
        """``(status, reason)`` when frame ``k`` at ``t`` [s] ends the run, else None."""
        c = self._config
        if fix.ok:
            self.last_fix_t = t
        if self.last_fix_t is None and t >= c.lost_limit_s:
            return "no_fix", (f"no beacon fix in the first {t:.2f} s (beacons detected in the last frame: "
                              f"{n_detections}; fix: {fix.reason or 'none'})")
        if self.last_fix_t is not None and t - self.last_fix_t > c.lost_limit_s:
            return "lost_fix", (f"lost the beacon fix for more than {c.lost_limit_s:g} s at t = {t:.2f} s "
                                f"(last fix at {self.last_fix_t:.2f} s, true pose {pose[0]:.3f}, {pose[1]:.3f} m)")
        target = c.target
        on_target = (math.hypot(pose[0] - target[0], pose[1] - target[1]) <= c.position_tol_m
                     and abs(wrap_angle(pose[2] - target[2])) <= self._head_tol and controller_done)
        if on_target:
            self._settled_since = t if self._settled_since is None else self._settled_since
            if t - self._settled_since >= c.settle_s - 1e-9:
                return "reached", f"reached the target at t = {t:.2f} s"
        else:
            self._settled_since = None
        if k == self._last_frame:
            return "max_time", f"target not reached within max time {c.max_time_s:g} s"
        return None


def simulate(world: World, config: SimConfig, render_options: dict | None = None,
             detect_options: dict | None = None, map_world: World | None = None) -> SimResult:
    """Run the closed loop from ``config.start`` to ``config.target``.

    Parameters
    ----------
    world : World
        Room, beacons, camera and robot.
    config : SimConfig
        Target, controller, noise, rates, limits.
    render_options, detect_options : dict, optional
        Extra keyword arguments for :func:`omniloc.render.render` and
        :func:`omniloc.vision.detect`.
    map_world : World, optional
        The believed map the robot localizes against (for example a surveyed
        one); default the true ``world``. ``config.map_error_m`` adds its error
        to it. The camera always sees the true ``world``.

    Returns
    -------
    SimResult
        Whatever the outcome; failures (``no_fix``, ``lost_fix``) are in
        ``status`` and ``reason``, not raised.

    Raises
    ------
    ValueError
        When the start or target is outside the room or too close to a wall.
    """
    check_start_and_target(world, config)
    from .. import _compile
    from ..deploy.map_error import believed_map, localizer_config

    compile0 = _compile.seconds()
    belief = believed_map(world, config.map_error_m, config.seed, map_world)
    loc_config = localizer_config(config.map_error_m)  # the robot knows how far off its map is
    render_rng, slip_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(config.seed).spawn(2))
    eyes = _Camera(world, config, render_options or {}, detect_options or {}, belief, loc_config)
    loop = _Loop(world, config, eyes, render_rng, slip_rng)
    try:
        loop.warm_up()
        wall0 = time.perf_counter()
        compile_loop0 = _compile.seconds()
        loop.begin()
        for k in range(loop.n_frames):
            ending = loop.frame(k)
            if ending is not None:
                break
    finally:
        eyes.close()
    compiled_in_loop = _compile.seconds() - compile_loop0  # kernels no warm-up reached: not the loop's time
    wall = time.perf_counter() - wall0 - compiled_in_loop
    checkpoints, trace = loop.record.finish()
    status, reason = ending
    return SimResult(config, status, reason, checkpoints, trace, float(trace.t[-1]), wall,
                     len(trace.t), loop.fixes, world, eyes.timing(wall), belief,
                     _compile.seconds() - compile0 + _compile.take_ahead())


class _Loop:
    """The closed loop's moving parts (wheels, odometry, estimator, controller, records), one camera frame at a time.

    Frame ``k`` is taken at physics step ``step``; the robot then drives on to the
    next frame's step under the command computed from the estimate.
    """

    def __init__(self, world: World, config: SimConfig, eyes: _Camera, render_rng, slip_rng):
        from ..control.controllers import make_controller
        from ..control.kinematics import wheel_matrix
        from ..control.motors import Drive
        from ..control.odometry import Odometry
        from ..localize.ekf import make_estimator

        self.config, self.eyes, self._render_rng = config, eyes, render_rng
        self.per_frame = config.physics_rate / config.camera_rate  # physics steps per frame
        self.drive = Drive(world.robot, config.start, dt=1.0 / config.physics_rate,
                           max_steps=int(math.ceil(self.per_frame)) + 1)
        self.odometry = Odometry(world.robot, config.effective_slip_std, slip_rng)
        self.estimator = make_estimator(config.estimator)
        self.controller = make_controller(config.controller, config.target, world.robot)
        self.W = wheel_matrix(world.robot)[0]
        self.n_frames = int(math.floor(config.max_time_s * config.camera_rate + 1e-9)) + 1
        self.record, self.referee = _Recorder(config), _Referee(config, self.n_frames)
        self.fixes, self.step, self._frame = 0, 0, None

    def warm_up(self) -> None:
        """Load the wheel, odometry and camera kernels (before the clock starts)."""
        self.drive.run(np.zeros(3), 0)
        self.odometry.delta(np.zeros((0, 3)))
        self.eyes.warm_up(self.config.start)

    def begin(self) -> None:
        """Take the first frame ahead when detection runs one frame behind."""
        if self.eyes.pipelined:
            self._frame = self.eyes.take(self.drive.state[:3].copy(), self._render_rng)

    def _fuse(self, detections_fix) -> tuple:
        detections, fix, dt_detect, dt_estimate = detections_fix
        if fix.ok:
            self.estimator.update(fix)
        self.eyes.count(dt_detect, dt_estimate)
        return detections, fix

    def frame(self, k: int):
        """Run frame ``k``: see, steer, drive to the next frame, record; ``(status, reason)`` when the run ends."""
        eyes, est_filter, controller = self.eyes, self.estimator, self.controller
        t = self.step / self.config.physics_rate
        pose, wheels = self.drive.state[:3].copy(), self.drive.state[3:6].copy()
        prior = est_filter.pose if est_filter.initialized else None
        if not eyes.pipelined:  # the fix of this frame steers from now on
            detections, fix = self._fuse(eyes.look(eyes.take(pose, self._render_rng), prior))
        stage_before = controller.stage
        twist = controller.command(est_filter.x) if est_filter.initialized else np.zeros(3)
        if eyes.pipelined:  # look at this frame while the robot moves on and the next frame is taken
            eyes.look_later(self._frame, prior)
        next_step = int(math.floor((k + 1) * self.per_frame + 1e-9))
        increments = self.drive.run(self.W @ twist, next_step - self.step)
        if eyes.pipelined:
            if k < self.n_frames - 1:
                self._frame = eyes.take(self.drive.state[:3].copy(), self._render_rng)
            # fused at t_k, the time of its frame: the estimator has not moved on yet
            detections, fix = self._fuse(eyes.collect())
        self.fixes += bool(fix.ok)
        est = tuple(est_filter.x.tolist()) if est_filter.initialized else _NAN3
        self.record.frame(t, pose, est, fix, wheels, twist, detections, controller.stage)
        self.record.checkpoint(k, t, pose, est, stage_before, controller.stage, est_filter.initialized)
        # the robot has already been moved on speculatively: when the run ends here, that is discarded
        ending = self.referee.verdict(k, t, pose, fix, len(detections), controller.done)
        if ending is None:  # the odometry of the step the robot has made carries the estimate to the next frame
            self.step = next_step
            est_filter.predict(self.odometry.delta(increments))
        return ending


# --------------------------------------------------------------------------- output


def _pose_dict(pose) -> dict:
    x, y, th = pose
    if not all(math.isfinite(v) for v in pose):
        return {"x": None, "y": None, "theta_deg": None}
    # rounded far below any error of interest, so 30 degrees reads 30.0, not 29.999999999999996
    return {"x": round(float(x), 12), "y": round(float(y), 12), "theta_deg": round(math.degrees(th), 10)}


def _num(v: float):
    return float(v) if math.isfinite(v) else None


def result_to_dict(result: SimResult) -> dict:
    """The JSON of ``omniloc simulate --json`` (timing fields: ``wall_time_s`` and ``compile_time_s``)."""
    c = result.config
    return {
        "target": _pose_dict(c.target),
        "start": _pose_dict(c.start),
        "final": {"true": _pose_dict(result.final_true), "estimate": _pose_dict(result.final_estimate)},
        "final_distance_error_m": result.final_distance_error_m,
        "final_heading_error_deg": result.final_heading_error_deg,
        "localization_rms_m": _num(result.localization_rms_m),
        "localization_max_m": _num(result.localization_max_m),
        "checkpoints": [
            {"label": cp.label, "t_s": cp.t_s, "true": _pose_dict(cp.true), "estimate": _pose_dict(cp.estimate),
             "distance_error_m": cp.distance_error_m}
            for cp in result.checkpoints
        ],
        "sim_time_s": result.sim_time_s,
        "wall_time_s": result.wall_time_s,
        "compile_time_s": result.compile_time_s,
        "frames": result.frames,
        "fixes": result.fixes,
        "controller": c.controller,
        "noise": c.noise,
        "seed": int(c.seed),
        "latency_frames": c.latency_frames,
        "map_error_m": c.map_error_m,
        "reached": result.reached,
    }


LOG_COLUMNS = ("t_s", "true_x", "true_y", "true_theta_deg", "est_x", "est_y", "est_theta_deg",
               "beacons_seen", "codes_used", "wheel0_rad_s", "wheel1_rad_s", "wheel2_rad_s")


def write_log_csv(result: SimResult, path) -> None:
    """One row per camera frame: time, true pose, estimate, beacons seen, codes used, wheel speeds."""
    tr = result.trace
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(LOG_COLUMNS)
        for i in range(len(tr.t)):
            tp, ep, ws = tr.true[i], tr.estimate[i], tr.wheel_speeds[i]
            est = ["" if not math.isfinite(v) else f"{v:.6f}" for v in (ep[0], ep[1], math.degrees(ep[2]))]
            w.writerow([f"{tr.t[i]:.4f}", f"{tp[0]:.6f}", f"{tp[1]:.6f}", f"{math.degrees(tp[2]):.4f}", *est,
                        int(tr.seen[i]), " ".join(tr.codes_used[i]), *(f"{v:.4f}" for v in ws)])
