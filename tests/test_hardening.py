"""Hardening: every bad input is exit 2 and one line, bugs are exit 3, nothing is written before a
failure, work and memory are bounded, and the public API names the parameter of a bad argument.

Each case runs through the command line (``omniloc.cli.main([...])``, stderr from capsys) and,
where there is one, the API function behind it.
"""

from __future__ import annotations

import json
import struct
import warnings
import zlib

import numpy as np
import pytest

from omniloc.cli import build_parser, main
from omniloc.errors import InputError, InputTypeError
from omniloc.geometry.camera import Camera, intrinsics
from omniloc.io.files import ImageFileError, read_camera_json, read_depth, read_rgb, write_camera_json, write_depth, write_rgb
from omniloc.io.output import OutputPathError, atomic_path, check_output
from omniloc.validate import MAX_IMAGE_PIXELS, check_image_size, check_int, check_number
from omniloc.world.model import CameraParams, WorldError, default_world, load_world, world_to_toml

CAMERA = Camera.from_params(CameraParams(width=64, height=48, hfov_deg=60.0))


def _png_header(width: int, height: int) -> bytes:
    """A PNG whose header claims width x height (8-bit RGB); the data is a token few bytes."""

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")


@pytest.fixture
def frame(tmp_path):
    """A plain 64 x 48 frame: rgb.png, depth.npy, camera.json."""
    write_rgb(tmp_path / "rgb.png", np.zeros((48, 64, 3), np.uint8))
    write_depth(tmp_path / "depth.npy", np.full((48, 64), 3.9, np.float32))
    write_camera_json(tmp_path / "camera.json", CAMERA)
    return tmp_path


def _bad(capsys, argv, *needles, status=2):
    """Run the CLI, expect ``status`` and one stderr line holding every needle; return that line."""
    assert main([str(a) for a in argv]) == status
    captured = capsys.readouterr()
    err = captured.err
    assert err.count("\n") == 1, err
    assert "Traceback" not in err and "Warning" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


# --------------------------------------------------------------------------- exit status and messages


@pytest.mark.parametrize("size", [(30000, 30000), (10000, 9000), (20000, 10)])
def test_image_beyond_the_limit_is_exit_2(frame, capsys, size):
    (frame / "big.png").write_bytes(_png_header(*size))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the reader raises its own error, not Pillow's warning
        with pytest.raises(ImageFileError, match="big.png"):
            read_rgb(frame / "big.png")
    _bad(capsys, ["detect", "--rgb", frame / "big.png", "--camera", frame / "camera.json"], "big.png")


def test_4096_square_image_is_admitted():
    assert check_image_size(4096, 4096) == (4096, 4096)
    assert Camera.from_params(CameraParams(width=4096, height=4096)).width == 4096
    with pytest.raises(InputError, match="beyond the limit"):
        check_image_size(4097, 4096)


@pytest.mark.parametrize(
    "content, match",
    [
        (b"", "empty file"),
        (b"\x93NUMPY\x01\x00", "not a readable .npy"),  # header cut short
        (b"PK\x03\x04 not really a zip", "zip archive"),
        (b"hello, world", "not a .npy file"),
    ],
)
def test_broken_npy_depth_is_exit_2(frame, capsys, content, match):
    (frame / "d.npy").write_bytes(content)
    with pytest.raises(ImageFileError, match=match):
        read_depth(frame / "d.npy")
    _bad(capsys, ["detect", "--rgb", frame / "rgb.png", "--depth", frame / "d.npy", "--camera", frame / "camera.json"],
         "d.npy")


def test_npz_named_npy_is_exit_2(frame, capsys):
    with open(frame / "d.npy", "wb") as f:
        np.savez(f, depth=np.ones((48, 64), np.float32))
    _bad(capsys, ["locate", "--rgb", frame / "rgb.png", "--depth", frame / "d.npy", "--camera", frame / "camera.json"],
         "d.npy", "zip")


