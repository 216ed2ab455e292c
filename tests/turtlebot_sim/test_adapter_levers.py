"""The adapter's turn-first lever and the harness's control options."""

import math

import pytest

from policy.crowd.config import CrowdConfig
from turtlebot_sim.adapter import AdapterConfig, command, unicycle_command
from turtlebot_sim.waffle import MAX_ANGULAR
from turtlebot_sim.world import DeployConfig


def test_turn_first_turns_in_place_beyond_the_threshold():
    cfg = AdapterConfig(turn_first=math.pi / 2)
    assert unicycle_command(cfg, -0.1, 0.1, 0.0) == (0.0, MAX_ANGULAR)  # 135 deg to the left
    assert unicycle_command(cfg, -0.1, -0.1, 0.0) == (0.0, -MAX_ANGULAR)  # 135 deg to the right
    # Within the threshold, and with the lever off, the offset-point law as before.
    assert unicycle_command(cfg, 0.1, 0.1, 0.0) == pytest.approx((0.1, 0.1 / cfg.offset))
    assert unicycle_command(AdapterConfig(offset=0.1), -0.1, 0.1, 0.0) == pytest.approx((-0.1, 0.1 / 0.1))
    assert unicycle_command(cfg, 0.0, 0.0, 1.0) == (0.0, 0.0)  # no command, no turn
    left, right = command(cfg, -0.1, 0.1, 0.0)
    assert left == pytest.approx(-right) and right > 0


@pytest.mark.parametrize("bad", [0.0, -1.0, 4.0, True])
def test_turn_first_is_validated(bad):
    with pytest.raises(ValueError, match="AdapterConfig.turn_first"):
        AdapterConfig(turn_first=bad)


def test_speed_fraction_slows_the_similarity_scale():
    cfg = CrowdConfig()
    assert DeployConfig(physics_hz=240, speed_fraction=1.0).timing(cfg) == (231, pytest.approx(60 / 231))
    n, k = DeployConfig(physics_hz=240, speed_fraction=0.75).timing(cfg)
    assert n == 308 and k == pytest.approx(60 / 308) and k <= 0.75 * 0.26
    assert DeployConfig(speed_fraction=0.75, physics_hz=120).timing(cfg) == (154, pytest.approx(30 / 154))
    assert DeployConfig(speed_fraction=0.5, speed_mode="real", physics_hz=240).timing(cfg) == (60, 1.0)  # no k
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="DeployConfig.speed_fraction"):
            DeployConfig(speed_fraction=bad)
    with pytest.raises(ValueError, match="DeployConfig.robot_velocity"):
        DeployConfig(robot_velocity="odometry")
