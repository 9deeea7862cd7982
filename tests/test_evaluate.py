"""Evaluation over a grid of poses: the chain, the statistics, splitting independence, the CLI."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from omniloc.cli import main
from omniloc.io.plots import plot_evaluation
from omniloc.sim.evaluate import EvalConfig, aggregate, evaluate, evaluate_poses, make_tasks
from omniloc.world.model import Beacon, World, default_world
from plot_checks import assert_real_plot


@pytest.fixture(scope="module")
def small_world() -> World:
    """The default corridor seen by a 320 x 240 camera: the same geometry, a quarter of the pixels."""
    w = default_world()
    return replace(w, camera=replace(w.camera, width=320, height=240))


COARSE = dict(step=1.5, headings=2)


def test_noise_free_evaluation_fixes_every_pose_to_millimetres(small_world):
    ev = evaluate(small_world, EvalConfig(**COARSE), workers=1)
    assert ev.poses == len(ev.xs) * len(ev.ys) * 2 == ev.frames
    assert ev.fix_rate == 1.0
    assert ev.position_max_m < 0.005
    assert ev.heading_max_deg < 0.2
    assert ev.position_rms_m <= ev.position_p95_m + 1e-12 <= ev.position_max_m + 2e-12
    assert ev.visible.min() >= 3
    assert np.all(ev.detected[..., 0] >= 3)
    assert np.all(np.isfinite(ev.dop)) and ev.dop.min() >= 1.0


def test_same_seed_same_numbers_however_the_poses_are_chunked(small_world):
    config = EvalConfig(**COARSE, noise="realistic", trials=2, seed=4)
    a = evaluate(small_world, config, workers=1, chunk=1)
    b = evaluate(small_world, config, workers=1, chunk=7)
    c = evaluate(small_world, replace(config, seed=5), workers=1)
    np.testing.assert_array_equal(a.position_error_m, b.position_error_m)
    np.testing.assert_array_equal(a.heading_error_rad, b.heading_error_rad)
    assert a.summary() == b.summary()
    assert not np.array_equal(a.position_error_m, c.position_error_m)
    # the two trials of one pose are different noise draws
    assert not np.array_equal(a.position_error_m[..., 0], a.position_error_m[..., 1])


def test_noise_makes_errors_larger_but_keeps_the_fixes(small_world):
    clean = evaluate(small_world, EvalConfig(**COARSE), workers=1)
    noisy = evaluate(small_world, EvalConfig(**COARSE, noise="realistic"), workers=1)
    assert noisy.fix_rate > 0.9
    assert noisy.position_rms_m > clean.position_rms_m


def test_a_world_with_two_beacons_gives_no_fix_and_null_statistics(small_world):
    world = replace(small_world, beacons=(Beacon("121", -0.5, 0.0), Beacon("123", 0.5, 0.0)))
    ev = evaluate(world, EvalConfig(step=2.0, headings=1, margin=1.0), workers=1)
    assert ev.fix_rate == 0.0
    assert math.isnan(ev.position_rms_m) and math.isnan(ev.heading_max_deg)
    d = ev.to_dict()
    assert d["position_rms_m"] is None and d["grid"]["position_error_max_m"][0][0] is None
    assert np.all(np.isinf(ev.dop))
    json.dumps(d, allow_nan=False)


def test_tilt_error_is_rendered_and_not_told_to_the_estimator(small_world):
    poses = np.array([[0.3, 0.2, 0.4], [-1.0, -0.5, 2.0]])
    level = evaluate_poses(small_world, poses, 0, EvalConfig())
    tilted = evaluate_poses(small_world, poses, 0, EvalConfig(tilt_deg=(2.0, -1.0)))
    assert tilted["ok"].all()
    assert not np.array_equal(level["position_error_m"], tilted["position_error_m"])
    assert np.all(tilted["position_error_m"] < 0.05)


def test_aggregate_statistics_and_cell_maps_against_a_direct_computation():
    config = EvalConfig(step=1.0, headings=2, noise="realistic", trials=2)
    xs, ys, th = np.array([0.0, 1.0]), np.array([0.0]), np.array([0.0, math.pi])
    pos = np.array([[0.001, 0.002], [np.nan, 0.004], [0.003, np.nan], [np.nan, np.nan]])
    head = np.radians(np.array([[0.1, 0.2], [np.nan, 0.3], [0.4, np.nan], [np.nan, np.nan]]))
    ok = np.isfinite(pos)
    chunk = lambda a, b: {  # noqa: E731 - two chunks of two poses each
        "ok": ok[a:b], "position_error_m": pos[a:b], "heading_error_rad": head[a:b],
        "detected": np.full((b - a, 2), 3), "visible": np.array([3, 4, 5, 6])[a:b], "dop": np.array([2.0, 3.0, np.inf, 4.0])[a:b],
    }
    ev = aggregate(xs, ys, th, [chunk(0, 2), chunk(2, 4)], config)
    finite = np.array([0.001, 0.002, 0.004, 0.003])
    assert ev.fix_rate == pytest.approx(4 / 8)
    assert ev.position_rms_m == pytest.approx(np.sqrt(np.mean(finite**2)))
    assert ev.position_max_m == pytest.approx(0.004)
    assert ev.position_p95_m == pytest.approx(np.percentile(finite, 95))
    assert ev.heading_max_deg == pytest.approx(0.4)
    # cells: x = 0 holds poses 0, 1 (two headings); x = 1 holds poses 2, 3
    np.testing.assert_allclose(ev.cell_position_error_m()[:, 0], [0.004, 0.003])
    np.testing.assert_allclose(ev.cell_fix_rate()[:, 0], [3 / 4, 1 / 4])
    np.testing.assert_array_equal(ev.cell_visible()[:, 0], [3, 5])
    assert ev.cell_dop()[0, 0] == 3.0 and np.isinf(ev.cell_dop()[1, 0])
    with pytest.raises(ValueError, match="frames"):
        aggregate(xs, ys, th, [chunk(0, 2)], config)


def test_tasks_cover_the_grid_in_order(small_world):
    config = EvalConfig(step=1.0, headings=3)
    xs, ys, th, tasks = make_tasks(small_world, config, workers=2)
    assert sum(len(t.poses) for t in tasks) == len(xs) * len(ys) * 3
    assert [t.start for t in tasks] == list(np.cumsum([0] + [len(t.poses) for t in tasks[:-1]]))
    assert len(tasks) > 1


@pytest.mark.parametrize("kwargs, key", [
    (dict(step=0), "step"), (dict(headings=0), "headings"), (dict(trials=0), "trials"),
    (dict(noise="loud"), "noise"), (dict(method="magic"), "method"), (dict(tilt_deg=(50, 0)), "tilt_deg"),
    (dict(seed=-1), "seed"), (dict(depth_noise_scale=-1.0), "depth_noise_scale"), (dict(margin=-0.1), "margin"),
])
def test_config_rejects_bad_values(kwargs, key):
    with pytest.raises(ValueError, match=key):
        EvalConfig(**kwargs)


def test_plot_writes_a_png(small_world, tmp_path):
    ev = evaluate(small_world, EvalConfig(step=2.0, headings=1), workers=1)
    path = tmp_path / "eval.png"
    plot_evaluation(ev, small_world, path)
    assert_real_plot(path)


def _world_file(tmp_path, world) -> str:
    from omniloc.world.model import world_to_toml

    path = tmp_path / "small.toml"
    path.write_text(world_to_toml(world))
    return str(path)


def test_cli_json_to_stdout_is_the_only_output(small_world, tmp_path, capsys):
    rc = main(["evaluate", "--world", _world_file(tmp_path, small_world), "--grid", "2", "--headings", "1",
               "--workers", "1", "--json", "-"])
    out, err = capsys.readouterr()
    assert rc == 0 and err == ""
    data = json.loads(out)
    for key in ("poses", "fix_rate", "position_rms_m", "position_p95_m", "position_max_m",
                "heading_rms_deg", "heading_p95_deg", "heading_max_deg", "grid"):
        assert key in data
    assert data["fix_rate"] == 1.0
    grid = data["grid"]
    assert len(grid["position_error_max_m"]) == len(grid["x_m"])
    assert len(grid["position_error_max_m"][0]) == len(grid["y_m"])


def test_cli_text_summary(small_world, tmp_path, capsys):
    rc = main(["evaluate", "--world", _world_file(tmp_path, small_world), "--grid", "2", "--headings", "1",
               "--workers", "1", "--noise", "realistic", "--trials", "2"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "fix rate: 100.00 %" in out and "position error [mm]: RMS" in out
    assert "15 poses" in out and "30 frames, noise realistic" in out  # two draws per pose


@pytest.mark.parametrize("argv, text", [
    (["--grid", "0"], "--grid"),
    (["--grid", "nan"], "--grid"),
    (["--headings", "0"], "--headings"),
    (["--workers", "0"], "--workers"),
    (["--margin", "2"], "--margin"),
    (["--noise", "loud"], "noise"),
    (["--plot", "out.jpg"], "--plot"),
    (["--workers", "1", "--scheduler", "tcp://x:1"], "not allowed with"),
])
def test_cli_bad_input_exits_2_with_one_line(argv, text, capsys):
    rc = main(["evaluate", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert text in err and err.count("\n") == 1
