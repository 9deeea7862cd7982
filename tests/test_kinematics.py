"""Omni-wheel kinematics (paper eq. 1): exact values, inverse, saturation, Hypothesis properties."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from omniloc.control import body_twist, saturate_twist, wheel_speeds
from omniloc.world.model import RobotParams

ROBOT = RobotParams()
R, L = ROBOT.wheel_radius, ROBOT.wheel_distance

speed = st.floats(-2.0, 2.0, allow_nan=False)
turn = st.floats(-10.0, 10.0, allow_nan=False)
twists = st.tuples(speed, speed, turn)
robots = st.builds(
    RobotParams,
    wheel_radius=st.floats(0.01, 0.1),
    wheel_distance=st.floats(0.05, 0.5),
    wheel_angles_deg=st.tuples(st.floats(-10, 10), st.floats(110, 130), st.floats(230, 250)),
)


def naive_wheel_speeds(twist, robot):
    """Paper eq. 1 written out wheel by wheel."""
    vx, vy, w = twist
    return [
        (-math.sin(math.radians(a)) * vx + math.cos(math.radians(a)) * vy + robot.wheel_distance * w)
        / robot.wheel_radius
        for a in robot.wheel_angles_deg
    ]


@given(twists, robots)
def test_wheel_speeds_match_paper_equation(twist, robot):
    np.testing.assert_allclose(wheel_speeds(twist, robot), naive_wheel_speeds(twist, robot), rtol=1e-12, atol=1e-9)


@given(twists, robots)
def test_round_trip(twist, robot):
    np.testing.assert_allclose(body_twist(wheel_speeds(twist, robot), robot), twist, rtol=1e-9, atol=1e-9)


@given(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50)))
def test_round_trip_from_wheels(speeds):
    np.testing.assert_allclose(wheel_speeds(body_twist(speeds)), speeds, rtol=1e-9, atol=1e-9)


@given(turn)
def test_pure_rotation_gives_equal_speeds(w):
    np.testing.assert_allclose(wheel_speeds([0.0, 0.0, w]), np.full(3, L * w / R), rtol=1e-12, atol=1e-12)


@given(st.floats(0.0, 2.0), st.floats(-math.pi, math.pi))
def test_pure_translation_sums(v, direction):
    ws = wheel_speeds([v * math.cos(direction), v * math.sin(direction), 0.0])
    assert abs(ws.sum()) <= 1e-9 * max(1.0, v / R)
    assert ws @ ws == pytest.approx(1.5 * v * v / (R * R), rel=1e-9, abs=1e-12)


@given(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-60, 60)), st.floats(1.0, 40.0))
def test_saturation_keeps_direction(twist, limit):
    out = saturate_twist(twist, ROBOT, max_wheel_speed=limit)
    peak_in = np.abs(wheel_speeds(twist)).max()
    peak_out = np.abs(wheel_speeds(out)).max()
    assert peak_out <= limit * (1 + 1e-12)
    if peak_in <= limit:
        np.testing.assert_array_equal(out, twist)
    else:
        scale = limit / peak_in
        np.testing.assert_allclose(out, np.asarray(twist) * scale, rtol=1e-12, atol=1e-15)
        assert peak_out == pytest.approx(limit, rel=1e-12)  # scaled no more than needed


def test_batches_and_default_robot():
    t = np.array([[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 1.0]])
    ws = wheel_speeds(t)
    assert ws.shape == (3, 3)
    np.testing.assert_allclose(ws[0], [0.0, -math.sin(math.radians(120)) * 0.1 / R, -math.sin(math.radians(240)) * 0.1 / R])
    np.testing.assert_allclose(ws, wheel_speeds(t, RobotParams()))
    np.testing.assert_allclose(body_twist(ws), t, atol=1e-12)


def test_forward_x_drives_wheels_two_and_three_opposite():
    ws = wheel_speeds([0.2, 0.0, 0.0])
    assert ws[0] == pytest.approx(0.0, abs=1e-12)
    assert ws[1] == pytest.approx(-ws[2])
    assert ws[1] < 0


@pytest.mark.parametrize("bad", [[1.0, 2.0], [1.0, float("nan"), 0.0], [[1.0, 2.0, 3.0, 4.0]]])
def test_bad_twist_named_in_error(bad):
    with pytest.raises(ValueError, match="twist"):
        wheel_speeds(bad)


def test_bad_limits_and_singular_robot():
    with pytest.raises(ValueError, match="max_wheel_speed"):
        saturate_twist([0.1, 0, 0], max_wheel_speed=-1.0)
    with pytest.raises(ValueError, match="wheel_angles_deg"):
        wheel_speeds([0.1, 0, 0], RobotParams(wheel_angles_deg=(0.0, 0.0, 120.0)))
    with pytest.raises(ValueError, match="wheel_speeds"):
        body_twist([1.0, float("inf"), 0.0])