def test_npy_beyond_the_limit_is_refused_from_its_header(tmp_path):
    path = tmp_path / "huge.npy"
    with open(path, "wb") as f:  # a header claiming 100000 x 100000 float32, no data
        np.lib.format.write_array_header_1_0(f, {"descr": "<f4", "fortran_order": False, "shape": (100000, 100000)})
    with pytest.raises(ImageFileError, match="beyond the limit"):
        read_depth(path)


@pytest.mark.parametrize("digits", [400, 5000])
def test_huge_integer_in_camera_json(frame, capsys, digits):
    text = (frame / "camera.json").read_text().replace('"width": 64', '"width": ' + "9" * digits)
    (frame / "cam.json").write_text(text)
    with pytest.raises(ImageFileError, match="cam.json"):
        read_camera_json(frame / "cam.json")
    _bad(capsys, ["detect", "--rgb", frame / "rgb.png", "--camera", frame / "cam.json"], "cam.json", "digits")


@pytest.mark.parametrize("digits", [400, 5000])
@pytest.mark.parametrize("key", ["length", "width"])
def test_huge_integer_in_world_file(tmp_path, capsys, digits, key):
    text = world_to_toml(default_world())
    line = next(ln for ln in text.splitlines() if ln.startswith(f"{key} = "))
    (tmp_path / "w.toml").write_text(text.replace(line, f"{key} = {'9' * digits}", 1))
    with pytest.raises(WorldError, match="w.toml"):
        load_world(tmp_path / "w.toml")
    _bad(capsys, ["world", "--check", tmp_path / "w.toml"], "w.toml")


def test_tiny_focal_length_is_exit_2(frame, capsys):
    data = json.loads((frame / "camera.json").read_text())
    data["K"][0][0] = data["K"][1][1] = 1e-300
    (frame / "cam.json").write_text(json.dumps(data))
    for command in (["detect"], ["locate", "--depth", frame / "depth.npy"]):
        _bad(capsys, [*command, "--rgb", frame / "rgb.png", "--camera", frame / "cam.json"], "cam.json", "fx")
    with pytest.raises(InputError, match="focal lengths"):
        Camera(64, 48, [[1e-300, 0, 32], [0, 1e-300, 24], [0, 0, 1]], np.eye(4))


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["render", "--seed=-1", "--pose", "0,0,0", "--out", "{tmp}/r"], ["--seed", "-1"]),
        (["render", "--seed", "x", "--pose", "0,0,0", "--out", "{tmp}/r"], ["--seed", "'x'"]),
        (["world", "--margin", "nan"], ["--margin", "nan"]),
        (["world", "--margin=-1"], ["--margin", "-1"]),
        (["world", "--step", "inf"], ["--step", "inf"]),
        (["world", "--step", "0"], ["--step", "0"]),
        (["world", "--headings", "100000000"], ["--headings", "100000000"]),
        (["world", "--headings", "2.5"], ["--headings", "2.5"]),
        (["evaluate", "--scheduler", "not a url"], ["--scheduler", "not a url"]),
        (["evaluate", "--headings", "100000000"], ["--headings"]),
        (["evaluate", "--margin=-1"], ["--margin", "-1"]),
        (["evaluate", "--grid", "inf"], ["--grid", "inf"]),
        (["evaluate", "--grid", "0.00001"], ["--grid", "poses is beyond the limit"]),
        (["evaluate", "--workers", "0"], ["--workers", "0"]),
        (["sweep", "image-size", "100000x100000"], ["image-size", "100000"]),
        (["sweep", "image-size", "1" + "0" * 400 + "x480"], ["image-size"]),
        (["sweep", "hfov", "abc"], ["hfov", "abc"]),
        (["simulate", "--target", "1,0,0", "--seed=-3"], ["--seed", "-3"]),
        (["layout", "--room", "4,3,3", "--out", "{tmp}/w.toml", "--margin", "nan"], ["--margin", "nan"]),
        (["layout", "--room", "4,3,3", "--out", "{tmp}/w.toml", "--min-spread=-1"], ["--min-spread", "-1"]),
        (["locate", "--frames", "{tmp}/none"], ["none", "no such directory"]),
    ],
)
def test_options_are_named_with_their_value(tmp_path, capsys, argv, needles):
    _bad(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv], *needles)


