"""Camera effects: white balance and exposure drift, motion blur, JPEG 4:2:0, stereo depth holes and flying pixels."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from omniloc.errors import InputError
from omniloc.render import render
from omniloc.render import effects
from omniloc.render.noise import HARSH, NONE, PROFILES, REALISTIC, NoiseProfile, noise_profile
from omniloc.world.model import Beacon, CameraParams, World, default_world

WORLD = default_world()
SMALL = World(room=WORLD.room, beacons=(Beacon("213", 0.0, 0.0),), camera=CameraParams(160, 120, 40.0, 0.10))
CLEANISH = NoiseProfile(name="gain only", gain=0.8)  # not exact, but no noise: effects alone


def test_profiles_by_name():
    assert set(PROFILES) == {"none", "realistic", "harsh"}
    assert noise_profile("harsh") is HARSH and HARSH.has_effects and not REALISTIC.has_effects
    assert not HARSH.is_exact and NONE.is_exact
    for name in ("wb_gain_sd", "exposure_sd", "exposure_time_s", "jpeg_quality", "depth_holes", "flying_pixels"):
        assert getattr(HARSH, name) > 0, name


@pytest.mark.parametrize("field, value, message", [
    ("jpeg_quality", 100, "jpeg_quality"), ("jpeg_quality", 7.5, "integer"), ("wb_gain_sd", -0.1, "wb_gain_sd"),
    ("depth_holes", 0.7, "depth_holes"), ("drift_time_s", 0.0, "drift_time_s"), ("flying_pixels", 2.0, "flying"),
    ("exposure_time_s", math.nan, "exposure_time_s"),
])
def test_bad_effect_parameters(field, value, message):
    with pytest.raises(InputError, match=message):
        NoiseProfile(**{field: value})


# --------------------------------------------------------------------------- white balance and exposure


def _ceiling_means(frame):
    """Mean (r, g, b) of the grey ceiling in the middle of the image (away from the beacon)."""
    return frame.rgb[5:25, 5:40].reshape(-1, 3).astype(float).mean(0)


def test_white_balance_and_exposure_statistics():
    """Per-channel log gains have the profile's sd, each channel its own, around the un-drifted colour."""
    profile = replace(CLEANISH, wb_gain_sd=0.12, exposure_sd=0.2)
    base = _ceiling_means(render(SMALL, (0.0, 0.0, 0.0), noise=CLEANISH, rng=np.random.default_rng(0)))
    rng = np.random.default_rng(1)
    logs = np.array([np.log(_ceiling_means(render(SMALL, (0.0, 0.0, 0.0), noise=profile, rng=rng)) / base)
                     for _ in range(200)])
    clipped = np.any(np.exp(logs) * base >= 254.5, axis=1)
    logs = logs[~clipped]
    # each channel: exposure and its own gain, sd sqrt(0.12^2 + 0.2^2) = 0.233; truncation by clipping lowers it
    sd = logs.std(axis=0)
    assert np.all((0.17 < sd) & (sd < 0.27)), sd
    # the channels share the exposure: correlation 0.2^2 / 0.233^2 = 0.74
    corr = np.corrcoef(logs.T)
    assert 0.55 < corr[0, 1] < 0.9 and 0.55 < corr[1, 2] < 0.9
    # the ratio of two channels is white balance alone: sd sqrt(2) * 0.12 = 0.17
    assert 0.13 < np.std(logs[:, 0] - logs[:, 2]) < 0.21


