"""Speed of ``omniloc simulate`` on the paper's scenario 1 (640 x 480, 30 Hz, realistic noise).

Prints
- the whole-process wall time of ``omniloc simulate --target 3,1,-11.6`` with a
  warm numba cache (median of several runs) and with an empty cache;
- the loop's real-time factor (simulated seconds per wall second), median of
  several in-process runs, and where a frame's time goes (render, detect,
  estimate, the rest of the loop), with the default one frame of latency
  (detection of a frame on a second thread beside the next render) and with
  ``--latency 0`` (one stage after the other);
- the 1 kHz wheel loop between two frames (33 steps) as one compiled call
  against a reference that steps it in Python with numpy calls, and the JIT
  compile time of that kernel.

Run: ``python benchmarks/bench_simulate.py [--runs N]``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

TARGET = "3,1,-11.6"


def process_time(env=None) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "omniloc", "simulate", "--target", TARGET],
                   check=True, stdout=subprocess.DEVNULL, env=env)
    return time.perf_counter() - t


def python_wheel_loop(state, ref, n, dt, robot, B):
    """Reference: the same PI + motor + arc model, one Python step at a time with numpy calls."""
    from omniloc.geometry.se2 import integrate_twist

    alpha = 1.0 - math.exp(-dt / robot.motor_time_constant)
    lim = robot.motor_command_limit
    pose, w, integ = state[:3].copy(), state[3:6].copy(), state[6:9].copy()
    for _ in range(n):
        e = ref - w
        u = robot.pi_kp * e + integ + robot.pi_ki * e * dt
        hold = ((u > lim) & (e > 0)) | ((u < -lim) & (e < 0))
        u = np.clip(u, -lim, lim)
        integ = np.clip(np.where(hold, integ, integ + robot.pi_ki * e * dt), -lim, lim)
        w_new = w + (u - w) * alpha
        pose = integrate_twist(pose, B @ (0.5 * (w + w_new)), dt)
        w = w_new
    return np.concatenate([pose, w, integ])


def median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def compile_time() -> str:
    """First call minus second call of the wheel kernel, in a fresh process with an empty cache."""
    code = (
        "import time, numpy as np\n"
        "from omniloc.control.motors import Drive\n"
        "d = Drive(); r = np.ones(3)\n"
        "t = time.perf_counter(); d.run(r, 33); t1 = time.perf_counter() - t\n"
        "t = time.perf_counter(); d.run(r, 33); t2 = time.perf_counter() - t\n"
        "print(t1 - t2)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env)
    return out.stdout.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="repetitions of each measurement (default 5)")
    args = parser.parse_args()

    from omniloc.control.kinematics import wheel_matrix
    from omniloc.control.motors import Drive
    from omniloc.sim.simulation import SimConfig, simulate
    from omniloc.world.model import default_world

    world = default_world()
    config = SimConfig(target=(3.0, 1.0, math.radians(-11.6)))

    # warm the cache (and the OS file cache) once
    process_time()
    warm = [process_time() for _ in range(args.runs)]
    cold = []
    for _ in range(max(1, args.runs // 2)):
        with tempfile.TemporaryDirectory() as cache:
            cold.append(process_time({**os.environ, "NUMBA_CACHE_DIR": cache}))
    print(f"whole process, `omniloc simulate --target {TARGET}`:")
    print(f"  warm numba cache  median {statistics.median(warm):.2f} s over {len(warm)} runs (target <= 2 s)")
    print(f"  empty numba cache median {statistics.median(cold):.2f} s over {len(cold)} runs")

    simulate(world, config)  # JIT warm-up in this process
    runs = [simulate(world, config) for _ in range(args.runs)]
    sequential = [simulate(world, SimConfig(target=config.target, latency_frames=0)) for _ in range(args.runs)]
    rtf = statistics.median(r.real_time_factor for r in runs)
    r = runs[0]
    print(f"closed loop, 640 x 480 at 30 Hz, realistic noise: {r.frames} frames, {r.sim_time_s:.1f} s simulated")
    print(f"  loop wall time median {statistics.median(x.wall_time_s for x in runs):.3f} s, "
          f"real-time factor median {rtf:.1f} (target >= 25)")

    # where a frame goes, as the loop measured it
    def parts(rs):
        return {k: 1e3 * statistics.median(x.timing_s[k] / x.frames for x in rs) for k in rs[0].timing_s}

    p = parts(runs)
    per_frame = 1e3 * statistics.median(x.wall_time_s / x.frames for x in runs)
    print(f"  per frame {per_frame:.3f} ms: main thread render {p['render']:.3f} + loop {p['loop']:.3f} "
          f"+ waiting {p['wait']:.3f} ms; vision thread detect {p['detect']:.3f} + estimate {p['estimate']:.3f} ms "
          "(loop: EKF, controller, 1 kHz wheels, odometry, records)")
    p = parts(sequential)
    print(f"  --latency 0 (one stage after the other): real-time factor median "
          f"{statistics.median(x.real_time_factor for x in sequential):.1f}, per frame render {p['render']:.3f} "
          f"+ detect {p['detect']:.3f} + estimate {p['estimate']:.3f} + loop {p['loop']:.3f} ms")

    # the 1 kHz wheel loop between two frames
    robot = world.robot
    B = wheel_matrix(robot)[1]
    drive = Drive(robot)
    ref = np.array([12.0, -7.0, 3.0])
    drive.run(ref, 33)
    state = drive.state.copy()
    t_kernel = median_time(lambda: drive.run(ref, 33), 2000)
    t_python = median_time(lambda: python_wheel_loop(state, ref, 33, 1e-3, robot, B), 200)
    print("wheel loop, 33 steps at 1 kHz (one camera frame):")
    print(f"  compiled Drive.run {1e6 * t_kernel:.1f} us, Python steps with numpy {1e6 * t_python:.1f} us, "
          f"ratio {t_python / t_kernel:.0f}x")
    print(f"  JIT compile time of the wheel kernel (empty cache): {float(compile_time()):.2f} s")


if __name__ == "__main__":
    main()
