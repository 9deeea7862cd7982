"""Closed-loop simulation: estimators, the paper's scenarios, random runs, the command line."""

import csv
import dataclasses
import json
import math

import numpy as np
import pytest

from omniloc.cli import main
from omniloc.localize.ekf import EKFParams, PoseEKF, RawEstimator, make_estimator
from omniloc.geometry.se2 import compose
from omniloc.sim.simulation import SimConfig, result_to_dict, simulate
from omniloc.world.model import CameraParams, Beacon, default_world, world_to_toml
from plot_checks import assert_real_plot

WORLD = default_world()
SMALL = dataclasses.replace(WORLD, camera=CameraParams(width=320, height=240))  # same view, 4x fewer pixels
SCENARIO_1 = (3.0, 1.0, math.radians(-11.6))
SCENARIO_2 = (2.0, 1.0, math.radians(176.0))


@dataclasses.dataclass
class Fix:
    x: float
    y: float
    theta: float
    covariance: np.ndarray


# ----------------------------------------------------------------------------- estimators


def test_ekf_averages_noisy_fixes_of_a_still_robot():
    rng = np.random.default_rng(0)
    truth = np.array([1.0, -0.5, 0.3])
    cov = np.diag([1e-6, 1e-6, 1e-6])
    ekf, raw = PoseEKF(), RawEstimator()
    e_ekf, e_raw = [], []
    for _ in range(300):
        z = truth + rng.normal(0, 1e-3, 3)
        fix = Fix(*z, cov)
        for est in (ekf, raw):
            est.predict((0.0, 0.0, 0.0))
            est.update(fix)
        e_ekf.append(np.hypot(*(ekf.pose[:2] - truth[:2])))
        e_raw.append(np.hypot(*(raw.pose[:2] - truth[:2])))
    assert np.mean(e_ekf[100:]) < 0.3 * np.mean(e_raw[100:])


def test_ekf_predict_composes_odometry():
    ekf = PoseEKF()
    ekf.update(Fix(0.5, 0.5, math.pi / 2, np.eye(3) * 1e-6))
    P0 = ekf.P.copy()
    ekf.predict((0.1, 0.02, 0.05))
    np.testing.assert_allclose(ekf.pose, compose([0.5, 0.5, math.pi / 2], [0.1, 0.02, 0.05]), atol=1e-12)
    assert np.all(np.diag(ekf.P) > np.diag(P0))


def naive_ekf_step(x, P, delta, st, sr, z, R):
    """Textbook EKF predict + update with numpy, for comparison."""
    c, s = math.cos(x[2]), math.sin(x[2])
    dx, dy, dth = delta
    x = np.array([x[0] + c * dx - s * dy, x[1] + s * dx + c * dy, x[2] + dth])
    F = np.array([[1, 0, -s * dx - c * dy], [0, 1, c * dx - s * dy], [0, 0, 1.0]])
    P = F @ P @ F.T + np.diag([st * st, st * st, sr * sr])
    K = P @ np.linalg.inv(P + R)
    y = z - x
    y[2] = math.remainder(y[2], 2 * math.pi)
    return x + K @ y, (np.eye(3) - K) @ P


def test_ekf_matches_textbook_equations():
    rng = np.random.default_rng(1)
    params = EKFParams()
    for _ in range(20):
        x0, delta = rng.normal(0, 1, 3), rng.normal(0, 0.02, 3)
        A = rng.normal(0, 1e-3, (3, 3))
        P0, R = A @ A.T + 1e-6 * np.eye(3), np.diag(rng.uniform(1e-7, 1e-6, 3))
        z = compose(x0, delta) + rng.normal(0, 1e-3, 3)
        ekf = PoseEKF(EKFParams(gate=1e9))
        ekf.reset(x0, P0)
        ekf.predict(delta)
        assert ekf.update(Fix(*z, R))
        dist = math.hypot(delta[0], delta[1])
        st = params.trans_frac * dist + params.floor_m
        sr = params.rot_frac * abs(delta[2]) + params.rot_per_m * dist + params.floor_rad
        x, P = naive_ekf_step(np.array(x0), P0, delta, st, sr, z, R)
        x[2] = math.remainder(x[2], 2 * math.pi)
        np.testing.assert_allclose(ekf.pose, x, atol=1e-12)
        np.testing.assert_allclose(ekf.P, P, rtol=1e-6, atol=1e-15)


