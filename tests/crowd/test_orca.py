"""The shared simulator gives every agent exactly its CrowdNav private-simulator answer."""

import numpy as np
import pytest

from policy.agents.orca import OrcaPolicy
from policy.crowd.config import CrowdConfig
from policy.crowd.crowd import PrivateSimCrowd
from policy.crowd.orca import HumanORCA, RobotORCA, preferred_velocity, private_orca_step
from policy.crowd.world import CrowdWorld
from policy.runner.rollout import run_episode


def random_scene(rng, n):
    f32 = lambda a: a.astype(np.float32).astype(float)  # RVO2's own precision  # noqa: E731
    pos = f32(rng.uniform(-4, 4, (n, 2)))
    vel = f32(rng.uniform(-1, 1, (n, 2)))
    goal = rng.uniform(-4, 4, (n, 2))
    return [tuple(p) for p in pos], [tuple(v) for v in vel], [tuple(g) for g in goal]


@pytest.mark.parametrize("visible", [False, True])
def test_shared_equals_private_on_random_scenes(visible):
    cfg = CrowdConfig(scenario="complex", robot_visible=visible)
    rng = np.random.default_rng(1)
    for _ in range(200):
        n = int(rng.integers(2, 11))
        pos, vel, goal = random_scene(rng, n)
        radius, v_pref = [0.3] * n, [1.0] * n
        robot_p, robot_v = (0.0, -4.0), (0.1, 0.9)
        shared = HumanORCA(cfg, radius, v_pref, robot_radius=0.3 if visible else None)
        shared.reset(pos, vel)
        pref = [preferred_velocity(p, g, 1.0) for p, g in zip(pos, goal)]
        new_pos, new_vel = shared.step(pref, robot_p, robot_v)
        extra = [(robot_p, robot_v, 0.3)] if visible else []
        for i in range(n):
            p, v = private_orca_step(cfg, i, pos, vel, goal, radius, v_pref, extra=extra)
            assert (p, v) == (new_pos[i], new_vel[i])  # bitwise


def test_robot_orca_equals_private_with_safety_space():
    cfg = CrowdConfig()
    rng = np.random.default_rng(2)
    for _ in range(100):
        pos, vel, goal = random_scene(rng, 7)
        robot = RobotORCA(cfg, [0.3] * 6, safety_space=0.2)
        v = robot.act(pos[0], vel[0], goal[0], pos[1:], vel[1:])
        _, ref = private_orca_step(cfg, 0, pos, vel, goal, [0.3] * 7, [1.0] * 7, safety_space=0.2)
        assert v == ref


@pytest.mark.parametrize("scenario", ["simple", "complex"])
def test_whole_episodes_identical_to_private_simulators(scenario):
    cfg = CrowdConfig(scenario=scenario)
    for case in range(3):
        a = run_episode(CrowdWorld(cfg), OrcaPolicy(cfg, 0.2), case, record=True)
        b = run_episode(CrowdWorld(cfg, crowd_cls=PrivateSimCrowd), OrcaPolicy(cfg, 0.2), case, record=True)
        assert a.event == b.event and a.robot_xy == b.robot_xy
        assert np.array_equal(np.asarray(a.humans_xy), np.asarray(b.humans_xy))
