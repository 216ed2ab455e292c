"""The 2D world's sensor (policy.perception.sensor): what the robot perceives, never what happens."""

import numpy as np
import pytest

from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.world import CrowdWorld
from policy.perception.centres import DetectorConfig
from policy.perception.laser import LaserConfig
from policy.perception.sensor import Sensor, SensorConfig, perceive
from policy.util.errors import UserError

CFG = CrowdConfig(scenario="complex", time_limit=10.0)
LDS = SensorConfig("tracker", DetectorConfig(miss_prob=0.1, max_range=3.5))
LASER = SensorConfig("laser")  # the LDS-01's scan of the legs, the scan detector, the tracker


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


@pytest.mark.parametrize("sensor", [LDS, LASER], ids=["tracker", "laser"])
def test_the_sensor_changes_what_is_seen_not_what_happens(sensor):
    truth, rt = _drive(CrowdWorld(CFG), case_seed("val", 5))
    seen, rs = _drive(CrowdWorld(CFG, sensor=sensor), case_seed("val", 5))
    assert rt == rs  # events and rewards come from the true crowd
    assert all(np.array_equal(x.robot, y.robot) for x, y in zip(truth, seen))
    assert not all(np.array_equal(x.humans, y.humans) for x, y in zip(truth, seen))
    again, _ = _drive(CrowdWorld(CFG, sensor=sensor), case_seed("val", 5))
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


@pytest.mark.parametrize("sensor", [LDS, LASER], ids=["tracker", "laser"])
def test_seen_is_the_trackers_confirmed_rows_and_perceive_replays_it(sensor):
    """`perceive` on a recorded episode shows what the world's sensor showed online, step for step."""
    world, seed = CrowdWorld(CFG, sensor=sensor), case_seed("val", 7)
    states, _ = _drive(world, seed)
    assert CrowdWorld(CFG).reset(seed).seen is None
    world.reset(seed)
    robot, truth = [world.state().robot], [world.crowd.observable()]
    for t in range(len(states) - 1):
        world.step((0.4 * np.sin(0.3 * t), 0.8))
        assert np.array_equal(world.state().seen, world.sensor.tracker.live)
        robot.append(world.state().robot)
        truth.append(world.crowd.observable())
    rows, seen = perceive(sensor, seed, np.array(robot), np.array(truth), CFG.radius, CFG.dt)
    assert np.array_equal(rows, np.array([s.humans for s in states]))
    assert np.array_equal(seen, np.array([s.seen for s in states]))
    assert seen.any() and not seen.all()


def test_sensor_config_round_trips_through_json():
    import json

    cfg = SensorConfig("tracker", DetectorConfig(miss_prob=0.1, max_range=3.5), warmup=1)
    assert SensorConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    laser = SensorConfig("laser", laser=LaserConfig(range_max=None, noise=False, body="disc"))
    assert SensorConfig.from_dict(json.loads(json.dumps(laser.to_dict()))) == laser
    before = {k: v for k, v in cfg.to_dict().items() if k not in ("laser", "scan_detector")}  # saved before the laser
    assert SensorConfig.from_dict(before) == cfg
    with pytest.raises(UserError, match="not a sensor config"):
        SensorConfig.from_dict({"perception": "tracker"})


def _tracks_of(humans: np.ndarray, sensor=LASER):
    """A laser sensor at the origin (facing +x) after watching still humans through its warm-up: the sensor
    and the (K, 2) positions of its live tracks (a track's slot is not its human's row)."""
    s = Sensor(sensor, len(humans), 0.3, 0.25)
    rows = s.reset(0, humans, np.zeros(2), np.array([0.0, 8.0]))
    return s, rows[s.seen, :2]


def _near(tracks: np.ndarray, xy, tol=0.15) -> bool:
    return len(tracks) > 0 and np.min(np.hypot(*(tracks - xy).T)) < tol


def test_the_laser_does_not_see_a_human_behind_another():
    still = lambda xy: [*xy, 0.0, 0.0, 0.3]  # noqa: E731
    front, behind, aside = (1.5, 0.0), (3.0, 0.0), (0.0, 2.0)
    s, tracks = _tracks_of(np.array([still(front), still(behind), still(aside)]))
    assert len(tracks) == 2 and _near(tracks, front) and _near(tracks, aside) and not _near(tracks, behind, 1.0)
    # the detector's people stand where the humans do, and the scan's returns lie on their legs, not on a disc:
    # the front legs' surface is 1.5 + 0.064 (the scan's offset) - 0.04 = 1.52 m away, the disc's 1.26 m
    people = s.people[0]
    assert len(people) == 2 and _near(people, front, 0.1) and _near(people, aside, 0.1)
    ranges = s.scan[1]
    assert 4 < np.isfinite(ranges).sum() and 1.36 < np.min(ranges) < 1.7
    _, alone = _tracks_of(np.array([still(behind)]))
    assert _near(alone, behind)  # within range, it is seen once nothing stands in front


def test_the_laser_sees_nothing_beyond_its_range_unless_unlimited():
    far = np.array([[5.0, 0.0, 0.0, 0.0, 0.3]])
    assert len(_tracks_of(far)[1]) == 0
    ideal = SensorConfig("laser", laser=LaserConfig(range_max=None, noise=False))
    assert _near(_tracks_of(far, ideal)[1], (5.0, 0.0))