def test_filter_params_take_numpy_scalars_and_check_types():
    """numpy scalars count as the numbers they hold (omniloc.validate); a str is an InputTypeError, not a raw TypeError."""
    from omniloc.errors import InputError, InputTypeError
    from omniloc.localize.track import CVParams

    p = EKFParams(gate=np.float32(9.0), max_rejects=np.int64(4), floor_m=np.int32(0))
    assert (p.gate, p.max_rejects, p.floor_m) == (9.0, 4, 0.0) and type(p.max_rejects) is int
    cv = CVParams(accel_m_s2=np.float32(0.5), angular_accel_rad_s2=np.int64(1))
    assert (cv.accel_m_s2, cv.angular_accel_rad_s2) == (0.5, 1.0)
    with pytest.raises(InputTypeError, match="EKFParams.gate: expected a number, got str"):
        EKFParams(gate="9")
    with pytest.raises(InputError, match="EKFParams.max_rejects: must be >= 1"):
        EKFParams(max_rejects=np.int64(0))
    with pytest.raises(InputTypeError, match="EKFParams.max_rejects: expected an integer"):
        EKFParams(max_rejects=2.0)
    with pytest.raises(InputError, match="CVParams.accel_m_s2: must be > 0"):
        CVParams(accel_m_s2=np.int64(0))
    with pytest.raises(InputTypeError, match="CVParams.angular_accel_rad_s2: expected a number"):
        CVParams(angular_accel_rad_s2=True)


def test_ekf_gates_outliers_then_restarts():
    ekf = PoseEKF(EKFParams(max_rejects=3))
    cov = np.eye(3) * 1e-6
    assert ekf.update(Fix(0.0, 0.0, 0.0, cov))
    assert not ekf.update(Fix(0.5, 0.0, 0.0, cov))  # 50 cm jump at 1 mm sigma: rejected
    np.testing.assert_allclose(ekf.pose, 0.0, atol=1e-12)
    assert not ekf.update(Fix(0.5, 0.0, 0.0, cov))
    assert ekf.update(Fix(0.5, 0.0, 0.0, cov))  # third in a row: the world really moved
    np.testing.assert_allclose(ekf.pose, [0.5, 0.0, 0.0])


@pytest.mark.parametrize("n", [3, 6])
def test_pose_update_is_the_textbook_update_for_any_state_size(n):
    """The one gated update of both filters: H = [I 0], Joseph form, against plain numpy."""
    from omniloc.localize.kalman import pose_update

    rng = np.random.default_rng(n)
    H = np.hstack([np.eye(3), np.zeros((3, n - 3))])
    for _ in range(10):
        A = rng.normal(0, 1e-2, (n, n))
        P0 = A @ A.T + 1e-4 * np.eye(n)
        x0 = rng.normal(0, 1, n)
        x0[2] = math.pi - 0.01
        R = np.diag(rng.uniform(1e-5, 1e-4, 3))
        z = x0[:3] + rng.normal(0, 1e-2, 3)
        z[2] = -math.pi + 0.01  # 0.02 rad from x0 across the wrap
        x, P = x0.copy(), P0.copy()
        assert pose_update(x, P, z, R, 1e9)
        y = z - x0[:3]
        y[2] = math.remainder(y[2], 2 * math.pi)
        K = P0 @ H.T @ np.linalg.inv(H @ P0 @ H.T + R)
        want = x0 + K @ y
        want[2] = math.remainder(want[2], 2 * math.pi)
        np.testing.assert_allclose(x, want, atol=1e-12)
        np.testing.assert_allclose(P, (np.eye(n) - K @ H) @ P0, rtol=1e-6, atol=1e-12)
        x, P = x0.copy(), P0.copy()
        assert not pose_update(x, P, z + np.array([10.0, 0, 0]), R, 16.3)  # gated out: nothing changes
        assert np.array_equal(x, x0) and np.array_equal(P, P0)