def test_sweep_file_values_name_the_file_and_key(tmp_path, capsys):
    for table, key in (("grid = -1", "evaluate.grid"), ("headings = 100000000", "evaluate.headings"),
                       ("margin = nan", "evaluate.margin"), ("seed = -1", "evaluate.seed")):
        (tmp_path / "s.toml").write_text(f'param = "hfov"\nvalues = [60]\n[evaluate]\n{table}\n')
        _bad(capsys, ["sweep", tmp_path / "s.toml"], "s.toml", key)


def test_no_arguments_prints_usage_and_one_line(capsys):
    assert main([]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert lines[0].startswith("usage: omniloc")
    assert lines[-1].startswith("omniloc: error:") and "subcommand" in lines[-1]


def test_a_bug_is_exit_3_and_names_debug(monkeypatch, capsys):
    from omniloc.cli import world_cmd

    def broken(args):
        return {}["no such key"]

    monkeypatch.setattr(world_cmd, "run", broken)
    err = _bad(capsys, ["world"], "internal error", "--debug", "KeyError", status=3)
    assert err.startswith("omniloc world:")
    assert main(["--debug", "world"]) == 3
    assert "Traceback" in capsys.readouterr().err


def test_warnings_never_reach_the_user(monkeypatch, capsys):
    from omniloc.cli import world_cmd

    def noisy(args):
        warnings.warn("something minor", RuntimeWarning)
        np.float64(1.0) / np.float64(0.0)
        print("done")
        return 0

    monkeypatch.setattr(world_cmd, "run", noisy)
    assert main(["world"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == "done\n"


@pytest.mark.parametrize("command", ["simulate", "evaluate", "sweep"])
def test_commands_that_report_accuracy_default_to_realistic_noise(command):
    argv = {"simulate": ["simulate", "--target", "1,0,0"], "evaluate": ["evaluate"], "sweep": ["sweep", "hfov", "60"]}
    args = build_parser(only=command).parse_args(argv[command])
    assert args.noise == "realistic"


# --------------------------------------------------------------------------- nothing written before a failure


def _files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


def test_render_preview_into_a_missing_directory_writes_nothing(tmp_path, capsys):
    _bad(capsys, ["render", "--pose", "0,0,0", "--out", tmp_path / "frame", "--preview", tmp_path / "no" / "p.png"],
         "--preview", "does not exist")
    assert _files(tmp_path) == []


def test_render_out_needs_an_existing_parent(tmp_path, capsys):
    _bad(capsys, ["render", "--pose", "0,0,0", "--out", tmp_path / "a" / "b"], "--out", "does not exist")
    assert _files(tmp_path) == []


def test_detect_overlay_with_a_bad_json_path_writes_nothing(frame, capsys):
    before = _files(frame)
    _bad(capsys, ["detect", "--rgb", frame / "rgb.png", "--camera", frame / "camera.json",
                  "--overlay", frame / "o.png", "--json", frame / "no" / "d.json"], "--json", "does not exist")
    assert _files(frame) == before


def test_simulate_json_with_a_bad_log_writes_nothing(tmp_path, capsys):
    _bad(capsys, ["simulate", "--target", "1,0,0", "--json", tmp_path / "r.json", "--log", tmp_path / "no" / "l.csv"],
         "--log")
    _bad(capsys, ["simulate", "--target", "1,0,0", "--json", tmp_path / "r.json", "--log", tmp_path / "l.txt"],
         "--log", ".csv")
    assert _files(tmp_path) == []


def test_layout_plot_into_a_missing_directory_writes_nothing(tmp_path, capsys):
    _bad(capsys, ["layout", "--room", "4,3,3", "--out", tmp_path / "w.toml", "--plot", tmp_path / "no" / "p.png"],
         "--plot")
    assert _files(tmp_path) == []


def test_two_outputs_on_one_file(tmp_path, capsys):
    _bad(capsys, ["simulate", "--target", "1,0,0", "--json", tmp_path / "x.png", "--plot", tmp_path / "x.png"],
         "--plot", "--json")


def test_an_output_on_an_input_file_is_refused(frame, tmp_path, capsys):
    """An output path that is one of the command's inputs (same path, another spelling, a link) is exit 2
    naming both options, and the input is left as it was."""
    import shutil

    inputs = ("rgb.png", "depth.npy", "camera.json")  # the frame fixture's files (in tmp_path)
    before = {f: (frame / f).read_bytes() for f in inputs}
    one = ["--rgb", frame / "rgb.png", "--depth", frame / "depth.npy", "--camera", frame / "camera.json"]
    _bad(capsys, ["locate", *one, "--json", frame / "rgb.png"], "--json", "--rgb", "rgb.png", "overwrite")
    _bad(capsys, ["locate", *one, "--json", f"{frame}/../{frame.name}/camera.json"], "--json", "--camera")
    (tmp_path / "link.json").symlink_to(frame / "depth.npy")
    _bad(capsys, ["locate", *one, "--json", tmp_path / "link.json"], "--json", "--depth")
    _bad(capsys, ["detect", *one, "--overlay", frame / "rgb.png"], "--overlay", "--rgb")
    _bad(capsys, ["detect", *one, "--json", frame / "camera.json"], "--json", "--camera")
    world = tmp_path / "w.toml"
    world.write_text(world_to_toml(default_world()))
    _bad(capsys, ["world", "--check", world, "--json", world], "--json", "--check")
    seq = tmp_path / "seq"
    seq.mkdir()
    for i in range(2):
        shutil.copy(frame / "rgb.png", seq / f"rgb_00000{i}.png")
        shutil.copy(frame / "depth.npy", seq / f"depth_00000{i}.npy")
    shutil.copy(frame / "camera.json", seq / "camera.json")
    (seq / "times.csv").write_text("frame,t_s\n0,0\n1,0.1\n")
    seq_before = {f.name: f.read_bytes() for f in seq.iterdir()}
    _bad(capsys, ["locate", "--frames", seq, "--out", seq / "times.csv"], "--out", "--frames", "times.csv")
    _bad(capsys, ["locate", "--frames", seq, "--plot", seq / "rgb_000001.png"], "--plot", "--frames")
    _bad(capsys, ["locate", "--frames", seq, "--json", seq / "camera.json"], "--json", "--frames")
    _bad(capsys, ["locate", "--frames", seq, "--camera", frame / "camera.json", "--json", frame / "camera.json"],
         "--json", "--camera")
    _bad(capsys, ["survey", "--frames", seq, "--world", world, "--out", world], "--out", "--world")
    _bad(capsys, ["survey", "--frames", seq, "--world", world, "--out", tmp_path / "s.toml",
                  "--json", seq / "depth_000000.npy"], "--json", "--frames")
    assert not (tmp_path / "s.toml").exists()
    _bad(capsys, ["render", "--pose", "0,0,0", "--out", seq, "--world", seq / "camera.json"], "--out", "--world")
    assert {f: (frame / f).read_bytes() for f in inputs} == before
    assert {f.name: f.read_bytes() for f in seq.iterdir()} == seq_before
    assert world.read_text() == world_to_toml(default_world())


def test_output_path_checks(tmp_path):
    assert check_output(tmp_path / "a.png", "--plot", (".png",)) == tmp_path / "a.png"
    with pytest.raises(OutputPathError, match="--plot: expected a .png"):
        check_output(tmp_path / "a.jpg", "--plot", (".png",))
    with pytest.raises(OutputPathError, match="is a directory"):
        check_output(tmp_path, "--json")
    with pytest.raises(OutputPathError, match="does not exist"):
        check_output(tmp_path / "x" / "a.json", "--json")
    assert not (tmp_path / "x").exists()
    with pytest.raises(InputTypeError):
        check_output(3, "--json")


def test_atomic_write_leaves_the_old_file_on_failure(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old" and _files(tmp_path) == ["out.json"]
    with atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".json"
        tmp.write_text("new")
    assert target.read_text() == "new" and _files(tmp_path) == ["out.json"]


def test_image_writers_are_atomic(tmp_path):
    write_rgb(tmp_path / "a.png", np.zeros((4, 5, 3), np.uint8))
    write_depth(tmp_path / "d.png", np.ones((4, 5)))
    write_depth(tmp_path / "d.npy", np.ones((4, 5)))
    assert _files(tmp_path) == ["a.png", "d.npy", "d.png"]
    with pytest.raises(OutputPathError):
        write_rgb(tmp_path / "no" / "a.png", np.zeros((4, 5, 3), np.uint8))


# --------------------------------------------------------------------------- bounded work and memory


def test_world_camera_beyond_the_image_limit(tmp_path, capsys):
    text = world_to_toml(default_world()) + "\n"
    world = text.replace("[camera]\nwidth = 640\nheight = 480", "[camera]\nwidth = 100000\nheight = 100000")
    assert world != text
    (tmp_path / "w.toml").write_text(world)
    with pytest.raises(WorldError, match="beyond the limit"):
        load_world(tmp_path / "w.toml")
    _bad(capsys, ["world", "--check", tmp_path / "w.toml"], "w.toml", "100000 x 100000")


def test_grid_poses_are_bounded(capsys):
    _bad(capsys, ["world", "--step", "0.001"], "beyond the limit")


# --------------------------------------------------------------------------- API


@pytest.mark.parametrize("value, error", [(None, InputTypeError), (3, InputTypeError), (b"/no/such/world.toml", WorldError)])
def test_load_world_argument(value, error):
    with pytest.raises(error, match="path|world file"):
        load_world(value)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"depth_scale": "mm"}, InputTypeError, "depth_scale"),
        ({"width": "640"}, InputTypeError, "width"),
        ({"width": 640.7}, InputTypeError, "width"),
        ({"width": 640.0}, InputTypeError, "width"),
        ({"width": True}, InputTypeError, "width"),
        ({"width": 0}, InputError, "width"),
        ({"width": 100000, "height": 100000}, InputError, "beyond the limit"),
        ({"depth_scale": float("nan")}, InputError, "depth_scale"),
    ],
)
def test_camera_arguments(kwargs, error, match):
    base = {"width": 640, "height": 480, "K": intrinsics(640, 480, 60), "T_robot_camera": np.eye(4)}
    with pytest.raises(error, match=match):
        Camera(**{**base, **kwargs})


