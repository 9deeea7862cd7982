"""Pose controllers in closed loop with the true robot (perfect state, no camera)."""

import math

import numpy as np
import pytest

from omniloc.control import Drive, HolonomicController, PaperController, make_controller, wheel_speeds
from omniloc.control.controllers import PaperGains
from omniloc.world.model import RobotParams

ROBOT = RobotParams()
RATE = 30.0


def run(controller, start, max_time=90.0, pose_noise=None):
    """Drive with the controller seeing the true pose (plus optional noise); returns (pose, t, log)."""
    drive = Drive(ROBOT, start)
    log = []
    for k in range(int(max_time * RATE)):
        seen = drive.pose if pose_noise is None else drive.pose + pose_noise()
        twist = controller.command(seen)
        log.append((k / RATE, controller.stage, twist.copy(), drive.pose))
        if controller.done:
            return drive.pose, k / RATE, log
        n = int((k + 1) * 1000 / RATE) - int(k * 1000 / RATE)
        drive.run(wheel_speeds(twist, ROBOT), n)
    return drive.pose, max_time, log


def errors(pose, target):
    d = math.hypot(pose[0] - target[0], pose[1] - target[1])
    h = abs(math.degrees(math.remainder(pose[2] - target[2], 2 * math.pi)))
    return d, h


SCENARIOS = [(3.0, 1.0, math.radians(-11.6)), (2.0, 1.0, math.radians(176.0))]


@pytest.mark.parametrize("target", SCENARIOS)
def test_paper_controller_stages_and_accuracy(target):
    c = PaperController(target, ROBOT)
    pose, t, log = run(c, (0.0, 0.0, 0.0))
    d, h = errors(pose, target)
    assert d < 1e-3 and h < 0.05
    stages = [s for _, s, _, _ in log]
    order = [s for i, s in enumerate(stages) if i == 0 or s != stages[i - 1]]
    assert order == ["rotate", "drive", "turn", "hold"]
    for _, stage, twist, _ in log:
        if stage in ("rotate", "turn"):
            assert twist[0] == 0.0 and twist[1] == 0.0
        if stage == "drive":
            assert twist[1] == 0.0
    # the paper: the first rotation takes about 4-5 s, a run roughly 40-50 s
    t_face = next(tt for tt, s, _, _ in log if s == "drive")
    assert 2.0 < t_face < 6.0
    assert 20.0 < t < 60.0


@pytest.mark.parametrize("target", SCENARIOS)
def test_holonomic_is_markedly_faster(target):
    _, t_paper, _ = run(PaperController(target, ROBOT), (0.0, 0.0, 0.0))
    pose, t_holo, log = run(HolonomicController(target, ROBOT), (0.0, 0.0, 0.0))
    d, h = errors(pose, target)
    assert d < 1e-3 and h < 0.05
    assert t_holo < 0.6 * t_paper
    # translation and rotation happen together
    assert any(abs(tw[2]) > 0.1 and math.hypot(tw[0], tw[1]) > 0.05 for _, _, tw, _ in log)


@pytest.mark.parametrize("name", ["paper", "holonomic"])
def test_commands_respect_wheel_limit(name):
    c = make_controller(name, (3.0, 1.0, 3.0), ROBOT)
    rng = np.random.default_rng(0)
    for _ in range(500):
        pose = rng.uniform([-3.5, -1.2, -math.pi], [3.5, 1.2, math.pi])
        twist = c.command(pose)
        assert np.abs(wheel_speeds(twist, ROBOT)).max() <= ROBOT.max_wheel_speed * (1 + 1e-12)


@pytest.mark.parametrize("name", ["paper", "holonomic"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_starts_and_targets(name, seed):
    rng = np.random.default_rng(seed)
    lo, hi = [-3.5, -1.0, -math.pi], [3.5, 1.0, math.pi]
    start, target = rng.uniform(lo, hi), rng.uniform(lo, hi)
    noise = np.random.default_rng(seed + 100)
    pose, t, _ = run(make_controller(name, target, ROBOT), start, max_time=150,
                     pose_noise=lambda: noise.normal(0, [2e-4, 2e-4, 2e-4]))
    d, h = errors(pose, target)
    assert t < 150
    assert d < 2e-3 and h < 0.1


def test_paper_controller_at_target_only_turns():
    c = PaperController((1.0, 0.5, 1.0), ROBOT)
    pose, _, log = run(c, (1.0, 0.5, 0.0))
    assert {s for _, s, _, _ in log} <= {"turn", "hold"}
    assert errors(pose, (1.0, 0.5, 1.0))[1] < 0.05


def test_paper_controller_replans_after_a_push():
    c = PaperController((1.0, 0.0, 0.0), ROBOT)
    run(c, (0.0, 0.0, 0.0))
    assert c.done
    np.testing.assert_array_equal(c.command((1.0, 0.0, 0.0)), 0.0)
    c.command((1.0, 0.01, 0.0))  # 1 cm off: start over
    assert c.stage == "rotate"


def test_controller_inputs_validated():
    with pytest.raises(ValueError, match="controller"):
        make_controller("pid", (0, 0, 0))
    with pytest.raises(ValueError, match="target"):
        PaperController((0.0, float("nan"), 0.0))
    with pytest.raises(ValueError, match="k_rho"):
        PaperGains(k_rho=0.0)