def test_both_filters_restart_alike():
    """The EKF and the constant-velocity filter share the gate, the reject count and the restart."""
    from omniloc.localize.track import ConstantVelocityFilter, CVParams

    params = EKFParams(max_rejects=2)
    cov = np.eye(3) * 1e-6
    ekf, cv = PoseEKF(params), ConstantVelocityFilter(CVParams(ekf=params))
    for k, (fix, taken) in enumerate([(Fix(0.0, 0.0, 0.0, cov), True), (Fix(0.4, 0.0, 0.0, cov), False),
                                      (Fix(0.4, 0.0, 0.0, cov), True), (Fix(0.4, 0.0, 0.0, cov), True)]):
        assert ekf.update(fix) == taken and cv.update(0.01 * k, fix) == taken
        assert ekf.rejects == cv.rejects == (0 if taken else 1)
    np.testing.assert_allclose(ekf.pose[:2], [0.4, 0.0], atol=1e-9)
    np.testing.assert_allclose(cv.pose()[0][:2], [0.4, 0.0], atol=1e-6)


def test_ekf_heading_wraps_and_bad_covariance_falls_back():
    ekf = PoseEKF()
    ekf.update(Fix(0.0, 0.0, math.pi - 0.001, np.full((3, 3), np.nan)))
    ekf.update(Fix(0.0, 0.0, -math.pi + 0.001, np.full((3, 3), np.nan)))
    assert abs(abs(ekf.pose[2]) - math.pi) < 0.002
    with pytest.raises(ValueError, match="estimator"):
        make_estimator("ukf")


def test_config_validation():
    with pytest.raises(ValueError, match="controller"):
        SimConfig(target=(1, 0, 0), controller="pid")
    with pytest.raises(ValueError, match="camera_rate"):
        SimConfig(target=(1, 0, 0), camera_rate=0)
    with pytest.raises(ValueError, match="target"):
        SimConfig(target=(1, float("nan"), 0))
    with pytest.raises(ValueError, match="target"):
        simulate(WORLD, SimConfig(target=(3.9, 0, 0)))
    for bad in (2, -1, True, 0.5):
        with pytest.raises(ValueError, match="latency_frames"):
            SimConfig(target=(1, 0, 0), latency_frames=bad)


def test_latency_delays_only_the_control():
    """With one frame of latency the fix of frame k steers from frame k + 1: the first
    command is zero, and every command equals the controller's output for the estimate
    of the frame before, carried forward by odometry. Without latency the first fix
    steers at once. Both reach the target."""
    cfg = dict(target=(0.6, 0.3, 0.5), controller="holonomic", seed=2, max_time_s=20.0)
    runs = {lat: simulate(SMALL, SimConfig(**cfg, latency_frames=lat)) for lat in (0, 1)}
    delayed, direct = runs[1].trace.twist, runs[0].trace.twist
    assert np.all(delayed[0] == 0.0) and np.any(direct[0] != 0.0)
    for r in runs.values():
        assert r.reached, r.reason
        assert r.final_distance_error_m <= 3e-3 and r.final_heading_error_deg <= 0.3
    # the same seed gives the same run, thread or not
    again = simulate(SMALL, SimConfig(**cfg, latency_frames=1))
    assert np.array_equal(again.trace.true, runs[1].trace.true)
    assert np.array_equal(again.trace.estimate, runs[1].trace.estimate, equal_nan=True)


# ----------------------------------------------------------------------------- the paper's scenarios


