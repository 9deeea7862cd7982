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
