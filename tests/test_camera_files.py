"""Camera files as cameras give them: intrinsics only for detect, the mount from the file or the world for locate."""

from __future__ import annotations

import json
import numpy as np
import pytest

from omniloc.cli import main
from omniloc.world.model import default_world, world_to_toml

WORLD = default_world()
POSE = (0.4, -0.3, 20.0)  # x, y [m], heading [degrees]


@pytest.fixture(scope="module")
def frame_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("frame")
    assert main(["render", "--pose", ",".join(map(str, POSE)), "--out", str(out)]) == 0
    return out


def _intrinsics_only(frame_dir, tmp_path, **extra):
    data = json.loads((frame_dir / "camera.json").read_text())
    small = {"width": data["width"], "height": data["height"], "K": data["K"], **extra}
    path = tmp_path / "intrinsics.json"
    path.write_text(json.dumps(small))
    return path


def _locate(capsys, frame_dir, camera, *more):
    code = main(["locate", "--rgb", str(frame_dir / "rgb.png"), "--depth", str(frame_dir / "depth.png"),
                 "--camera", str(camera), "--json", "-", *more])
    out = capsys.readouterr()
    return code, json.loads(out.out) if out.out.strip() else None, out.err


def test_detect_takes_an_intrinsics_only_camera_file(frame_dir, tmp_path, capsys):
    camera = _intrinsics_only(frame_dir, tmp_path, depth_scale=0.001)
    full = main(["detect", "--rgb", str(frame_dir / "rgb.png"), "--depth", str(frame_dir / "depth.png"),
                 "--camera", str(frame_dir / "camera.json"), "--json", "-"])
    expected = json.loads(capsys.readouterr().out)
    code = main(["detect", "--rgb", str(frame_dir / "rgb.png"), "--depth", str(frame_dir / "depth.png"),
                 "--camera", str(camera), "--json", "-"])
    got = json.loads(capsys.readouterr().out)
    assert full == 0 and code == 0
    assert len(got["beacons"]) >= 3
    assert got == expected  # detection needs no mount: the same answer
    # without depth too (the RGB image and intrinsics alone)
    code = main(["detect", "--rgb", str(frame_dir / "rgb.png"), "--camera", str(camera), "--ceiling-distance", "3.9"])
    assert code == 0 and "beacon(s)" in capsys.readouterr().out


def test_locate_takes_the_mount_from_the_default_world(frame_dir, tmp_path, capsys):
    camera = _intrinsics_only(frame_dir, tmp_path)
    code, fix, err = _locate(capsys, frame_dir, camera)
    assert code == 0, err
    assert fix["ok"]
    assert abs(fix["x"] - POSE[0]) < 0.01 and abs(fix["y"] - POSE[1]) < 0.01
    assert abs(fix["theta_deg"] - POSE[2]) < 0.5


def test_locate_takes_the_mount_from_the_given_world(frame_dir, tmp_path, capsys):
    """A world whose camera sits 0.3 m higher: with an intrinsics-only file that mount is used."""
    camera = _intrinsics_only(frame_dir, tmp_path)
    text = world_to_toml(WORLD).replace("mount_height = 0.1\n", "mount_height = 0.4\n")
    assert "mount_height = 0.4" in text
    (tmp_path / "high.toml").write_text(text)
    _, default_fix, _ = _locate(capsys, frame_dir, camera)
    code, fix, err = _locate(capsys, frame_dir, camera, "--world", str(tmp_path / "high.toml"))
    assert code in (0, 1), err
    # the depth says the ceiling is 3.9 m away; a mount 0.3 m higher puts the ceiling 3.6 m away: the
    # estimate must change, which shows the world's mount is the one used
    assert default_fix["ok"] and fix != default_fix
    # with the full camera file, the file's mount wins over the world's
    code, full_fix, err = _locate(capsys, frame_dir, frame_dir / "camera.json", "--world", str(tmp_path / "high.toml"))
    code0, full_default, _ = _locate(capsys, frame_dir, frame_dir / "camera.json")
    assert code0 == 0 and full_default["ok"]
    assert abs(full_default["x"] - POSE[0]) < 0.01
    assert full_fix == full_default


def test_locate_mount_from_file_equals_mount_from_world(frame_dir, tmp_path, capsys):
    """The default world's mount is the one the renderer used: both ways give the same fix."""
    camera = _intrinsics_only(frame_dir, tmp_path)
    _, a, _ = _locate(capsys, frame_dir, camera)
    _, b, _ = _locate(capsys, frame_dir, frame_dir / "camera.json")
    for key in ("x", "y", "theta_deg"):
        assert a[key] == pytest.approx(b[key], abs=1e-9)


def test_bad_intrinsics_only_files_exit_2(frame_dir, tmp_path, capsys):
    camera = _intrinsics_only(frame_dir, tmp_path, distortion=[0.1, 0.0])
    code, _, err = _locate(capsys, frame_dir, camera)
    assert code == 2 and "distortion" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "nok.json").write_text(json.dumps({"width": 640, "height": 480}))
    code, _, err = _locate(capsys, frame_dir, tmp_path / "nok.json")
    assert code == 2 and "missing key 'K'" in err
