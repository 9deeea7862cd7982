"""The command line core and `omniloc world`: help, JSON, validation, one-line errors."""

import json
import subprocess
import sys

import pytest

from omniloc.cli import main
from omniloc.world.model import default_world, world_to_toml


def test_help_lists_subcommands(capsys):
    assert main(["--help"]) == 0  # main returns the status; only the executable exits
    out = capsys.readouterr().out
    assert "world" in out


def test_no_subcommand_is_an_error(capsys):
    assert main([]) == 2


def test_unknown_subcommand_one_line(capsys):
    assert main(["frobnicate"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "frobnicate" in err


def test_world_default_prints_summary(capsys):
    assert main(["world", "--step", "0.5", "--headings", "4"]) == 0
    out = capsys.readouterr().out
    assert "8.0 x 3.0 m" in out and "121" in out and "coverage" in out


def test_world_json_stdout_is_pure_json(capsys):
    assert main(["world", "--json", "-", "--step", "0.5", "--headings", "4"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) == {"room", "beacons", "camera", "robot", "coverage"}
    assert data["room"] == {"length": 8.0, "width": 3.0, "height": 4.0}
    assert len(data["beacons"]) == 12
    assert set(data["beacons"][0]) == {"code", "x", "y", "radii"}
    assert data["camera"]["width"] == 640 and data["robot"]["wheel_radius"] == 0.0176
    cov = data["coverage"]
    assert 0 <= cov["fraction_at_least_3"] <= 1 and cov["min_visible"] >= 0


def test_world_json_to_file(tmp_path, capsys):
    out = tmp_path / "w.json"
    assert main(["world", "--json", str(out), "--step", "0.5", "--headings", "2"]) == 0
    assert json.loads(out.read_text())["room"]["height"] == 4.0


def test_world_check_good_and_bad(tmp_path, capsys):
    good = tmp_path / "good.toml"
    good.write_text(world_to_toml(default_world()))
    assert main(["world", "--check", str(good)]) == 0
    assert "ok" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text(world_to_toml(default_world()).replace('code = "121"', 'code = "122"'))
    assert main(["world", "--check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.toml" in err and "beacons[0].code" in err and "Traceback" not in err


@pytest.mark.parametrize("argv", [["world", "--world", "/no/such.toml"], ["world", "--step", "abc"], ["world", "--step", "0"]])
def test_world_bad_input_exit_2(argv, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_python_dash_m_works():
    proc = subprocess.run([sys.executable, "-m", "omniloc", "world", "--check", "/no/such.toml"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("omniloc world: error:") and "Traceback" not in proc.stderr
    # the executable's quick exit (omniloc.cli.console) still flushes what it printed and keeps the status
    proc = subprocess.run([sys.executable, "-m", "omniloc", "world", "--json", "-"], capture_output=True, text=True)
    assert proc.returncode == 0 and json.loads(proc.stdout)["room"]


def test_a_value_may_start_with_a_minus_in_either_form(tmp_path, capsys):
    from omniloc.cli import build_parser

    args = build_parser("simulate").parse_args(["simulate", "--target", "-3,1,0", "--start", "-.5,-0.5,-90",
                                                "--seed", "-2"])
    assert (args.target, args.start, args.seed) == ("-3,1,0", "-.5,-0.5,-90", "-2")
    assert build_parser("simulate").parse_args(["simulate", "--target=-3,1,0"]).target == "-3,1,0"
    # a whole command: the pose is read, checked against the room and rendered
    assert main(["render", "--pose", "-1.5,-0.5,-30", "--noise", "none", "--out", str(tmp_path / "f")]) == 0
    assert (tmp_path / "f" / "rgb.png").is_file()
    # an option where a value belongs is still an error naming the option
    assert main(["simulate", "--target", "--seed", "1"]) == 2
    assert "--target" in capsys.readouterr().err