def test_drift_in_time_is_smooth_and_seeded():
    profile = replace(CLEANISH, wb_gain_sd=0.15, exposure_sd=0.3, drift_time_s=2.0, drift_seed=3)
    times = np.arange(0.0, 60.0, 0.1)
    path = np.array([[e, *g] for e, g in (effects.drift_gains(profile, None, t) for t in times)])
    again = np.array([[e, *g] for e, g in (effects.drift_gains(profile, None, t) for t in times)])
    np.testing.assert_array_equal(path, again)  # a function of (seed, time) only
    other = effects.drift_gains(replace(profile, drift_seed=4), None, 1.0)
    assert other != effects.drift_gains(profile, None, 1.0)
    logs = np.log(path)
    step = np.abs(np.diff(logs, axis=0)).mean(0)  # 1/30 s apart: tiny steps
    far = np.abs(logs[:-100] - logs[100:]).mean(0)  # 10 s apart: unrelated
    assert np.all(step < 0.2 * far)
    assert 0.15 < logs[:, 0].std() < 0.5  # exposure log-sd 0.3 over many correlation times
    # rendered frames at those times carry the gains
    f1 = render(SMALL, (0.0, 0.0, 0.0), noise=profile, rng=np.random.default_rng(0), time_s=5.0)
    f2 = render(SMALL, (0.0, 0.0, 0.0), noise=profile, rng=np.random.default_rng(9), time_s=5.0)
    np.testing.assert_array_equal(f1.rgb, f2.rgb)  # no noise in this profile: the time decides
    e, g = effects.drift_gains(profile, None, 5.0)
    base = _ceiling_means(render(SMALL, (0.0, 0.0, 0.0), noise=CLEANISH, rng=np.random.default_rng(0)))
    expected = np.minimum(base * e * np.array(g), 255)
    np.testing.assert_allclose(_ceiling_means(f1), expected, atol=1.0)


def test_bright_gains_saturate():
    profile = replace(CLEANISH, gain=1.0, exposure_sd=0.8)
    frames = [render(SMALL, (0.0, 0.0, 0.0), noise=profile, rng=np.random.default_rng(s)) for s in range(20)]
    assert any((f.rgb == 255).mean() > 0.5 for f in frames)  # an over-exposed frame clips at 255


# --------------------------------------------------------------------------- motion blur


def _edge_width(profile_row):
    """Number of pixels strictly between the two plateau levels of a 1-D step."""
    lo, hi = profile_row.min(), profile_row.max()
    inside = (profile_row > lo + 0.05 * (hi - lo)) & (profile_row < hi - 0.05 * (hi - lo))
    return int(inside.sum())


def test_motion_blur_smears_along_the_motion_by_speed_times_exposure():
    world = World(room=WORLD.room, beacons=(Beacon("31", 0.0, 0.0, (0.5, 0.25)),),
                  camera=CameraParams(200, 150, 40.0, 0.10))
    exposure = 0.06
    profile = replace(CLEANISH, gain=1.0, exposure_time_s=exposure)
    still = render(world, (0.0, 0.0, 0.0), noise=profile, rng=np.random.default_rng(0))
    zero = render(world, (0.0, 0.0, 0.0), noise=profile, rng=np.random.default_rng(0), velocity=(0.0, 0.0, 0.0))
    np.testing.assert_array_equal(still.rgb, zero.rgb)
    speed = 1.5  # m/s forward: the image moves along v (camera y = robot -x)
    moving = render(world, (0.0, 0.0, 0.0), noise=profile, rng=np.random.default_rng(0), velocity=(speed, 0.0, 0.0))
    f = still.camera.K[0, 0]
    blur_px = speed * exposure * f / (WORLD.room.height - 0.10)
    assert blur_px > 4
    col = 100  # through the beacon centre, along the motion
    row = int(round(still.camera.K[1, 2]))
    red_still, red_moving = still.rgb[:, col, 0].astype(float), moving.rgb[:, col, 0].astype(float)
    # along the motion: a sharp edge becomes a ramp about blur_px long; across it, edges stay sharp
    # (the outer edge at about 35 px from the centre, alone in these windows)
    widths_v = [_edge_width(red_moving[a:b]) for a, b in ((25, 50), (100, 125))]
    assert all(abs(w - blur_px) <= 2.5 for w in widths_v), (widths_v, blur_px)
    assert all(_edge_width(red_still[a:b]) <= 2 for a, b in ((25, 50), (100, 125)))
    across = moving.rgb[row, :, 0].astype(float)
    assert _edge_width(across[50:75]) <= 2
    # light is conserved: the blur moves colour around, it does not change its total
    assert abs(moving.rgb.astype(float).mean() - still.rgb.astype(float).mean()) < 0.5
    np.testing.assert_array_equal(moving.depth, still.depth)  # depth of the mid-exposure pose


