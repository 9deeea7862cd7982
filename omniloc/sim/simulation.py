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
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ..world.model import World

__all__ = ["SimConfig", "Checkpoint", "SimResult", "simulate", "result_to_dict", "write_log_csv",
           "WALL_MARGIN_M", "NOISE_LEVELS"]

#: Targets and starts must keep this far from the walls [m] (the coverage guarantee).
WALL_MARGIN_M = 0.25
NOISE_LEVELS = ("none", "realistic")
#: Per-wheel odometry slip (1 sigma, fraction of the rotation) for each noise level.
SLIP_STD = {"none": 0.0, "realistic": 0.01}


def _wrap(a: float) -> float:
    return math.pi - (math.pi - a) % (2.0 * math.pi)


def _pose3(value, name: str) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected (x, y, theta) numbers, got {value!r}") from None
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise ValueError(f"{name}: expected three finite numbers (x [m], y [m], theta [rad]), got {value!r}")
    return (v[0], v[1], _wrap(v[2]))


def _positive(name: str, value, upper: float | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not (v > 0 and math.isfinite(v)) or (upper is not None and v > upper):
        allowed = f"in (0, {upper:g}]" if upper is not None else "> 0 and finite"
        raise ValueError(f"{name}: must be {allowed}, got {value!r}")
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
    slip_std : float or None
        Odometry slip (fraction, 1 sigma); None: 0.01 with realistic noise, 0 without.
    latency_frames : int
        Camera periods between taking a frame and its fix steering the robot:
        1 (default; detection overlaps the next frame's rendering) or 0.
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
    slip_std: float | None = None
    latency_frames: int = 1

    def __post_init__(self):
        from ..control.controllers import CONTROLLERS
        from ..localize.ekf import ESTIMATORS

        object.__setattr__(self, "target", _pose3(self.target, "target"))
        object.__setattr__(self, "start", _pose3(self.start, "start"))
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller: {self.controller!r} is not known; choose one of {', '.join(CONTROLLERS)}")
        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator: {self.estimator!r} is not known; choose one of {', '.join(ESTIMATORS)}")
        if self.noise not in NOISE_LEVELS:
            raise ValueError(f"noise: {self.noise!r} is not known; choose one of {', '.join(NOISE_LEVELS)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "physics_rate", _positive("physics_rate", self.physics_rate, 100_000.0))
        object.__setattr__(self, "camera_rate", _positive("camera_rate", self.camera_rate, self.physics_rate))
        object.__setattr__(self, "max_time_s", _positive("max_time", self.max_time_s, 3600.0))
        for name in ("position_tol_m", "heading_tol_deg", "settle_s", "lost_limit_s", "checkpoint_every_s"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        try:
            tilt = tuple(float(t) for t in self.tilt_error_deg)
        except (TypeError, ValueError):
            raise ValueError(f"tilt_error: expected (roll, pitch) in degrees, got {self.tilt_error_deg!r}") from None
        if len(tilt) != 2 or not all(math.isfinite(t) and abs(t) < 45 for t in tilt):
            raise ValueError(f"tilt_error: expected (roll, pitch), each within +-45 degrees, got {self.tilt_error_deg!r}")
        object.__setattr__(self, "tilt_error_deg", tilt)
        if isinstance(self.latency_frames, bool) or self.latency_frames not in (0, 1):
            raise ValueError(f"latency_frames: expected 0 or 1 camera periods, got {self.latency_frames!r}")
        object.__setattr__(self, "latency_frames", int(self.latency_frames))
        if self.slip_std is not None:
            s = float(self.slip_std)
            if not (s >= 0 and math.isfinite(s)):
                raise ValueError(f"slip_std: must be a finite fraction >= 0, got {self.slip_std!r}")
            object.__setattr__(self, "slip_std", s)

    @property
    def effective_slip_std(self) -> float:
        return SLIP_STD[self.noise] if self.slip_std is None else self.slip_std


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
        Simulated time and wall time of the loop [s].
    frames, fixes : int
        Camera frames processed, frames that gave a pose fix.
    world : World
        The world the run used.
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
        return abs(math.degrees(_wrap(self.final_true[2] - self.config.target[2])))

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


def _check_pose_in_room(world: World, pose, name: str) -> None:
    if not world.room.contains(pose[0], pose[1], WALL_MARGIN_M):
        hx, hy = world.room.length / 2 - WALL_MARGIN_M, world.room.width / 2 - WALL_MARGIN_M
        raise ValueError(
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


def simulate(world: World, config: SimConfig, render_options: dict | None = None,
             detect_options: dict | None = None) -> SimResult:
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
    _check_pose_in_room(world, config.target, "target")
    _check_pose_in_room(world, config.start, "start")
    from ..control.controllers import make_controller
    from ..control.kinematics import wheel_matrix
    from ..control.motors import Drive
    from ..control.odometry import Odometry
    from ..localize.ekf import make_estimator
    from ..localize.estimate import estimate_pose
    from ..geometry.camera import Camera
    from ..render.noise import noise_profile, normal_table
    from ..render.renderer import render
    from ..vision.detect import detect

    render_options = dict(render_options or {})
    detect_options = dict(detect_options or {})
    if world.beacons:  # the world decides which ring counts the detector looks for
        detect_options.setdefault("rings", world.ring_counts)

    robot = world.robot
    camera = Camera.from_params(world.camera)
    true_camera = camera.with_tilt(config.tilt_error_deg) if any(config.tilt_error_deg) else camera
    K = camera.K
    render_rng, slip_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(config.seed).spawn(2))

    per_frame = config.physics_rate / config.camera_rate
    drive = Drive(robot, config.start, dt=1.0 / config.physics_rate, max_steps=int(math.ceil(per_frame)) + 1)
    odometry = Odometry(robot, config.effective_slip_std, slip_rng)
    estimator = make_estimator(config.estimator)
    controller = make_controller(config.controller, config.target, robot)
    W = wheel_matrix(robot)[0]
    n_frames_max = int(math.floor(config.max_time_s * config.camera_rate + 1e-9)) + 1
    target = config.target
    pos_tol = config.position_tol_m
    head_tol = math.radians(config.heading_tol_deg)

    t_list, true_l, est_l, fix_l, wheel_l, twist_l, seen_l, codes_l, dets_l, stage_l = ([] for _ in range(10))
    checkpoints: list[Checkpoint] = []
    labels = _labels()
    nan3 = (math.nan, math.nan, math.nan)
    next_interval = config.checkpoint_every_s
    last_fix_t = None
    fixes = 0
    settled_since = None
    status, reason = "max_time", ""
    step = 0
    clock = time.perf_counter
    spent = [0.0, 0.0, 0.0, 0.0]  # render, detect, estimate, waiting for the vision thread [s]
    pipelined = config.latency_frames == 1
    if pipelined:  # the two stages take a core each: no numba threads inside them
        render_options.setdefault("parallel", False)

    def look(frame, prior):
        """Detections and fix of one frame, and the seconds each took."""
        c0 = clock()
        detections = detect(frame.rgb, frame.depth, K, **detect_options)
        c1 = clock()
        fix = estimate_pose(detections, world, camera, method="best", prior=prior)
        return detections, fix, c1 - c0, clock() - c1

    def take(pose):
        c0 = clock()
        frame = render(world, pose, noise=config.noise, rng=render_rng, camera=true_camera, **render_options)
        spent[0] += clock() - c0
        return frame

    vision = ThreadPoolExecutor(max_workers=1, thread_name_prefix="omniloc-vision") if pipelined else None
    # Before the clock starts: build the noise table (on the vision thread, if there is one:
    # numpy draws it without the GIL) while the compiled kernels load, on a noise-free frame of
    # its own (the same compiled code as a noisy one), so the run's random streams are not touched.
    try:
        table = None
        if not noise_profile(config.noise).is_exact:
            table = vision.submit(normal_table) if pipelined else normal_table()
        drive.run(np.zeros(3), 0)
        odometry.delta(np.zeros((0, 3)))
        look(render(world, config.start, camera=true_camera, **render_options), None)
        if pipelined and table is not None:
            table.result()
        wall0 = time.perf_counter()
        frame = take(drive.state[:3].copy()) if pipelined else None

        for k in range(n_frames_max):
            t = step / config.physics_rate
            pose = drive.state[:3].copy()
            wheels = drive.state[3:6].copy()
            prior = estimator.pose if estimator.initialized else None
            if not pipelined:  # the fix of this frame steers from now on
                detections, fix, dt_detect, dt_estimate = look(take(pose), prior)
                if fix.ok:
                    estimator.update(fix)
            stage_before = controller.stage
            twist = controller.command(estimator.x) if estimator.initialized else np.zeros(3)
            if pipelined:  # look at this frame while the robot moves on and the next frame is taken
                job = vision.submit(look, frame, prior)
            next_step = int(math.floor((k + 1) * per_frame + 1e-9))
            increments = drive.run(W @ twist, next_step - step)
            if pipelined:
                if k < n_frames_max - 1:
                    frame = take(drive.state[:3].copy())
                c0 = clock()
                detections, fix, dt_detect, dt_estimate = job.result()
                spent[3] += clock() - c0
            spent[1] += dt_detect
            spent[2] += dt_estimate
            if fix.ok:
                fixes += 1
                last_fix_t = t
                if pipelined:  # fused at t_k, the time of its frame: the estimator has not moved on yet
                    estimator.update(fix)
            est = tuple(float(v) for v in estimator.x) if estimator.initialized else nan3

            t_list.append(t)
            true_l.append(pose)
            est_l.append(est)
            fix_l.append((fix.x, fix.y, fix.theta) if fix.ok else nan3)
            wheel_l.append(wheels)
            twist_l.append(twist)
            seen_l.append(len(detections))
            codes_l.append(tuple(fix.codes_used) if fix.ok else ())
            dets_l.append(tuple((d.code, float(d.u), float(d.v), float(d.radii_px[0]) if d.radii_px else 0.0)
                               for d in detections))
            stage_l.append(controller.stage)

            true_t = tuple(float(v) for v in pose)
            if k == 0:
                checkpoints.append(Checkpoint(next(labels), "start", t, true_t, est, target))
            elif controller.stage != stage_before and estimator.initialized:
                checkpoints.append(Checkpoint(next(labels), f"end of {stage_before}", t, true_t, est, target))
            elif t >= next_interval - 1e-9:
                checkpoints.append(Checkpoint(next(labels), f"t = {next_interval:g} s", t, true_t, est, target))
            while next_interval <= t + 1e-9:
                next_interval += config.checkpoint_every_s

            # --- how the run ends (the robot has already been moved on speculatively: that is discarded)
            if last_fix_t is None and t >= config.lost_limit_s:
                status = "no_fix"
                reason = (f"no beacon fix in the first {t:.2f} s (beacons detected in the last frame: "
                          f"{len(detections)}; fix: {fix.reason or 'none'})")
                break
            if last_fix_t is not None and t - last_fix_t > config.lost_limit_s:
                status = "lost_fix"
                reason = (f"lost the beacon fix for more than {config.lost_limit_s:g} s at t = {t:.2f} s "
                          f"(last fix at {last_fix_t:.2f} s, true pose {pose[0]:.3f}, {pose[1]:.3f} m)")
                break
            on_target = (math.hypot(pose[0] - target[0], pose[1] - target[1]) <= pos_tol
                         and abs(_wrap(pose[2] - target[2])) <= head_tol and controller.done)
            if on_target:
                settled_since = t if settled_since is None else settled_since
                if t - settled_since >= config.settle_s - 1e-9:
                    status = "reached"
                    reason = f"reached the target at t = {t:.2f} s"
                    break
            else:
                settled_since = None
            if k == n_frames_max - 1:
                reason = f"target not reached within max time {config.max_time_s:g} s"
                break

            # --- the odometry of the step the robot has made carries the estimate to the next frame
            step = next_step
            estimator.predict(odometry.delta(increments))
    finally:
        if vision is not None:
            vision.shutdown()
    wall = time.perf_counter() - wall0
    final_est = est_l[-1]
    checkpoints.append(Checkpoint("target", "end", t_list[-1], tuple(float(v) for v in true_l[-1]), final_est, target))
    trace = Trace(
        t=np.array(t_list),
        true=np.array(true_l),
        estimate=np.array(est_l, dtype=float),
        fix=np.array(fix_l, dtype=float),
        wheel_speeds=np.array(wheel_l),
        twist=np.array(twist_l),
        seen=np.array(seen_l, dtype=int),
        codes_used=tuple(codes_l),
        detections=tuple(dets_l),
        stage=tuple(stage_l),
    )
    # detect and estimate overlap the next render when pipelined: "loop" is the rest of the wall
    # time (EKF, controller, wheels, records) and "wait" the time spent waiting for the vision thread
    timing = {"render": spent[0], "detect": spent[1], "estimate": spent[2],
              "loop": max(0.0, wall - spent[0] - spent[3] - (0.0 if pipelined else spent[1] + spent[2])),
              "wait": spent[3]}
    return SimResult(config, status, reason, tuple(checkpoints), trace, float(t_list[-1]), wall,
                     len(t_list), fixes, world, timing)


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
    """The JSON of ``omniloc simulate --json`` (timing fields: ``wall_time_s`` only)."""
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
        "frames": result.frames,
        "fixes": result.fixes,
        "controller": c.controller,
        "noise": c.noise,
        "seed": int(c.seed),
        "latency_frames": c.latency_frames,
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
