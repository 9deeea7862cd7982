"""Tests of omniloc.imageio: round trips, files from other tools, clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from PIL import Image

from omniloc.io.files import (
    ImageFileError,
    read_camera_json,
    read_depth,
    read_frame_files,
    read_rgb,
    write_camera_json,
    write_depth,
    write_rgb,
)
from omniloc.render import Camera
from omniloc.world.model import CameraParams

GEN = np.random.default_rng(3)
RGB = GEN.integers(0, 256, (6, 9, 3), dtype=np.uint8)
DEPTH = GEN.uniform(0.2, 6.0, (6, 9)).astype(np.float32)
CAMERA = Camera.from_params(CameraParams(width=9, height=6, hfov_deg=60.0))


# --------------------------------------------------------------------------- RGB


def test_rgb_round_trip(tmp_path):
    write_rgb(tmp_path / "rgb.png", RGB)
    back = read_rgb(tmp_path / "rgb.png")
    assert back.dtype == np.uint8 and back.shape == RGB.shape and back.flags.c_contiguous
    np.testing.assert_array_equal(back, RGB)


@pytest.mark.parametrize("mode", ["RGBA", "L", "P", "LA"])
def test_rgb_reader_converts_other_png_modes(tmp_path, mode):
    im = Image.fromarray(RGB).convert(mode)
    im.save(tmp_path / "x.png")
    back = read_rgb(tmp_path / "x.png")
    assert back.shape == RGB.shape and back.dtype == np.uint8
    np.testing.assert_array_equal(back, np.asarray(im.convert("RGB")))
    if mode == "RGBA":
        np.testing.assert_array_equal(back, RGB)


def _write_png_16bit_rgb(path, rgb16):
    """A 48-bit RGB PNG written by hand (Pillow cannot write one)."""
    import struct
    import zlib

    h, w, _ = rgb16.shape
    raw = b"".join(b"\x00" + rgb16[v].astype(">u2").tobytes() for v in range(h))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def test_rgb_reader_rejects_16_bit(tmp_path):
    _write_png_16bit_rgb(tmp_path / "deep.png", RGB.astype(np.uint16) * 257)
    with pytest.raises(ImageFileError, match=r"deep\.png.*16-bit colour"):
        read_rgb(tmp_path / "deep.png")
    write_depth(tmp_path / "depth.png", DEPTH)
    with pytest.raises(ImageFileError, match=r"depth\.png.*16-bit grey"):
        read_rgb(tmp_path / "depth.png")


def test_rgb_errors(tmp_path):
    with pytest.raises(ImageFileError, match=r"missing\.png: no such file"):
        read_rgb(tmp_path / "missing.png")
    (tmp_path / "junk.png").write_bytes(b"not an image at all")
    with pytest.raises(ImageFileError, match="junk.png"):
        read_rgb(tmp_path / "junk.png")
    (tmp_path / "cut.png").write_bytes((lambda p: (write_rgb(p, RGB), p.read_bytes()[:60])[1])(tmp_path / "full.png"))
    with pytest.raises(ImageFileError, match="cut.png"):
        read_rgb(tmp_path / "cut.png")
    with pytest.raises(ImageFileError, match="H x W x 3"):
        write_rgb(tmp_path / "a.png", RGB[..., 0])
    with pytest.raises(ImageFileError, match="uint8"):
        write_rgb(tmp_path / "a.png", RGB.astype(float))
    with pytest.raises(ImageFileError, match=".png"):
        write_rgb(tmp_path / "a.jpg", RGB)
    assert issubclass(ImageFileError, ValueError)


# --------------------------------------------------------------------------- depth


def test_depth_png_round_trip_in_millimetres(tmp_path):
    d = DEPTH.copy()
    d[0, 0] = 0.0
    d[1, 1] = np.nan
    write_depth(tmp_path / "depth.png", d)
    with Image.open(tmp_path / "depth.png") as im:
        assert im.mode.startswith("I;16")
        units = np.asarray(im)
    assert units[0, 0] == 0 and units[1, 1] == 0
    assert units[2, 2] == round(float(d[2, 2]) * 1000)
    back = read_depth(tmp_path / "depth.png")
    assert back.dtype == np.float32 and back.shape == d.shape
    ok = np.isfinite(d)
    assert np.abs(back[ok] - d[ok]).max() <= 0.0005 + 1e-6
    assert back[1, 1] == 0.0


def test_depth_png_with_other_scale(tmp_path):
    write_depth(tmp_path / "d.png", DEPTH, depth_scale=0.0001)
    back = read_depth(tmp_path / "d.png", depth_scale=0.0001)
    assert np.abs(back - DEPTH).max() <= 0.00005 + 1e-6


def test_depth_npy_round_trip(tmp_path):
    write_depth(tmp_path / "depth.npy", DEPTH)
    np.testing.assert_array_equal(read_depth(tmp_path / "depth.npy"), DEPTH)
    np.save(tmp_path / "units.npy", np.array([[0, 1500], [65535, 7]], dtype=np.uint16))
    np.testing.assert_allclose(read_depth(tmp_path / "units.npy"), [[0, 1.5], [65.535, 0.007]], rtol=1e-6)
    np.save(tmp_path / "nan.npy", np.array([[np.nan, 1.0]]))
    np.testing.assert_array_equal(read_depth(tmp_path / "nan.npy"), [[0.0, 1.0]])


@settings(max_examples=25)
@given(arrays(np.uint16, st.tuples(st.integers(1, 12), st.integers(1, 12))))
def test_depth_png_units_round_trip_exactly(tmp_path_factory, units):
    path = tmp_path_factory.mktemp("d") / "depth.png"
    write_depth(path, units.astype(np.float64) * 0.001)
    back = read_depth(path)
    np.testing.assert_array_equal(np.rint(back.astype(np.float64) / 0.001).astype(np.uint16), units)


def test_depth_errors(tmp_path):
    Image.fromarray((DEPTH * 40).astype(np.uint8)).save(tmp_path / "eight.png")
    with pytest.raises(ImageFileError, match=r"eight\.png: 8-bit PNG; a depth PNG must be 16-bit"):
        read_depth(tmp_path / "eight.png")
    write_rgb(tmp_path / "rgb.png", RGB)
    with pytest.raises(ImageFileError, match=r"rgb\.png.*single-channel"):
        read_depth(tmp_path / "rgb.png")
    np.save(tmp_path / "three.npy", np.zeros((2, 3, 3), np.float32))
    with pytest.raises(ImageFileError, match=r"three\.npy.*H x W"):
        read_depth(tmp_path / "three.npy")
    np.save(tmp_path / "ints.npy", np.zeros((2, 3), np.int32))
    with pytest.raises(ImageFileError, match="dtype int32"):
        read_depth(tmp_path / "ints.npy")
    np.save(tmp_path / "neg.npy", -np.ones((2, 3), np.float32))
    with pytest.raises(ImageFileError, match=">= 0"):
        read_depth(tmp_path / "neg.npy")
    with pytest.raises(ImageFileError, match="no such file"):
        read_depth(tmp_path / "none.npy")
    (tmp_path / "d.txt").write_text("1 2 3")
    with pytest.raises(ImageFileError, match=r"d\.txt"):
        read_depth(tmp_path / "d.txt")
    with pytest.raises(ImageFileError, match="does not fit a 16-bit PNG"):
        write_depth(tmp_path / "far.png", np.full((2, 2), 70.0))
    with pytest.raises(ImageFileError, match=">= 0"):
        write_depth(tmp_path / "neg.png", -np.ones((2, 2)))
    with pytest.raises(ImageFileError, match=r"\.png.*\.npy"):
        write_depth(tmp_path / "d.tif", DEPTH)
    with pytest.raises(ImageFileError, match="H x W"):
        write_depth(tmp_path / "d.npy", DEPTH[0])


# --------------------------------------------------------------------------- camera.json


def test_camera_json_round_trip(tmp_path):
    T = CAMERA.T_world_camera((1.0, -0.5, 0.3))
    write_camera_json(tmp_path / "camera.json", CAMERA, T)
    data = json.loads((tmp_path / "camera.json").read_text())
    assert set(data) == {"width", "height", "K", "depth_scale", "distortion", "T_robot_camera", "T_world_camera"}
    cam, T_back = read_camera_json(tmp_path / "camera.json")
    assert (cam.width, cam.height, cam.depth_scale) == (9, 6, 0.001)
    np.testing.assert_array_equal(cam.K, CAMERA.K)
    np.testing.assert_array_equal(cam.T_robot_camera, CAMERA.T_robot_camera)
    np.testing.assert_array_equal(T_back, T)
    write_camera_json(tmp_path / "c2.json", CAMERA)
    assert "T_world_camera" not in json.loads((tmp_path / "c2.json").read_text())
    assert read_camera_json(tmp_path / "c2.json")[1] is None


def _camera_dict():
    return {"width": 9, "height": 6, "K": CAMERA.K.tolist(), "T_robot_camera": CAMERA.T_robot_camera.tolist()}


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.pop("K"), "missing key 'K'"),
        (lambda d: d.update(lens="fisheye"), "unknown key 'lens'"),
        (lambda d: d.update(K=[[1, 0], [0, 1]]), "K must be a finite 3 x 3"),
        (lambda d: d.update(width=0), "width must be a positive integer"),
        (lambda d: d.update(depth_scale=-1), "depth_scale"),
        (lambda d: d.update(T_robot_camera=np.diag([1.0, 1.0, -1.0, 1.0]).tolist()), "rotation"),
        (lambda d: d.update(distortion=[0.1, 0.0]), "distortion: expected 5 numbers"),
        (lambda d: d.update(distortion=[0.1, 0.0, 0.0, 0.0, "x"]), "distortion: k3 must be a number"),
        (lambda d: d.update(distortion="none"), "distortion: expected 5 numbers"),
    ],
)
def test_camera_json_errors(tmp_path, change, message):
    d = _camera_dict()
    change(d)
    (tmp_path / "camera.json").write_text(json.dumps(d))
    with pytest.raises(ImageFileError, match=message) as err:
        read_camera_json(tmp_path / "camera.json")
    assert "camera.json" in str(err.value)


def test_camera_json_distortion_round_trip(tmp_path):
    lens = (0.1, -0.2, 0.001, 0.001, 0.0)
    write_camera_json(tmp_path / "camera.json", CAMERA.with_distortion(lens))
    assert json.loads((tmp_path / "camera.json").read_text())["distortion"] == list(lens)
    assert read_camera_json(tmp_path / "camera.json")[0].distortion == lens


def test_camera_json_intrinsics_only(tmp_path):
    """What any calibrated camera gives: width, height, K (and optionally distortion); no mount."""
    d = {"width": 9, "height": 6, "K": CAMERA.K.tolist()}
    (tmp_path / "c.json").write_text(json.dumps(d))
    cam, T_wc = read_camera_json(tmp_path / "c.json")
    assert T_wc is None and cam.T_robot_camera is None and not cam.has_mount
    assert cam.distortion == (0.0,) * 5 and cam.depth_scale == 0.001
    # written back without a mount, read back the same
    write_camera_json(tmp_path / "back.json", cam)
    assert "T_robot_camera" not in json.loads((tmp_path / "back.json").read_text())
    assert not read_camera_json(tmp_path / "back.json")[0].has_mount
    d["distortion"] = [0.05, 0.0, 0.0, 0.0, 0.0]
    (tmp_path / "d.json").write_text(json.dumps(d))
    assert read_camera_json(tmp_path / "d.json")[0].distortion == (0.05, 0.0, 0.0, 0.0, 0.0)


def test_camera_json_default_depth_scale_and_bad_json(tmp_path):
    (tmp_path / "c.json").write_text(json.dumps(_camera_dict()))
    assert read_camera_json(tmp_path / "c.json")[0].depth_scale == 0.001
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ImageFileError, match=r"bad\.json: not valid JSON"):
        read_camera_json(tmp_path / "bad.json")


# --------------------------------------------------------------------------- a whole frame


def test_read_frame_files(tmp_path):
    write_rgb(tmp_path / "rgb.png", RGB)
    write_depth(tmp_path / "depth.png", DEPTH)
    write_camera_json(tmp_path / "camera.json", CAMERA)
    rgb, depth, cam = read_frame_files(tmp_path / "rgb.png", tmp_path / "depth.png", tmp_path / "camera.json")
    np.testing.assert_array_equal(rgb, RGB)
    assert np.abs(depth - DEPTH).max() <= 0.0005 + 1e-6
    assert cam.width == 9


def test_read_frame_files_uses_the_cameras_depth_scale(tmp_path):
    cam = Camera(9, 6, CAMERA.K, CAMERA.T_robot_camera, depth_scale=0.0001)
    write_rgb(tmp_path / "rgb.png", RGB)
    write_depth(tmp_path / "depth.png", DEPTH, depth_scale=0.0001)
    write_camera_json(tmp_path / "camera.json", cam)
    _, depth, _ = read_frame_files(tmp_path / "rgb.png", tmp_path / "depth.png", tmp_path / "camera.json")
    assert np.abs(depth - DEPTH).max() <= 0.00005 + 1e-6


def test_read_frame_files_size_mismatch(tmp_path):
    write_rgb(tmp_path / "rgb.png", RGB)
    write_depth(tmp_path / "small.png", DEPTH[:, :8])
    write_camera_json(tmp_path / "camera.json", CAMERA)
    with pytest.raises(ImageFileError, match=r"rgb\.png is 9 x 6 but .*small\.png is 8 x 6"):
        read_frame_files(tmp_path / "rgb.png", tmp_path / "small.png", tmp_path / "camera.json")
    other = Camera.from_params(CameraParams(width=10, height=6))
    write_camera_json(tmp_path / "other.json", other)
    write_depth(tmp_path / "depth.png", DEPTH)
    with pytest.raises(ImageFileError, match=r"other\.json says 10 x 6"):
        read_frame_files(tmp_path / "rgb.png", tmp_path / "depth.png", tmp_path / "other.json")
    with pytest.raises(ImageFileError, match="no such file"):
        read_frame_files(tmp_path / "rgb.png", tmp_path / "depth.png", tmp_path / "nope.json")