def test_camera_takes_numpy_integers():
    cam = Camera(np.int64(640), np.int32(480), intrinsics(640, 480, 60), np.eye(4), np.float32(0.001))
    assert type(cam.width) is int and cam.width == 640


def test_eval_config_arguments():
    from omniloc.sim.evaluate import EvalConfig

    with pytest.raises(InputTypeError, match="margin"):
        EvalConfig(margin="x")
    with pytest.raises(InputTypeError, match="headings"):
        EvalConfig(headings=8.5)
    with pytest.raises(InputError, match="headings"):
        EvalConfig(headings=100_000_000)
    assert EvalConfig(step=np.float32(0.5), headings=np.int64(4)).headings == 4


def test_layout_config_arguments():
    from omniloc.world.layout import LayoutConfig

    with pytest.raises(InputTypeError, match="iterations"):
        LayoutConfig(iterations="x")
    with pytest.raises(InputError, match="margin"):
        LayoutConfig(margin=float("nan"))
    assert LayoutConfig(iterations=np.int64(5)).iterations == 5


def test_estimate_pose_arguments():
    from omniloc.localize.estimate import estimate_pose

    world = default_world()
    camera = Camera.from_params(world.camera)
    with pytest.raises(InputTypeError, match="detections"):
        estimate_pose(["x"], world, camera)
    with pytest.raises(InputTypeError, match="detections"):
        estimate_pose(3, world, camera)
    with pytest.raises(InputTypeError, match="world"):
        estimate_pose([], "world.toml", camera)
    assert not estimate_pose([], world, camera).ok  # no detections: no fix, not an error


