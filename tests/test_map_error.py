"""The believed map: seeded map errors and map files in simulate and evaluate (the camera sees the truth)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from omniloc.cli import main
from omniloc.deploy.map_error import MapError, believed_map, map_rng, perturb_map
from omniloc.errors import InputError
from omniloc.sim.evaluate import EvalConfig, evaluate
from omniloc.sim.simulation import SimConfig, simulate
from omniloc.world.model import Room, default_world, world_to_toml


def _offsets(a, b):
    return np.array([[p.x - q.x, p.y - q.y] for p, q in zip(a.beacons, b.beacons)])


def test_perturb_map_draws_the_asked_spread_and_keeps_the_rest():
    world = default_world()
    errs = np.concatenate([_offsets(perturb_map(world, 0.02, np.random.default_rng(s)), world) for s in range(40)])
    assert abs(errs.std() - 0.02) < 0.002 and abs(errs.mean()) < 0.002
    moved = perturb_map(world, 0.02, np.random.default_rng(0))
    assert moved.codes == world.codes and moved.room == world.room and moved.camera == world.camera
    assert [b.radii for b in moved.beacons] == [b.radii for b in world.beacons]


def test_perturb_map_keeps_beacons_on_the_ceiling():
    world = default_world()
    moved = perturb_map(world, 1.0, np.random.default_rng(3))  # far past the walls before clipping
    for b in moved.beacons:
        assert abs(b.x) + b.outer_radius <= world.room.length / 2 + 1e-12
        assert abs(b.y) + b.outer_radius <= world.room.width / 2 + 1e-12


def test_believed_map_is_a_function_of_the_seed():
    world = default_world()
    assert believed_map(world) is world
    a, b = believed_map(world, 0.01, seed=5), believed_map(world, 0.01, seed=5)
    assert np.array_equal(_offsets(a, world), _offsets(b, world))
    assert not np.allclose(_offsets(believed_map(world, 0.01, seed=6), world), _offsets(a, world))
    # the stream is not the simulation's render stream (spawn keys (0,), (1,))
    render = np.random.default_rng(np.random.SeedSequence(5).spawn(2)[0])
    assert map_rng(5).normal() != render.normal()


def test_believed_map_from_a_file_adds_its_error():
    world = default_world()
    other = replace(world, beacons=tuple(replace(b, x=b.x * 0.99) for b in world.beacons))
    assert believed_map(world, map_world=other) is other
    noisy = believed_map(world, 0.005, seed=1, map_world=other)
    assert 0 < np.abs(_offsets(noisy, other)).max() < 0.05


@pytest.mark.parametrize("sigma", [-0.1, 1.5, math.nan, "x"])
def test_bad_sigma_is_an_input_error(sigma):
    with pytest.raises(InputError, match="standard deviation"):
        perturb_map(default_world(), sigma, np.random.default_rng(0))


def test_map_of_another_room_is_refused():
    world = default_world()
    other = replace(world, room=Room(10.0, 6.0, 4.0))
    with pytest.raises(MapError, match="10 x 6 m"):
        believed_map(world, map_world=other)


def test_evaluate_localizes_against_the_believed_map():
    world = default_world()
    grid = dict(step=1.0, headings=2, margin=0.5)
    exact = evaluate(world, EvalConfig(**grid), workers=1)
    wrong = evaluate(world, EvalConfig(**grid, map_error_m=0.02), workers=1)
    assert exact.position_rms_m < 0.001
    assert wrong.position_rms_m > 0.005 and wrong.fix_rate == 1.0
    # a map file equal to the truth changes nothing; the map's error is one draw for the whole grid
    same = evaluate(world, EvalConfig(**grid), workers=1, map_world=default_world())
    assert np.array_equal(same.position_error_m, exact.position_error_m, equal_nan=True)
    again = evaluate(world, EvalConfig(**grid, map_error_m=0.02), workers=1, chunk=3)
    assert np.array_equal(again.position_error_m, wrong.position_error_m, equal_nan=True)


def test_simulate_drives_on_the_believed_map():
    world = default_world()
    config = SimConfig(target=(1.0, 0.2, 0.0), noise="none", max_time_s=20.0)
    good = simulate(world, config)
    assert good.map is world and good.localization_rms_m < 0.001
    bad = simulate(world, replace(config, map_error_m=0.02))
    assert bad.map is not world and bad.localization_rms_m > 0.003
    with pytest.raises(ValueError, match="map_error"):
        SimConfig(target=(1, 0, 0), map_error_m=-1)


def test_cli_map_options(tmp_path, capsys, monkeypatch):
    from omniloc.cli import evaluate_cmd, simulate_cmd

    assert main(["simulate", "--target", "1,0,0", "--map-error", "-1"]) == 2
    assert "--map-error" in capsys.readouterr().err
    hall = tmp_path / "hall.toml"
    hall.write_text(world_to_toml(replace(default_world(), room=Room(10.0, 6.0, 4.0))))
    with monkeypatch.context() as m:  # a map of another room is refused before the cold path's compile
        def compiles(**kwargs):
            raise AssertionError("the command reached its compile before refusing its input")

        m.setattr(simulate_cmd, "inputs_checked", compiles)
        m.setattr(evaluate_cmd, "inputs_checked", compiles)
        for argv in (["simulate", "--target", "1,0,0", "--map", str(hall)],
                     ["evaluate", "--grid", "2", "--headings", "1", "--workers", "1", "--map", str(hall)]):
            assert main(argv) == 2
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and "--map:" in err and "same room" in err
        # and an output onto the map it reads
        assert main(["simulate", "--target", "1,0,0", "--map", str(hall), "--json", str(hall)]) == 2
        assert "--json" in capsys.readouterr().err
    assert main(["evaluate", "--grid", "2", "--headings", "1", "--workers", "1", "--map-error", "0.02"]) == 0
    assert "position error" in capsys.readouterr().out


def test_localizer_threshold_follows_the_map_error():
    from omniloc.deploy.map_error import localizer_config
    from omniloc.localize.estimate import LocalizerConfig

    assert localizer_config(0.0) is None and localizer_config(0.001) is None
    assert localizer_config(0.02).outlier_threshold == pytest.approx(5 * math.sqrt(2) * 0.02)
    assert localizer_config(0.02).pixel_std == LocalizerConfig().pixel_std

