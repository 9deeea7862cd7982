"""Tests of omniloc.io.sequence: the recorded-sequence folder (write, open, read per frame, clear errors)."""

from __future__ import annotations

import numpy as np
import pytest

from omniloc.errors import InputError, InputTypeError
from omniloc.geometry.camera import Camera
from omniloc.io.files import write_camera_json
from omniloc.io.sequence import (
    FRAME_PERIOD_S,
    FrameError,
    SequenceError,
    frame_names,
    open_sequence,
    write_frame,
    write_times,
)
from omniloc.world.model import CameraParams

GEN = np.random.default_rng(5)
CAMERA = Camera.from_params(CameraParams(width=8, height=5, hfov_deg=60.0))


def _frames(n):
    rgb = GEN.integers(0, 256, (n, 5, 8, 3), dtype=np.uint8)
    depth = np.round(GEN.uniform(0.5, 4.0, (n, 5, 8)), 3).astype(np.float32)  # whole millimetres
    depth[:, 0, 0] = 0.0  # invalid pixel
    return rgb, depth


def _write(folder, n=3, depth_format="png", times=None):
    rgb, depth = _frames(n)
    write_camera_json(folder / "camera.json", CAMERA)
    for i in range(n):
        write_frame(folder, i, rgb[i], depth[i], depth_format)
    if times is not None:
        write_times(folder, times)
    return rgb, depth


@pytest.mark.parametrize("depth_format", ["png", "npy"])
def test_round_trip(tmp_path, depth_format):
    rgb, depth = _write(tmp_path, 3, depth_format)
    seq = open_sequence(tmp_path)
    assert len(seq) == 3
    assert seq.camera.width == 8 and seq.camera.height == 5
    np.testing.assert_allclose(seq.camera.K, CAMERA.K)
    np.testing.assert_allclose(seq.times, np.arange(3) * FRAME_PERIOD_S)
    for i in range(3):
        r, d = seq.frame(i)
        np.testing.assert_array_equal(r, rgb[i])
        assert d.dtype == np.float32 and d.shape == (5, 8)
        np.testing.assert_allclose(d, depth[i], atol=1e-6)
    assert seq.frame(np.int64(1))[0].shape == (5, 8, 3)  # numpy integers are frame numbers too


def test_file_names():
    assert frame_names(12) == ("rgb_000012.png", "depth_000012.png")
    assert frame_names(3, "npy") == ("rgb_000003.png", "depth_000003.npy")
    assert frame_names(1234567)[0] == "rgb_1234567.png"
    with pytest.raises(InputError, match="depth_format"):
        frame_names(0, "jpg")
    with pytest.raises(InputError, match="start at 0"):
        frame_names(-1)
    with pytest.raises(InputTypeError, match="index"):
        frame_names(1.0)


def test_times_csv_round_trip(tmp_path):
    times = [0.0, 0.031, 0.0725]
    _write(tmp_path, 3, times=times)
    text = (tmp_path / "times.csv").read_text().splitlines()
    assert text[0] == "frame,t_s" and text[1].startswith("0,")
    np.testing.assert_array_equal(open_sequence(tmp_path).times, times)


def test_times_are_read_only(tmp_path):
    _write(tmp_path, 2)
    with pytest.raises(ValueError):
        open_sequence(tmp_path).times[0] = 5.0


def test_mixed_depth_formats(tmp_path):
    rgb, depth = _frames(2)
    write_camera_json(tmp_path / "camera.json", CAMERA)
    write_frame(tmp_path, 0, rgb[0], depth[0], "png")
    write_frame(tmp_path, 1, rgb[1], depth[1], "npy")
    seq = open_sequence(tmp_path)
    assert [p.suffix for p in seq.depth_files] == [".png", ".npy"]
    np.testing.assert_allclose(seq.frame(1)[1], depth[1])


# --------------------------------------------------------------------------- a folder that is not a sequence


def test_missing_folder(tmp_path):
    with pytest.raises(SequenceError, match="no such directory"):
        open_sequence(tmp_path / "nope")


def test_wrong_type():
    with pytest.raises(InputTypeError, match="folder"):
        open_sequence(3)


def test_no_frames(tmp_path):
    write_camera_json(tmp_path / "camera.json", CAMERA)
    with pytest.raises(SequenceError, match="no frames"):
        open_sequence(tmp_path)


def test_gap_in_numbering(tmp_path):
    _write(tmp_path, 4)
    (tmp_path / "rgb_000002.png").unlink()
    (tmp_path / "depth_000002.png").unlink()
    with pytest.raises(SequenceError, match="rgb_000002.png is missing"):
        open_sequence(tmp_path)