@pytest.mark.parametrize("target", [SCENARIO_1, SCENARIO_2], ids=["scenario1", "scenario2"])
def test_paper_scenarios_meet_acceptance(target):
    result = simulate(WORLD, SimConfig(target=target))
    assert result.reached, result.reason
    assert result.final_distance_error_m <= 3e-3
    assert result.final_heading_error_deg <= 0.3
    assert result.localization_rms_m <= 2e-3
    labels = [cp.label for cp in result.checkpoints]
    assert labels[0] == "A" and labels[-1] == "target"
    notes = [cp.note for cp in result.checkpoints]
    assert {"end of rotate", "end of drive", "end of turn"} <= set(notes)
    assert result.fixes == result.frames


def test_holonomic_scenario_is_faster():
    paper = simulate(SMALL, SimConfig(target=SCENARIO_2, seed=4))
    holo = simulate(SMALL, SimConfig(target=SCENARIO_2, controller="holonomic", seed=4))
    for r in (paper, holo):
        assert r.reached, r.reason
        assert r.final_distance_error_m <= 3e-3 and r.final_heading_error_deg <= 0.3
    assert holo.sim_time_s < 0.6 * paper.sim_time_s


@pytest.mark.parametrize("controller", ["paper", "holonomic"])
@pytest.mark.parametrize("seed", [11, 12])
def test_random_start_and_target(controller, seed):
    rng = np.random.default_rng(seed)
    lo, hi = [-3.5, -1.0, -math.pi], [3.5, 1.0, math.pi]
    start, target = rng.uniform(lo, hi), rng.uniform(lo, hi)
    r = simulate(SMALL, SimConfig(target=target, start=start, controller=controller, seed=seed, camera_rate=20))
    assert r.reached, r.reason
    assert r.final_distance_error_m <= 3e-3 and r.final_heading_error_deg <= 0.3
    assert r.localization_rms_m <= 3e-3


def test_tilted_camera_and_raw_estimator():
    """The true camera is tilted, the estimator assumes it is not; the EKF beats the raw fix."""
    cfg = dict(target=(1.0, 0.5, 1.0), controller="holonomic", tilt_error_deg=(1.0, -0.5))
    ekf = simulate(SMALL, SimConfig(**cfg))
    assert ekf.reached, ekf.reason
    assert ekf.final_distance_error_m <= 3e-3 and ekf.final_heading_error_deg <= 0.3
    raw = simulate(SMALL, SimConfig(**cfg, estimator="raw", max_time_s=ekf.sim_time_s + 0.01))
    assert raw.frames == ekf.frames
    assert raw.localization_rms_m > 1.5 * ekf.localization_rms_m
    assert raw.final_distance_error_m <= 5e-3


# ----------------------------------------------------------------------------- command line


def write_world(tmp_path, world, name="world.toml"):
    p = tmp_path / name
    p.write_text(world_to_toml(world))
    return str(p)


def test_same_seed_same_json(tmp_path, capsys):
    world = write_world(tmp_path, SMALL)
    outs = []
    for _ in range(2):
        assert main(["simulate", "--world", world, "--target", "1,0.5,30", "--controller", "holonomic",
                     "--seed", "3", "--json", "-"]) == 0
        outs.append(json.loads(capsys.readouterr().out))
    a, b = outs
    assert a.keys() == {"target", "start", "final", "final_distance_error_m", "final_heading_error_deg",
                        "localization_rms_m", "localization_max_m", "checkpoints", "sim_time_s", "wall_time_s",
                        "compile_time_s", "frames", "fixes", "controller", "noise", "seed", "latency_frames", "map_error_m", "reached"}
    assert set(a["checkpoints"][0]) == {"label", "t_s", "true", "estimate", "distance_error_m"}
    assert set(a["final"]["true"]) == {"x", "y", "theta_deg"}
    for key in ("wall_time_s", "compile_time_s"):
        a.pop(key), b.pop(key)
    assert a == b
    assert a["reached"] and a["target"] == {"x": 1.0, "y": 0.5, "theta_deg": 30.0}


