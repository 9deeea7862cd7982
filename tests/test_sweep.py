"""Sweeps: parameter parsing and mapping onto the world / evaluation, a small run, sweep files, the CLI."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from omniloc.cli import main
from omniloc.sim.evaluate import EvalConfig
from omniloc.sim.sweep import PARAMETERS, apply_parameter, load_sweep_file, parse_value, plot_sweep, run_sweep
from omniloc.world.model import default_world, world_to_toml
from plot_checks import assert_real_plot


@pytest.fixture(scope="module")
def small_world():
    w = default_world()
    return replace(w, camera=replace(w.camera, width=320, height=240))


@pytest.mark.parametrize("param, text, value", [
    ("hfov", "70", 70.0),
    ("image-size", "320x240", (320, 240)),
    ("image_size", "640,480", (640, 480)),
    ("mount-height", "0.3", 0.3),
    ("ceiling-height", "3.5", 3.5),
    ("disk-radii", "0.15", 0.15),
    ("disk-radii", "0.3,0.2,0.1", (0.3, 0.2, 0.1)),
    ("tilt", "2", (2.0, 0.0)),
    ("tilt", "1,-0.5", (1.0, -0.5)),
    ("depth-noise", "2", 2.0),
    ("color-noise", "0", 0.0),
])
def test_parse_value(param, text, value):
    assert parse_value(param, text) == value


@pytest.mark.parametrize("param, text, key", [
    ("fov", "60", "unknown sweep parameter"),
    ("hfov", "abc", "not a number"),
    ("hfov", "nan", "not a finite"),
    ("hfov", "190", "hfov"),
    ("image-size", "640", "WIDTHxHEIGHT"),
    ("image-size", "640.5x480", "whole pixel"),
    ("image-size", "4x4", ">= 8"),
    ("disk-radii", "-0.1", "> 0"),
    ("tilt", "50", "45"),
    ("depth-noise", "-1", ">= 0"),
    ("mount-height", "0", "> 0"),
])
def test_parse_value_rejects(param, text, key):
    with pytest.raises(ValueError, match=key):
        parse_value(param, text)


def test_apply_parameter_changes_exactly_one_thing(small_world):
    base = EvalConfig()
    w, c = apply_parameter(small_world, base, "hfov", 70.0)
    assert w.camera.hfov_deg == 70.0 and w.beacons == small_world.beacons and c == base
    w, c = apply_parameter(small_world, base, "image-size", (160, 120))
    assert (w.camera.width, w.camera.height) == (160, 120)
    w, c = apply_parameter(small_world, base, "ceiling-height", 3.0)
    assert w.room.height == 3.0 and w.room.length == small_world.room.length
    w, c = apply_parameter(small_world, base, "mount-height", 0.5)
    assert w.camera.mount_height == 0.5
    w, c = apply_parameter(small_world, base, "disk-radii", 0.1)
    np.testing.assert_allclose(w.beacons[0].radii, np.array(small_world.beacons[0].radii) / 2)
    w, c = apply_parameter(small_world, base, "tilt", (1.5, 0.0))
    assert w == small_world and c.tilt_deg == (1.5, 0.0)
    w, c = apply_parameter(small_world, base, "depth-noise", 3.0)
    assert c.noise == "realistic" and c.depth_noise_scale == 3.0 and c.colour_noise_scale == 1.0
    w, c = apply_parameter(small_world, base, "colour-noise", 0.5)
    assert c.noise == "realistic" and c.colour_noise_scale == 0.5


def test_apply_parameter_names_the_value_that_breaks_the_world(small_world):
    with pytest.raises(ValueError, match="ceiling-height = 0.05"):
        apply_parameter(small_world, EvalConfig(), "ceiling-height", 0.05)
    with pytest.raises(ValueError, match="disk-radii"):
        apply_parameter(small_world, EvalConfig(), "disk-radii", (0.2, 0.1))


def test_noise_scale_reaches_the_renderer(small_world):
    from omniloc.sim.evaluate import _noise_profile
    from omniloc.render.noise import REALISTIC

    p = _noise_profile(EvalConfig(noise="realistic", depth_noise_scale=2.0, colour_noise_scale=0.0))
    assert p.depth_sd_coeff == 2 * REALISTIC.depth_sd_coeff
    assert p.colour_sd == 0 and p.colour_sd_rel == 0 and p.gain == REALISTIC.gain


def test_small_sweep_runs_every_value_and_plots(small_world, tmp_path):
    config = EvalConfig(step=2.0, headings=1, noise="realistic", seed=2)
    sweep = run_sweep(small_world, "depth-noise", ["0", "4"], config, workers=1)
    d = sweep.to_dict()
    assert d["param"] == "depth-noise" and [r["value"] for r in d["results"]] == ["0", "4"]
    assert [p.evaluation.config.depth_noise_scale for p in sweep.points] == [0.0, 4.0]
    assert all(r["fix_rate"] > 0.9 for r in d["results"])
    a, b = (p.evaluation.position_error_m for p in sweep.points)
    assert not np.array_equal(a, b)
    json.dumps(d, allow_nan=False)
    plot_sweep(sweep, tmp_path / "s.png")
    assert_real_plot(tmp_path / "s.png")


def test_sweep_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('param = "image-size"\nvalues = ["320x240", "640x480"]\nworld = "w.toml"\n'
                    '[evaluate]\ngrid = 2\nheadings = 1\nnoise = "none"\n')
    spec = load_sweep_file(path)
    assert spec.param == "image-size" and spec.values == ((320, 240), (640, 480))
    assert spec.settings == {"grid": 2, "headings": 1, "noise": "none"}
    assert spec.world == str(tmp_path / "w.toml")
    for text, key in [('param = "hfov"\n', "values"), ('param = "hfov"\nvalues = [1]\nspeed = 2\n', "speed"),
                      ('param = "hfov"\nvalues = [60]\n[evaluate]\ngrid = "x"\n', "evaluate.grid"),
                      ('param = "zoom"\nvalues = [60]\n', "zoom"), ("param = [", "not valid TOML")]:
        path.write_text(text)
        with pytest.raises(ValueError, match=key):
            load_sweep_file(path)
    with pytest.raises(ValueError, match="not found"):
        load_sweep_file(tmp_path / "missing.toml")


def test_cli_sweep_values_and_file(small_world, tmp_path, capsys):
    world = tmp_path / "w.toml"
    world.write_text(world_to_toml(small_world))
    rc = main(["sweep", "hfov", "55", "65", "--world", str(world), "--grid", "2", "--headings", "1",
               "--workers", "1", "--json", "-"])
    out, err = capsys.readouterr()
    assert rc == 0 and err == ""
    data = json.loads(out)
    assert [r["x"] for r in data["results"]] == [55.0, 65.0]
    assert all(r["fix_rate"] == 1.0 for r in data["results"])

    spec = tmp_path / "s.toml"
    spec.write_text('param = "tilt"\nvalues = ["0", "1,1"]\nworld = "w.toml"\n[evaluate]\ngrid = 2.0\nheadings = 1\n')
    rc = main(["sweep", str(spec), "--workers", "1"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "sweep of tilt" in out and "1,1" in out and len(out.strip().splitlines()) == 4


@pytest.mark.parametrize("argv, text", [
    (["hfov"], "values"),
    (["zoom", "1"], "unknown sweep parameter"),
    (["hfov", "x"], "not a number"),
    (["image-size", "640"], "WIDTHxHEIGHT"),
    (["ceiling-height", "0.05"], "ceiling-height = 0.05"),
    (["missing.toml"], "not found"),
    (["hfov", "60", "--plot", "a.pdf"], "--plot"),
])
def test_cli_sweep_bad_input(argv, text, capsys):
    rc = main(["sweep", *argv])
    err = capsys.readouterr().err
    assert rc == 2 and text in err and err.count("\n") == 1


def test_every_parameter_is_documented():
    from omniloc.sim import sweep

    for name in PARAMETERS:
        assert f"``{name}``" in sweep.__doc__


@pytest.mark.parametrize(
    "rates, lo_max, hi_min",
    [([100.0, 100.0], 95.0, 100.0), ([50.0, 100.0], 50.0, 100.0), ([0.0, 0.0], 0.0, 5.0), ([97.0, 99.5], 97.0, 99.5)],
)
def test_fix_rate_axis_stays_within_0_and_101_percent(rates, lo_max, hi_min):
    from omniloc.sim.sweep import fix_rate_limits

    lo, hi = fix_rate_limits(rates)
    assert 0.0 <= lo <= lo_max and hi_min <= hi <= 101.0 and hi - lo >= 1.0
    assert fix_rate_limits([float("nan")]) == (0.0, 101.0)