def test_turning_blurs_more_far_from_the_centre():
    profile = replace(CLEANISH, gain=1.0, exposure_time_s=0.03)
    world = World(room=WORLD.room, beacons=(Beacon("213", 0.0, 0.0), Beacon("321", 0.0, 1.0)),
                  camera=CameraParams(200, 150, 40.0, 0.10))
    still = render(world, (0.0, 0.0, 0.0), noise=profile, rng=np.random.default_rng(0))
    turning = render(world, (0.0, 0.0, 0.0), noise=profile, rng=np.random.default_rng(0), velocity=(0, 0, 2.0))
    change = np.abs(turning.rgb.astype(float) - still.rgb).sum(-1)
    centre = change[60:90, 85:115].mean()  # the beacon at the centre turns in place: little blur
    off = change[:, 150:].mean()  # the beacon 1 m to the side sweeps an arc
    assert off > 3 * centre


def test_motion_blur_inputs():
    with pytest.raises(InputError, match="velocity"):
        render(SMALL, (0, 0, 0), noise=HARSH, rng=np.random.default_rng(0), velocity=(1.0, 0.0))
    with pytest.raises(InputError, match="velocity"):
        render(SMALL, (0, 0, 0), noise=HARSH, rng=np.random.default_rng(0), velocity=(math.nan, 0.0, 0.0))
    offsets = effects.blur_offsets((1.0, 0.0, 0.0), 0.01, 100.0, 100.0)
    assert len(offsets) % 2 == 1 and offsets[len(offsets) // 2] == 0 and np.ptp(offsets) == pytest.approx(0.01)
    assert (np.diff(offsets) * 100.0).max() <= 0.25 + 1e-12


# --------------------------------------------------------------------------- JPEG


def test_jpeg_4_2_0_halves_the_chroma_resolution():
    rng = np.random.default_rng(0)
    img = np.zeros((64, 64, 3), np.uint8)
    img[:, ::2] = (255, 0, 0)  # red and blue columns alternating: chroma at the Nyquist frequency
    img[:, 1::2] = (0, 0, 255)
    out = effects.jpeg_round_trip(img, 95).astype(float)
    # with chroma at half resolution the alternation is gone: neighbouring columns look alike
    assert np.abs(out[:, ::2] - out[:, 1::2]).mean() < 0.3 * np.abs(img[:, ::2].astype(float) - img[:, 1::2]).mean()
    # the same pattern in luma (black and white columns) survives at quality 95
    grey = np.zeros((64, 64, 3), np.uint8)
    grey[:, ::2] = 255
    out = effects.jpeg_round_trip(grey, 95).astype(float)
    assert np.abs(out[:, ::2] - out[:, 1::2]).mean() > 200
    # quality orders the error
    frame = render(SMALL, (0.0, 0.0, 0.0), noise="realistic", rng=rng).rgb
    errs = [np.abs(effects.jpeg_round_trip(frame, q).astype(float) - frame).mean() for q in (20, 50, 90)]
    assert errs[0] > errs[1] > errs[2] > 0


def test_jpeg_in_render():
    profile = replace(REALISTIC, jpeg_quality=60)
    a = render(SMALL, (0.0, 0.0, 0.0), noise=REALISTIC, rng=np.random.default_rng(3))
    b = render(SMALL, (0.0, 0.0, 0.0), noise=profile, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(b.rgb, effects.jpeg_round_trip(a.rgb, 60))
    np.testing.assert_array_equal(a.depth, b.depth)


# --------------------------------------------------------------------------- stereo depth


def test_stereo_axial_noise_grows_with_z_squared():
    profile = NoiseProfile(depth_sd_coeff=0.004)
    rng = np.random.default_rng(0)
    for height in (2.5, 4.0):
        world = World(room=replace(WORLD.room, height=height), beacons=(Beacon("213", 0.0, 0.0),),
                      camera=CameraParams(160, 120, 20.0, 0.10))
        clean = render(world, (0.0, 0.0, 0.0)).depth
        noisy = render(world, (0.0, 0.0, 0.0), noise=profile, rng=rng).depth
        z = height - 0.10
        sd = (noisy - clean).std()
        assert sd == pytest.approx(0.004 * z * z, rel=0.05)


def test_depth_holes_statistics():
    rng = np.random.default_rng(0)
    depth = np.full((240, 320), 3.0, np.float32)
    out = effects.depth_holes(depth, 0.05, 4.0, rng)
    lost = out == 0
    assert lost.mean() == pytest.approx(0.05, abs=0.003)
    # clustered: a lost pixel's right neighbour is lost far more often than 5 % of the time
    pairs = lost[:, :-1] & lost[:, 1:]
    assert pairs.sum() / lost[:, :-1].sum() > 0.7
    np.testing.assert_array_equal(out[~lost], depth[~lost])
    assert np.array_equal(effects.depth_holes(depth, 0.05, 4.0, np.random.default_rng(0)), out)


def test_flying_pixels_only_at_edges_and_between_the_sides():
    depth = np.full((100, 120), 3.0, np.float32)
    depth[:, 60:] = 2.0  # a step: 3 m on the left, 2 m on the right
    depth[40:50, 10:20] = 3.04  # a bump smaller than 5 %: no edge
    out = effects.flying_pixels(depth, 0.5, np.random.default_rng(0))
    moved = out != depth
    assert set(np.unique(np.nonzero(moved)[1])) <= {59, 60}
    frac = moved[:, 59:61].mean()
    assert 0.4 < frac < 0.6
    assert np.all((out[moved] > 2.0) & (out[moved] < 3.0))
    left = out[:, 59][moved[:, 59]]
    assert 2.3 < left.mean() < 2.7  # uniform between the two sides
    assert not effects.flying_pixels(depth, 0.0, np.random.default_rng(0)).tolist() != depth.tolist()


def test_harsh_profile_renders_and_is_deterministic():
    kw = dict(noise="harsh", velocity=(0.3, 0.1, 0.4), time_s=1.5)
    a = render(SMALL, (0.0, 0.0, 0.3), rng=np.random.default_rng(2), **kw)
    b = render(SMALL, (0.0, 0.0, 0.3), rng=np.random.default_rng(2), **kw)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert 0.015 < (a.depth == 0).mean() < 0.04  # holes + the sensor's dropouts
    c = render(SMALL, (0.0, 0.0, 0.3), rng=np.random.default_rng(3), **kw)
    assert np.any(a.rgb != c.rgb)


# --------------------------------------------------------------------------- command line


def test_cli_render_harsh_with_motion_and_another_lens(tmp_path, capsys):
    import json

    from omniloc.cli import main
    from omniloc.io.files import read_camera_json, read_rgb

    out = tmp_path / "f"
    lens = "0.1,-0.2,0.001,0.001,0"
    code = main(["render", "--pose", "0.5,0.2,30", "--noise", "harsh", "--velocity", "0.4,0,20", "--time", "2.5",
                 "--render-distortion", lens, "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    camera, _ = read_camera_json(out / "camera.json")
    assert camera.distortion == (0.0,) * 5  # the file tells the localizer the world's lens, not the rendered one
    lensed = render(WORLD, (0.5, 0.2, math.radians(30)), "harsh", np.random.default_rng(0),
                    camera=camera.with_distortion((0.1, -0.2, 0.001, 0.001, 0.0)),
                    time_s=2.5, velocity=(0.4, 0.0, math.radians(20)))
    np.testing.assert_array_equal(read_rgb(out / "rgb.png"), lensed.rgb)
    assert json.loads((out / "camera.json").read_text())["distortion"] == [0.0] * 5
    for bad, message in ((["--velocity", "1,2"], "--velocity"), (["--render-distortion", "0.1"], "--render-distortion"),
                         (["--time", "nan"], "--time")):
        code = main(["render", "--pose", "0,0,0", "--out", str(tmp_path / "g"), *bad])
        err = capsys.readouterr().err
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1