def test_detect_arguments():
    from omniloc.vision.detect import detect

    rgb = np.zeros((48, 64, 3), np.uint8)
    with pytest.raises(InputError, match="depth"):
        detect(rgb, np.full((48, 64), -1.0, np.float32), CAMERA.K)
    assert detect(rgb, None, CAMERA.K, ceiling_distance_m=np.float32(3.9)) == []
    with pytest.raises(InputError, match="ceiling_distance_m"):
        detect(rgb, None, CAMERA.K, ceiling_distance_m=np.float64(-1.0))


@pytest.mark.parametrize("value", [1e-300, 1e-4, 2e4, 1e300])
def test_detect_ceiling_distance_has_a_physical_range(value):
    """1e-300 m gave range_m = 0.0 (which estimate_pose refuses), 1e300 m an OverflowError out of detect:
    the assumed ceiling is 1 mm to 10 km away (omniloc.validate.CEILING_DISTANCE_RANGE_M), else InputError."""
    from omniloc.localize.estimate import estimate_pose
    from omniloc.render import render
    from omniloc.validate import CEILING_DISTANCE_RANGE_M
    from omniloc.vision.detect import DetectOptions, detect
    from omniloc.vision.measure import flat_ceiling

    world = default_world()
    camera = Camera.from_params(world.camera)
    rgb = render(world, (1.2, 0.4, 0.5)).rgb
    for call in (lambda: detect(rgb, None, camera.K, ceiling_distance_m=value),
                 lambda: DetectOptions(ceiling_distance_m=value), lambda: flat_ceiling(value)):
        with pytest.raises(InputError, match=r"ceiling_distance_m: .*must be in \[0.001, 10000\] m, got"):
            call()
    for edge in CEILING_DISTANCE_RANGE_M:  # the ends are allowed, and give ranges estimate_pose takes
        dets = detect(rgb, None, camera.K, ceiling_distance_m=edge)
        assert dets and all(0 < d.range_m < 1e9 for d in dets)
        estimate_pose(dets, world, camera)
    with pytest.raises(InputTypeError, match="ceiling_distance_m: expected a number"):
        detect(rgb, None, camera.K, ceiling_distance_m="3.9")