def test_table_log_plot_and_animation(tmp_path, capsys):
    world = write_world(tmp_path, SMALL)
    log, png, gif = tmp_path / "run.csv", tmp_path / "run.png", tmp_path / "run.gif"
    code = main(["simulate", "--world", world, "--target=-0.6,0.3,-40", "--controller", "holonomic",
                 "--log", str(log), "--plot", str(png), "--animate", str(gif)])
    out = capsys.readouterr().out
    assert code == 0
    assert "x true" in out and "target" in out and "real-time factor" in out
    with open(log) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) > 10 and float(rows[-1]["true_x"]) == pytest.approx(-0.6, abs=3e-3)
    assert {"t_s", "est_theta_deg", "beacons_seen", "codes_used", "wheel2_rad_s"} <= set(rows[0])
    assert int(rows[0]["beacons_seen"]) >= 3 and len(rows[0]["codes_used"].split()) >= 2
    assert_real_plot(png)
    assert gif.read_bytes()[:6] == b"GIF89a"


@pytest.mark.parametrize(
    "argv, word",
    [
        (["--target", "3,1"], "--target"),
        (["--target", "3,nan,0"], "--target"),
        (["--target", "3.9,0,0"], "--target"),
        (["--target", "1,1.4,0"], "--target"),
        (["--target", "1,0,0", "--start", "0,x,0"], "--start"),
        (["--target", "1,0,0", "--controller", "pid"], "controller"),
        (["--target", "1,0,0", "--noise", "loud"], "noise"),
        (["--target", "1,0,0", "--camera-rate", "-5"], "--camera-rate"),
        (["--target", "1,0,0", "--max-time", "inf"], "--max-time"),
        (["--target", "1,0,0", "--seed", "-1"], "--seed"),
        (["--target", "1,0,0", "--tilt-error", "1"], "--tilt-error"),
        (["--target", "1,0,0", "--plot", "out.jpg"], "--plot"),
        (["--target", "1,0,0", "--tolerance", "0,0.3"], "--tolerance"),
        (["--target", "1,0,0", "--estimator", "ukf"], "estimator"),
        (["--target", "1,0,0", "--latency", "2"], "--latency"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, word, capsys):
    assert main(["simulate", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and word in err and "Traceback" not in err


def test_broken_world_file_exits_2(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("[room]\nlength = -1\n")
    assert main(["simulate", "--world", str(p), "--target", "1,0,0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.toml" in err


def test_no_fix_exits_1(tmp_path, capsys):
    far = dataclasses.replace(SMALL, beacons=(Beacon("121", 3.5, 1.0),))
    world = write_world(tmp_path, far)
    assert main(["simulate", "--world", world, "--target", "1,0,0", "--json", str(tmp_path / "r.json")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no beacon fix" in err
    assert json.loads((tmp_path / "r.json").read_text())["reached"] is False


def test_lost_fix_exits_1(tmp_path, capsys):
    near = dataclasses.replace(SMALL, beacons=tuple(b for b in WORLD.beacons if b.x < -1))
    world = write_world(tmp_path, near)
    assert main(["simulate", "--world", world, "--start=-2.5,0,0", "--target", "3,0,0",
                 "--controller", "holonomic"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "lost the beacon fix" in err


def test_the_vision_stage_thread_returns_results_and_raises_errors_of_its_calls():
    import threading

    from omniloc.sim.simulation import _Stage

    stage = _Stage("omniloc-test-stage")
    stage.shutdown()  # never started: nothing to end
    names = []
    stage.start(lambda a, b: (names.append(threading.current_thread().name), a + b)[1], 2, 3)
    assert stage.result() == 5 and names == ["omniloc-test-stage"]

    def fails():
        raise KeyError("from the stage")

    stage.start(fails)
    with pytest.raises(KeyError, match="from the stage"):
        stage.result()
    stage.start(len, "abc")  # the thread goes on after an error
    assert stage.result() == 3
    stage.shutdown()
    assert not any(t.name == "omniloc-test-stage" for t in threading.enumerate())
