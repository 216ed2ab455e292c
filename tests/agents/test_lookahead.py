"""The value methods' lookahead: the action set, the batched scoring against the world itself."""

import math

import numpy as np
import pytest
import torch

from policy.agents.lookahead import ValuePolicy, action_set, constant_velocity, lookahead, q_values
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.reward import swept_surface_distance
from policy.crowd.state import CrowdState, joint_state
from policy.crowd.world import CrowdWorld, score_step
from policy.nets import VALUE_NETS
from policy.runner.rollout import batch_states, run_episodes


def test_action_set_is_crowdnavs():
    a = action_set(1.0)
    assert a.shape == (81, 2)
    assert np.allclose(a[0], 0)
    speeds = np.unique(np.round(np.hypot(*a[1:].T), 9))
    expected = [(math.exp((i + 1) / 5) - 1) / (math.e - 1) for i in range(5)]
    assert np.allclose(speeds, expected) and np.isclose(speeds[-1], 1.0)
    headings = np.arctan2(a[1:17, 1], a[1:17, 0]) % (2 * np.pi)
    assert np.allclose(np.sort(headings), np.arange(16) * np.pi / 8)
    assert np.allclose(a[1], [expected[0], 0.0])  # heading 0 points at the goal


def _mid_episode(scenario="complex", steps=12, case=3):
    cfg = CrowdConfig(scenario=scenario)
    w = CrowdWorld(cfg)
    w.reset(case_seed("val", case))
    for _ in range(steps):  # head for the goal a while, so the crowd is near and moving
        w.step((0.1, 0.7))
    return cfg, w


@pytest.mark.parametrize("scenario", ["simple", "complex"])
def test_query_env_lookahead_is_the_worlds_next_step(scenario):
    """For every action: the predicted humans, reward and done equal what the world then does."""
    cfg, w = _mid_episode(scenario)
    actions = action_set(cfg.v_pref)
    seed, steps = w.seed, w.steps
    state = batch_states([w.state()])
    nxt = w.peek_humans()[None]
    reward, done, joint, world_actions = lookahead(state, nxt, actions, cfg)
    for k in range(0, 81, 4):
        w.reset(seed)
        for _ in range(steps):
            w.step((0.1, 0.7))
        res = w.step(world_actions[0, k])
        after = w.state()
        assert np.allclose(after.humans[:, :4], nxt[0], atol=1e-6)
        assert reward[0, k] == pytest.approx(res.reward, abs=1e-6)
        assert done[0, k] == (res.event in ("collision", "success"))
        assert np.allclose(joint[0, k], joint_state(after), atol=1e-5)


def test_batched_lookahead_equals_the_per_action_loop():
    """The world's own scalar functions, one action at a time, give the same rewards and Q."""
    cfg = CrowdConfig(scenario="complex")
    worlds = []
    for case in range(4):
        cfg, w = _mid_episode("complex", steps=8 + 3 * case, case=case)
        worlds.append(w)
    state = batch_states([w.state() for w in worlds])
    nxt = constant_velocity(state.humans, cfg.dt)
    actions = action_set(cfg.v_pref)
    reward, done, joint, world_actions = lookahead(state, nxt, actions, cfg)
    torch.manual_seed(0)
    net = VALUE_NETS["sarl"]()
    with torch.no_grad():
        q = q_values(net, reward, done, joint, 0.9**0.25).numpy()
    for i in range(4):
        robot, humans = state.robot[i], state.humans[i]
        for k in range(81):
            ax, ay = world_actions[i, k]
            rel_pos = [(h[0] - robot[0], h[1] - robot[1]) for h in humans]
            rel_vel = [(v[2] - ax, v[3] - ay) for v in nxt[i]]
            d = min(swept_surface_distance(rel_pos, rel_vel, cfg.dt, [h[4] + cfg.radius for h in humans]))
            p2 = (robot[0] + ax * cfg.dt, robot[1] + ay * cfg.dt)
            dg0 = math.hypot(robot[5] - robot[0], robot[6] - robot[1])
            dg1 = math.hypot(robot[5] - p2[0], robot[6] - p2[1])
            res = score_step(cfg, d, dg0, dg1, steps=1)
            assert reward[i, k] == pytest.approx(res.reward, abs=1e-9)
            r2 = np.array([*p2, ax, ay, cfg.radius, robot[5], robot[6], cfg.v_pref, 0.0])
            h2 = np.concatenate([nxt[i], humans[:, 4:5]], 1)
            x = torch.from_numpy(joint_state(CrowdState(r2, h2)).astype(np.float32))[None]
            terminal = res.event in ("collision", "success")
            v = 0.0 if terminal else net(x).item()
            assert q[i, k] == pytest.approx(res.reward + 0.9**0.25 * v, abs=1e-5)


def test_query_env_needs_the_2d_world():
    cfg = CrowdConfig()
    policy = ValuePolicy(VALUE_NETS["cadrl"](), cfg, "query_env")
    with pytest.raises(Exception, match="lookahead cv"):
        policy.attach([object()])


def test_value_policy_runs_and_greedy_is_deterministic():
    cfg = CrowdConfig()
    torch.manual_seed(0)
    net = VALUE_NETS["lstm_rl"]()
    out = []
    for _ in range(2):
        worlds = [CrowdWorld(cfg) for _ in range(3)]
        eps = run_episodes(worlds, ValuePolicy(net, cfg, "query_env"), [case_seed("val", i) for i in range(3)])
        out.append([(e.event, e.steps) for e in eps])
    assert out[0] == out[1]