@pytest.mark.parametrize("scale", [1e200, 1e-200, 1e-5, 1.0, 1e5])
def test_trilateration_at_any_scale(scale):
    from omniloc.localize.trilateration import flatness, multilaterate, trilaterate

    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]]) * scale  # a right triangle
    d = np.array([5**0.5, 13**0.5, 2**0.5]) * scale
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert flatness(anchors) == pytest.approx(0.48)
        np.testing.assert_allclose(trilaterate(anchors, d) / scale, [1.0, 2.0], rtol=1e-9)
        np.testing.assert_allclose(multilaterate(anchors, d) / scale, [1.0, 2.0], rtol=1e-7)


def test_shared_checks():
    assert check_int("n", np.int16(3)) == 3
    for bad in ("3", 3.0, True, None):
        with pytest.raises(InputTypeError, match="n:"):
            check_int("n", bad)
    assert check_number("x", np.float32(0.5)) == 0.5
    with pytest.raises(InputError, match="too large"):
        check_number("x", 10**400)
    with pytest.raises(InputError, match="x: expected a finite"):
        check_number("x", float("inf"))
    assert MAX_IMAGE_PIXELS >= 4096 * 4096


@pytest.mark.parametrize("value, text", [("0", "must be in [0.001, 10000] m, got 0.0"), ("abc", "expected a number, got 'abc'"),
                                         ("nan", "finite")])
def test_detect_ceiling_distance_option_says_what_is_allowed(capsys, value, text):
    # argparse names the type function of any other error ("invalid _positive_float value")
    assert main(["detect", "--ceiling-distance", value, "--rgb", "x.png", "--camera", "c.json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--ceiling-distance" in err and text in err and "invalid" not in err