def test_not_from_zero(tmp_path):
    _write(tmp_path, 2)
    (tmp_path / "rgb_000000.png").unlink()
    (tmp_path / "depth_000000.png").unlink()
    with pytest.raises(SequenceError, match="rgb_000000.png is missing"):
        open_sequence(tmp_path)


def test_frame_without_depth(tmp_path):
    _write(tmp_path, 2)
    (tmp_path / "depth_000001.png").unlink()
    with pytest.raises(SequenceError, match="frame 1 has no depth"):
        open_sequence(tmp_path)


def test_depth_without_rgb(tmp_path):
    _write(tmp_path, 2)
    (tmp_path / "depth_000002.npy").write_bytes((tmp_path / "depth_000001.png").read_bytes())
    with pytest.raises(SequenceError, match="depth_000002.npy has no RGB"):
        open_sequence(tmp_path)


def test_two_depth_files(tmp_path):
    rgb, depth = _write(tmp_path, 2)
    write_frame(tmp_path, 1, rgb[1], depth[1], "npy")
    with pytest.raises(SequenceError, match="two depth files"):
        open_sequence(tmp_path)


def test_extra_leading_zeros(tmp_path):
    _write(tmp_path, 1)
    (tmp_path / "rgb_0000001.png").write_bytes(b"")
    with pytest.raises(SequenceError, match="six digits"):
        open_sequence(tmp_path)


def test_missing_camera(tmp_path):
    _write(tmp_path, 1)
    (tmp_path / "camera.json").unlink()
    with pytest.raises(InputError, match="camera.json: no such file"):
        open_sequence(tmp_path)


def test_camera_file_replaces_the_folders_camera_json(tmp_path):
    """open_sequence(folder, camera_file): the folder needs no camera.json, and the file's depth_scale decodes."""
    (tmp_path / "seq").mkdir()
    rgb, depth = _write(tmp_path / "seq", 2)
    (tmp_path / "seq" / "camera.json").unlink()
    other = tmp_path / "other.json"
    write_camera_json(other, CAMERA)
    seq = open_sequence(tmp_path / "seq", other)
    assert seq.camera_file == other
    np.testing.assert_array_equal(seq.frame(1)[0], rgb[1])
    # a camera.json in the folder that says another depth scale is not read
    import json

    data = json.loads(other.read_text())
    data["depth_scale"] = 0.002
    (tmp_path / "seq" / "camera.json").write_text(json.dumps(data))
    assert open_sequence(tmp_path / "seq").frame(1)[1] == pytest.approx(2 * depth[1])
    np.testing.assert_array_equal(open_sequence(tmp_path / "seq", other).frame(1)[1], depth[1])
    with pytest.raises(InputError, match="missing.json: no such file"):
        open_sequence(tmp_path / "seq", tmp_path / "missing.json")
    with pytest.raises(InputTypeError, match="camera_file"):
        open_sequence(tmp_path / "seq", 3)
    small = tmp_path / "small.json"
    write_camera_json(small, Camera.from_params(CameraParams(width=8, height=4, hfov_deg=60.0)))
    with pytest.raises(FrameError, match=r"frame 0: .* is 8 x 5 but .*small.json says 8 x 4"):
        open_sequence(tmp_path / "seq", small).frame(0)


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "header"),
        ("t,frame\n0,0\n1,0.1\n", "header"),
        ("frame,t_s\n0,0\n", "1 rows but the folder has 2"),
        ("frame,t_s\n0,0\n2,0.1\n", "frame must be 1"),
        ("frame,t_s\n0,0\n1,abc\n", "t_s must be a finite"),
        ("frame,t_s\n0,0\n1,nan\n", "t_s must be a finite"),
        ("frame,t_s\n0,0\n1,0\n", "increase strictly"),
        ("frame,t_s\n0,0\n1,0.1,3\n", "expected 'frame,t_s'"),
        ("frame,t_s\n0,0\n1," + "9" * 5000 + "\n", "t_s must be a finite"),
    ],
)
def test_bad_times_csv(tmp_path, text, match):
    _write(tmp_path, 2)
    (tmp_path / "times.csv").write_text(text)
    with pytest.raises(SequenceError, match=match):
        open_sequence(tmp_path)


# --------------------------------------------------------------------------- one damaged frame


