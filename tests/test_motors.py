"""Wheel motors, PI loops and the 1 kHz stepping kernel, against a slow reference; odometry."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omniloc.control import Drive, Odometry, advance, body_twist, dead_reckon, wheel_speeds
from omniloc.geometry.se2 import integrate_twist
from omniloc.world.model import RobotParams

ROBOT = RobotParams()


def reference_advance(state, ref, n, dt, robot):
    """Plain-Python PI + first-order motor + exact-arc pose, one step at a time."""
    x, y, th = state[:3]
    w = list(state[3:6])
    integ = list(state[6:9])
    ref = [min(max(r, -robot.max_wheel_speed), robot.max_wheel_speed) for r in ref]
    lim = robot.motor_command_limit
    alpha = 1.0 - math.exp(-dt / robot.motor_time_constant)
    pose = np.array([x, y, th])
    for _ in range(n):
        rot = []
        for i in range(3):
            e = ref[i] - w[i]
            u = robot.pi_kp * e + integ[i] + robot.pi_ki * e * dt
            saturated_same_way = (u > lim and e > 0) or (u < -lim and e < 0)
            u = min(max(u, -lim), lim)
            if not saturated_same_way:
                integ[i] += robot.pi_ki * e * dt
            integ[i] = min(max(integ[i], -lim), lim)
            w_new = w[i] + (u - w[i]) * alpha
            rot.append(0.5 * (w[i] + w_new) * dt)
            w[i] = w_new
        pose = integrate_twist(pose, body_twist(np.array(rot) / dt, robot), dt)
    return np.array([*pose, *w, *integ])


wheel_ref = st.tuples(*[st.floats(-30.0, 30.0)] * 3)


@settings(max_examples=20)
@given(wheel_ref, st.integers(0, 80), st.floats(-math.pi, math.pi))
def test_kernel_matches_reference(ref, n, th0):
    state = np.array([0.3, -0.2, th0, 1.0, -2.0, 0.5, 0.1, 0.0, -0.1])
    got, inc = advance(state, ref, n, 1e-3, ROBOT)
    want = reference_advance(state, ref, n, 1e-3, ROBOT)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-11)
    assert inc.shape == (n, 3)


def test_step_response_settles_without_overshoot():
    state = np.zeros(9)
    trace = []
    for _ in range(200):
        state, _ = advance(state, [5.0, 5.0, 5.0], 1)
        trace.append(state[3])
    trace = np.array(trace)
    assert trace[-1] == pytest.approx(5.0, rel=1e-4)
    assert trace.max() <= 5.0 * 1.01
    assert trace[50] > 0.95 * 5.0  # fast loop: well within 50 ms


def test_saturated_step_with_anti_windup():
    """A step to the maximum speed drives the motor into saturation; the integrator must not wind up."""
    state = np.zeros(9)
    speeds = []
    for _ in range(400):
        state, _ = advance(state, [100.0, -100.0, 20.0], 1)  # clipped to +-max_wheel_speed
        speeds.append(state[3:6].copy())
    speeds = np.array(speeds)
    lim = ROBOT.max_wheel_speed
    np.testing.assert_allclose(speeds[-1], [lim, -lim, lim], rtol=1e-4)
    assert np.abs(speeds).max() <= lim * 1.02
    assert np.all(np.abs(state[6:9]) <= ROBOT.motor_command_limit)


def test_pure_rotation_stays_in_place():
    state, _ = advance(np.zeros(9), wheel_speeds([0.0, 0.0, 1.0]), 2000)
    assert np.hypot(state[0], state[1]) < 1e-12
    assert state[2] == pytest.approx(2.0 - 1.0 / 150, abs=2e-3)  # 2 s at 1 rad/s minus the loop lag


def test_straight_translation():
    state, _ = advance(np.zeros(9), wheel_speeds([0.2, 0.0, 0.0]), 1000)
    assert state[0] == pytest.approx(0.2 * (1.0 - 1.0 / 150), abs=1e-3)
    assert abs(state[1]) < 1e-12 and abs(state[2]) < 1e-12


def test_drive_run_equals_advance():
    drive = Drive(pose=(0.5, 0.25, 1.0))
    state = drive.state.copy()
    for ref, n in [([3.0, -1.0, 2.0], 33), ([0.0, 0.0, 0.0], 34), ([-5.0, 5.0, 8.0], 33)]:
        inc = drive.run(np.array(ref), n)
        state, inc_ref = advance(state, ref, n)
        np.testing.assert_allclose(drive.state, state, rtol=0, atol=0)
        np.testing.assert_array_equal(inc, inc_ref)
    np.testing.assert_allclose(drive.pose, state[:3])
    np.testing.assert_allclose(drive.wheel_speeds, state[3:6])


def test_drive_validates():
    with pytest.raises(ValueError, match="n_steps"):
        Drive(max_steps=10).run([0.0, 0.0, 0.0], 11)
    with pytest.raises(ValueError, match="pose"):
        Drive(pose=(0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="dt"):
        Drive(dt=0.0)
    with pytest.raises(ValueError, match="wheel_ref"):
        advance(np.zeros(9), [1.0, 2.0], 3)


def test_odometry_without_slip_equals_truth():
    start = np.array([0.1, -0.3, 0.4])
    state = np.concatenate([start, np.zeros(6)])
    odo = Odometry()
    pose = start.copy()
    from omniloc.geometry.se2 import compose

    for ref in ([5.0, -3.0, 1.0], [10.0, 10.0, 10.0], [-8.0, 4.0, 4.0]):
        state, inc = advance(state, ref, 333)
        pose = compose(pose, odo.delta(inc))
    np.testing.assert_allclose(pose, state[:3], atol=1e-12)
    np.testing.assert_allclose(dead_reckon(start, np.zeros((0, 3))), start)


def test_odometry_slip_is_seeded_and_grows_with_std():
    state, inc = advance(np.zeros(9), wheel_speeds([0.3, 0.1, 0.2]), 1000)
    truth = dead_reckon((0, 0, 0), inc)
    np.testing.assert_allclose(truth, state[:3], atol=1e-12)

    def errors(std, seed):
        odo = Odometry(slip_std=std, rng=np.random.default_rng(seed))
        return np.array([np.hypot(*(odo.delta(inc)[:2] - truth[:2])) for _ in range(200)])

    np.testing.assert_array_equal(errors(0.01, 3), errors(0.01, 3))
    assert not np.array_equal(errors(0.01, 3), errors(0.01, 4))
    small, large = errors(0.005, 1).mean(), errors(0.05, 1).mean()
    assert 0 < small < large
    assert large / small == pytest.approx(10, rel=0.3)
    with pytest.raises(ValueError, match="rng"):
        Odometry(slip_std=0.01)
    with pytest.raises(ValueError, match="slip_std"):
        Odometry(slip_std=-1.0)
