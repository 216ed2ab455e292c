"""The 2D world's sensor (policy.crowd.sensor): what the robot perceives, never what happens."""

import numpy as np
import pytest

from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.sensor import SensorConfig, perceive
from policy.crowd.tracker import DetectorConfig
from policy.crowd.world import CrowdWorld
from policy.util.errors import UserError

CFG = CrowdConfig(scenario="complex", time_limit=10.0)
LDS = SensorConfig("tracker", DetectorConfig(miss_prob=0.1, max_range=3.5))


def _drive(world, seed, steps=30):
    """The same open-loop actions in any world: toward the goal, with a weave."""
    states, results = [world.reset(seed)], []
    for t in range(steps):
        results.append(world.step((0.4 * np.sin(0.3 * t), 0.8)))
        states.append(world.state())
        if results[-1].done:
            break
    return states, results


def test_truth_sensor_is_the_plain_world():
    a, ra = _drive(CrowdWorld(CFG), case_seed("val", 3))
    b, rb = _drive(CrowdWorld(CFG, sensor=SensorConfig("truth")), case_seed("val", 3))
    assert ra == rb and all(np.array_equal(x.humans, y.humans) for x, y in zip(a, b))


def test_the_sensor_changes_what_is_seen_not_what_happens():
    truth, rt = _drive(CrowdWorld(CFG), case_seed("val", 5))
    seen, rs = _drive(CrowdWorld(CFG, sensor=LDS), case_seed("val", 5))
    assert rt == rs  # events and rewards come from the true crowd
    assert all(np.array_equal(x.robot, y.robot) for x, y in zip(truth, seen))
    assert not all(np.array_equal(x.humans, y.humans) for x, y in zip(truth, seen))
    again, _ = _drive(CrowdWorld(CFG, sensor=LDS), case_seed("val", 5))
    assert all(np.array_equal(x.humans, y.humans) for x, y in zip(seen, again))  # the case's own draws


def test_tracked_rows_follow_the_truth_and_placeholders_stand_behind():
    world = CrowdWorld(CFG, sensor=SensorConfig("tracker", DetectorConfig(max_range=3.5)))
    world.reset(case_seed("val", 0))
    near = far = 0
    for _ in range(12):
        world.step((0.0, 0.5))
        seen, true = world.state().humans, world.crowd.observable()
        robot = np.array(world.robot_pos)
        live = world.sensor.tracker.live
        # a live track lies within 0.3 m of some human; a placeholder 10 m behind the robot, still
        gap = np.linalg.norm(seen[live, None, :2] - true[None, :, :2], axis=2).min(axis=1)
        assert np.all(gap < 0.3)
        back = seen[~live]
        assert np.allclose(np.linalg.norm(back[:, :2] - robot, axis=1), 10.0) and np.all(back[:, 2:4] == 0)
        in_range = np.linalg.norm(true[:, :2] - robot, axis=1) <= 3.5
        near, far = near + int(live.sum()), far + int((~in_range).sum())
        assert live.sum() <= in_range.sum() + 1  # a track may coast a step past the edge
    assert near > 0 and far > 0


def test_sensor_config_checks():
    with pytest.raises(ValueError, match="perception: unknown 'lidar'"):
        SensorConfig("lidar")
    with pytest.raises(ValueError, match="warm-up"):
        SensorConfig("tracker", warmup=-2)
    with pytest.raises(ValueError, match="dt"):
        CrowdWorld(CrowdConfig(dt=0.1), sensor=SensorConfig("tracker"))


def test_seen_is_the_trackers_confirmed_rows_and_perceive_replays_it():
    """`perceive` on a recorded episode shows what the world's sensor showed online, step for step."""
    world, seed = CrowdWorld(CFG, sensor=LDS), case_seed("val", 7)
    states, _ = _drive(world, seed)
    assert CrowdWorld(CFG).reset(seed).seen is None
    world.reset(seed)
    robot, truth = [world.state().robot], [world.crowd.observable()]
    for t in range(len(states) - 1):
        world.step((0.4 * np.sin(0.3 * t), 0.8))
        assert np.array_equal(world.state().seen, world.sensor.tracker.live)
        robot.append(world.state().robot)
        truth.append(world.crowd.observable())
    rows, seen = perceive(LDS, seed, np.array(robot), np.array(truth), CFG.radius, CFG.dt)
    assert np.array_equal(rows, np.array([s.humans for s in states]))
    assert np.array_equal(seen, np.array([s.seen for s in states]))
    assert seen.any() and not seen.all()


def test_sensor_config_round_trips_through_json():
    import json

    cfg = SensorConfig("tracker", DetectorConfig(miss_prob=0.1, max_range=3.5), warmup=1)
    assert SensorConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    with pytest.raises(UserError, match="not a sensor config"):
        SensorConfig.from_dict({"perception": "tracker"})