def test_corrupt_frame_is_a_frame_error(tmp_path):
    _write(tmp_path, 3)
    (tmp_path / "rgb_000001.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"junk" * 10)
    seq = open_sequence(tmp_path)  # the structure is fine
    seq.frame(0)
    seq.frame(2)
    with pytest.raises(FrameError, match=r"frame 1: .*rgb_000001.png"):
        seq.frame(1)


def test_frame_of_another_size(tmp_path):
    _write(tmp_path, 2, "npy")
    np.save(tmp_path / "depth_000001.npy", np.ones((4, 8), np.float32))
    with pytest.raises(FrameError, match=r"frame 1: .*depth_000001.npy is 8 x 4 but camera.json says 8 x 5"):
        open_sequence(tmp_path).frame(1)


def test_frame_index_checked(tmp_path):
    _write(tmp_path, 2)
    seq = open_sequence(tmp_path)
    with pytest.raises(InputError, match="past the end"):
        seq.frame(2)
    with pytest.raises(InputError, match="start at 0"):
        seq.frame(-1)
    with pytest.raises(InputTypeError, match="integer"):
        seq.frame("0")


# --------------------------------------------------------------------------- writers


def test_write_times_checks(tmp_path):
    with pytest.raises(InputError, match="increase strictly"):
        write_times(tmp_path, [0.0, 0.2, 0.1])
    with pytest.raises(InputError, match="finite"):
        write_times(tmp_path, [0.0, np.inf])
    with pytest.raises(InputError, match="1-D"):
        write_times(tmp_path, [[0.0]])
    with pytest.raises(SequenceError, match="no such directory"):
        write_times(tmp_path / "nope", [0.0])
    assert not (tmp_path / "times.csv").exists()


def test_write_frame_needs_folder(tmp_path):
    rgb, depth = _frames(1)
    with pytest.raises(SequenceError, match="no such directory"):
        write_frame(tmp_path / "nope", 0, rgb[0], depth[0])


# --------------------------------------------------------------------------- trajectories: the filter


class _Fix:
    def __init__(self, x, y, theta, cov):
        self.x, self.y, self.theta, self.covariance = x, y, theta, cov


def _reference_cv(times, fixes, q_lin, q_ang):
    """The constant-velocity Kalman filter written out with plain numpy matrices (no gating)."""
    x, P, t_prev, out = None, None, None, []
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    for t, (z, R) in zip(times, fixes):
        if x is None:
            x = np.concatenate([z, np.zeros(3)])
            P = np.zeros((6, 6))
            P[:3, :3], P[3:, 3:] = R, np.eye(3)
        else:
            dt = t - t_prev
            F = np.eye(6)
            F[:3, 3:] = dt * np.eye(3)
            q = np.array([q_lin, q_lin, q_ang])
            Q = np.block([[np.diag(q * dt**3 / 3), np.diag(q * dt**2 / 2)], [np.diag(q * dt**2 / 2), np.diag(q * dt)]])
            x, P = F @ x, F @ P @ F.T + Q
            y = z - H @ x
            y[2] = (y[2] + np.pi) % (2 * np.pi) - np.pi
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            x = x + K @ y
            P = (np.eye(6) - K @ H) @ P
        t_prev = t
        out.append(x[:3].copy())
    return np.array(out)


def test_constant_velocity_filter_matches_the_reference():
    from omniloc.localize.track import ConstantVelocityFilter, CVParams

    rng = np.random.default_rng(2)
    times = np.cumsum(rng.uniform(0.02, 0.05, 60))
    cov = np.diag([2e-3, 1e-3, 1.5e-3]) ** 2
    fixes = [(np.array([0.3 * t, -0.1 * t, 0.2 * t]) + rng.normal(0, 1e-3, 3), cov) for t in times]
    params = CVParams(accel_m_s2=0.3, angular_accel_rad_s2=0.4)
    f = ConstantVelocityFilter(params)
    got = []
    for t, (z, R) in zip(times, fixes):
        assert f.update(t, _Fix(*z, R))
        got.append(f.pose()[0])
    want = _reference_cv(times, fixes, 0.3**2, 0.4**2)
    np.testing.assert_allclose(np.array(got), want, atol=1e-9)


def test_constant_velocity_filter_smooths_and_gates():
    from omniloc.localize.track import ConstantVelocityFilter

    rng = np.random.default_rng(4)
    f = ConstantVelocityFilter()
    cov = np.diag([1e-3, 1e-3, 1e-3]) ** 2
    raw, smooth = [], []
    for i in range(300):
        t = i / 30
        truth = np.array([0.2 * t, 0.1 * t, 0.1 * t])
        z = truth + rng.normal(0, 1e-3, 3)
        assert f.update(t, _Fix(*z, cov))
        if i >= 30:
            raw.append(np.hypot(*(z - truth)[:2]))
            smooth.append(np.hypot(*(f.pose()[0] - truth)[:2]))
    assert np.sqrt(np.mean(np.square(smooth))) < 0.85 * np.sqrt(np.mean(np.square(raw)))
    assert not f.update(10.0, _Fix(5.0, 5.0, 0.0, cov))  # 5 m off: an outlier
    f.predict(10.1)
    assert np.all(np.isfinite(f.pose()[1]))


# --------------------------------------------------------------------------- trajectories: the command line


PATH = [(0.0, 0.0, 0.0, 0.0), (0.1, 0.05, 0.01, 0.02), (0.2, 0.1, 0.02, 0.04), (0.3, 0.15, 0.03, 0.06)]


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """A sequence rendered with ``omniloc render --path`` (exact images) and its path."""
    from omniloc.cli import main

    tmp = tmp_path_factory.mktemp("seq")
    path = tmp / "path.csv"
    path.write_text("t_s,x_m,y_m,theta_rad\n" + "".join(f"{t},{x},{y},{th}\n" for t, x, y, th in PATH))
    assert main(["render", "--path", str(path), "--out", str(tmp / "seq")]) == 0
    return tmp / "seq"


def _read_traj(path):
    lines = path.read_text().splitlines()
    assert lines[0] == "t_s,x_m,y_m,theta_rad,std_x_m,std_y_m,std_theta_rad,ok,codes"
    return [line.split(",") for line in lines[1:]]


def test_render_path_writes_a_sequence(rendered):
    seq = open_sequence(rendered)
    assert len(seq) == len(PATH) and (seq.camera.width, seq.camera.height) == (640, 480)
    np.testing.assert_allclose(seq.times, [p[0] for p in PATH])
    rgb, depth = seq.frame(2)
    assert rgb.shape == (480, 640, 3) and depth.dtype == np.float32 and depth.max() > 3


@pytest.mark.parametrize("ekf", [False, True])
def test_locate_frames_round_trip(rendered, tmp_path, capsys, ekf):
    from omniloc.cli import main

    out, plot = tmp_path / "traj.csv", tmp_path / "traj.png"
    argv = ["locate", "--frames", str(rendered), "--out", str(out), "--plot", str(plot)] + (["--ekf"] if ekf else [])
    assert main(argv) == 0
    assert "4 with a fix" in capsys.readouterr().out
    rows = _read_traj(out)
    assert len(rows) == len(PATH)
    for row, (t, x, y, th) in zip(rows, PATH):
        assert float(row[0]) == pytest.approx(t)
        assert abs(float(row[1]) - x) < 0.01 and abs(float(row[2]) - y) < 0.01 and abs(float(row[3]) - th) < 0.01
        assert row[7] == "1" and len(row[8].split()) >= 3 and 0 < float(row[4]) < 0.01
    assert plot.read_bytes().startswith(b"\x89PNG")
    # the trajectory renders again: its first four columns are a path
    assert main(["render", "--path", str(out), "--out", str(tmp_path / "again")]) == 0
    assert len(open_sequence(tmp_path / "again")) == len(PATH)


def test_locate_frames_keeps_going_past_a_bad_frame(rendered, tmp_path, capsys):
    import shutil

    from omniloc.cli import main

    seq = tmp_path / "seq"
    shutil.copytree(rendered, seq)
    (seq / "rgb_000001.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    black = np.zeros((480, 640, 3), np.uint8)  # decodes, but no beacon: no fix
    write_frame(seq, 2, black, np.zeros((480, 640), np.float32))
    out = tmp_path / "traj.csv"
    assert main(["locate", "--frames", str(seq), "--out", str(out), "--json", str(tmp_path / "s.json")]) == 0
    rows = _read_traj(out)
    assert [r[7] for r in rows] == ["1", "0", "0", "1"]
    assert rows[1][1] == "nan" and rows[1][8] == ""
    import json

    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["frames"] == 4 and summary["fixes"] == 2 and summary["unreadable"] == 1
    assert "rgb_000001.png" in summary["first_problem"]


def test_locate_frames_exit_status(rendered, tmp_path, capsys):
    from omniloc.cli import main

    seq = tmp_path / "dark"
    seq.mkdir()
    write_camera_json(seq / "camera.json", open_sequence(rendered).camera)
    for i in range(2):
        write_frame(seq, i, np.zeros((480, 640, 3), np.uint8), np.zeros((480, 640), np.float32))
    assert main(["locate", "--frames", str(seq), "--out", str(tmp_path / "t.csv")]) == 1  # no frame gave a fix
    assert (tmp_path / "t.csv").exists()
    capsys.readouterr()
    (seq / "depth_000001.png").unlink()
    assert main(["locate", "--frames", str(seq)]) == 2  # a bad folder
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "frame 1 has no depth" in err
    assert main(["locate", "--frames", str(tmp_path / "none")]) == 2
    assert main(["locate", "--frames", str(rendered), "--out", str(tmp_path / "no" / "t.csv")]) == 2
    assert main(["locate", "--frames", str(rendered), "--rgb", "x.png"]) == 2
    assert main(["locate", "--rgb", "x.png"]) == 2  # one frame needs --depth and --camera


@pytest.mark.parametrize(
    "text, match",
    [
        ("x,y\n0,0\n", "header must start"),
        ("t_s,x_m,y_m,theta_rad\n", "no poses"),
        ("t_s,x_m,y_m,theta_rad\n0,0,0\n", "line 2: expected at least 4"),
        ("t_s,x_m,y_m,theta_rad\n0,0,0,nan\n", "line 2: theta_rad must be a finite"),
        ("t_s,x_m,y_m,theta_rad\n0,0,0,0\n0,0,0,0\n", "line 3: t_s must increase"),
        ("t_s,x_m,y_m,theta_rad\n0,100,0,0\n", "outside"),
    ],
)
def test_render_path_bad_file(tmp_path, capsys, text, match):
    from omniloc.cli import main

    (tmp_path / "p.csv").write_text(text)
    assert main(["render", "--path", str(tmp_path / "p.csv"), "--out", str(tmp_path / "seq")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err
    assert not (tmp_path / "seq").exists()


def test_render_path_checks_every_pose_before_writing(tmp_path, capsys):
    """A pose on a wall (the camera not strictly inside the room) is refused before any frame is written,
    naming the file, the line and the pose; the same --out then takes a good path."""
    from omniloc.cli import main

    (tmp_path / "wall.csv").write_text("t_s,x_m,y_m,theta_rad\n0,0,0,0\n0.1,1,0,0\n0.2,2,0,0\n0.3,4,1.5,0\n0.4,3,0,0\n")
    out = tmp_path / "seq"
    assert main(["render", "--path", str(tmp_path / "wall.csv"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--path: {tmp_path / 'wall.csv'}, line 5" in err and "(4, 1.5)" in err
    assert "strictly inside" in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["wall.csv"]
    out.mkdir()  # an existing empty --out is kept empty too
    assert main(["render", "--path", str(tmp_path / "wall.csv"), "--out", str(out)]) == 2
    assert not any(out.iterdir())
    (tmp_path / "ok.csv").write_text("t_s,x_m,y_m,theta_rad\n0,0,0,0\n0.1,1,0,0\n")
    assert main(["render", "--path", str(tmp_path / "ok.csv"), "--out", str(out)]) == 0
    assert len(open_sequence(out)) == 2 and sorted(p.name for p in out.iterdir())[0] == "camera.json"


@pytest.mark.parametrize("exists", [False, True])
def test_render_path_leaves_no_partial_sequence(tmp_path, capsys, monkeypatch, exists):
    """A frame that fails midway leaves --out as it was: the frames go to a staging folder first."""
    import omniloc.render
    from omniloc.cli import main

    real, calls = omniloc.render.render, []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("boom")
        return real(*args, **kwargs)

    monkeypatch.setattr(omniloc.render, "render", failing)
    (tmp_path / "p.csv").write_text("t_s,x_m,y_m,theta_rad\n" + "".join(f"{i / 10},{i / 10},0,0\n" for i in range(4)))
    out = tmp_path / "seq"
    if exists:
        out.mkdir()
    assert main(["render", "--path", str(tmp_path / "p.csv"), "--out", str(out)]) == 3
    assert len(calls) == 3 and "boom" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.csv"] + (["seq"] if exists else [])
    assert not exists or not any(out.iterdir())


def test_render_path_options(rendered, tmp_path, capsys):
    """--velocity and --time are for one frame: refused with --path (as --preview); --render-distortion is honoured."""
    import shutil

    from omniloc.cli import main

    path = tmp_path / "p.csv"
    shutil.copy(rendered.parent / "path.csv", path)
    for argv, option in ((["--velocity", "1,0,0"], "--velocity"), (["--time", "5"], "--time"),
                         (["--preview", str(tmp_path / "p.png")], "--preview")):
        assert main(["render", "--path", str(path), "--out", str(tmp_path / "x"), *argv]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"omniloc render: error: {option}: only for one frame")
        assert not (tmp_path / "x").exists()
    lens = tmp_path / "lens"
    assert main(["render", "--path", str(path), "--out", str(lens), "--render-distortion", "0.3,0,0,0,0"]) == 0
    assert (lens / "rgb_000001.png").read_bytes() != (rendered / "rgb_000001.png").read_bytes()
    assert (lens / "camera.json").read_text() == (rendered / "camera.json").read_text()  # the world's lens
    from omniloc.render import render
    from omniloc.world.model import default_world

    world = default_world()
    camera = Camera.from_params(world.camera).with_distortion((0.3, 0, 0, 0, 0))
    frame = render(world, PATH[1][1:], camera=camera, time_s=PATH[1][0])
    np.testing.assert_array_equal(open_sequence(lens).frame(1)[0], frame.rgb)
    assert main(["render", "--path", str(path), "--out", str(tmp_path / "y"), "--render-distortion", "1,2"]) == 2
    assert "--render-distortion" in capsys.readouterr().err


def test_render_path_refuses_a_folder_with_a_sequence(rendered, tmp_path, capsys):
    from omniloc.cli import main

    (tmp_path / "p.csv").write_text("t_s,x_m,y_m,theta_rad\n0,0,0,0\n")
    assert main(["render", "--path", str(tmp_path / "p.csv"), "--out", str(rendered)]) == 2
    assert "already holds a sequence" in capsys.readouterr().err


def test_locate_sequence_takes_the_world_mount_for_an_intrinsics_only_camera(rendered, tmp_path):
    """A camera.json with only the required keys: the Python API takes the world's mount, as `locate` does."""
    import json
    import shutil

    from omniloc.localize.track import locate_sequence
    from omniloc.world.model import default_world

    seq_dir = tmp_path / "intrinsics_only"
    shutil.copytree(rendered, seq_dir)
    full = json.loads((rendered / "camera.json").read_text())
    (seq_dir / "camera.json").write_text(json.dumps({k: full[k] for k in ("width", "height", "K")}))
    seq = open_sequence(seq_dir)
    assert not seq.camera.has_mount
    world = default_world()
    traj = locate_sequence(seq, world)
    assert traj.ok.all()
    np.testing.assert_array_equal(traj.pose, locate_sequence(open_sequence(rendered), world).pose)
    with pytest.raises(InputTypeError, match="camera"):
        locate_sequence(seq, world, camera=object())
    with pytest.raises(InputTypeError, match="world"):
        locate_sequence(seq, object())


def test_locate_frames_camera_option_replaces_the_folders_camera_json(rendered, tmp_path, capsys):
    """--camera FILE with --frames: DIR/camera.json need not exist and is not read (its depth_scale neither)."""
    import json
    import shutil

    from omniloc.cli import main

    good = tmp_path / "good.json"
    shutil.copy(rendered / "camera.json", good)
    assert main(["locate", "--frames", str(rendered), "--out", str(tmp_path / "ref.csv")]) == 0
    ref = (tmp_path / "ref.csv").read_text()
    no_cam = tmp_path / "no_cam"
    shutil.copytree(rendered, no_cam)
    (no_cam / "camera.json").unlink()
    assert main(["locate", "--frames", str(no_cam), "--camera", str(good), "--out", str(tmp_path / "a.csv")]) == 0
    assert (tmp_path / "a.csv").read_text() == ref
    wrong = tmp_path / "wrong_scale"
    shutil.copytree(rendered, wrong)
    data = json.loads(good.read_text())
    data["depth_scale"] = 0.002
    (wrong / "camera.json").write_text(json.dumps(data))
    assert main(["locate", "--frames", str(wrong), "--camera", str(good), "--out", str(tmp_path / "b.csv")]) == 0
    assert (tmp_path / "b.csv").read_text() == ref
    capsys.readouterr()
    data = json.loads(good.read_text())
    data["width"], data["height"] = 320, 240
    small = tmp_path / "small.json"
    small.write_text(json.dumps(data))
    assert main(["locate", "--frames", str(no_cam), "--camera", str(small)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--camera" in err and "320 x 240" in err and "640 x 480" in err
