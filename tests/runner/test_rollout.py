"""The rollout seam: lock-step equals one-at-a-time, per-row state, the goal frame, shape bugs."""

import numpy as np
import pytest

from policy.agents.base import Policy
from policy.agents.orca import NoisyPolicy, OrcaPolicy
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.state import CrowdState, FrameStack, from_goal_frame, joint_state, stack_frames, to_goal_frame
from policy.crowd.world import CrowdWorld
from policy.runner.rollout import evaluate, run_episode, run_episodes

CFG = CrowdConfig(time_limit=20.0)


class Linear(Policy):
    """A fixed function of the feature stack, so lock-step must reproduce its actions exactly."""

    name = "linear"

    def __init__(self, seed=0):
        self.w = np.random.default_rng(seed).normal(0, 0.05, (3 * CFG.human_num * 13, 2))

    def act(self, state, obs):
        return np.tanh(obs.reshape(len(obs), -1) @ self.w) + np.array([0.0, 0.5])


class Counter(Policy):
    """Recurrent in the simplest way: each row counts its own steps; keep() must drop the right rows."""

    name, uses_obs = "counter", False

    def reset(self, n):
        self.count = np.zeros(n)

    def keep(self, mask):
        self.count = self.count[mask]

    def act(self, state, obs):
        self.count += 1
        assert len(self.count) == len(state.robot)
        return np.column_stack([np.zeros_like(self.count), np.minimum(self.count / 4, 1.0)])


def _one_at_a_time(policy, cases):
    world = CrowdWorld(CFG)
    return [run_episode(world, policy, c, record=True) for c in cases]


@pytest.mark.parametrize("policy", [OrcaPolicy(CFG), Linear(), Counter()], ids=lambda p: p.name)
def test_lockstep_equals_one_at_a_time(policy):
    cases = list(range(12))
    single = _one_at_a_time(policy, cases)
    worlds = [CrowdWorld(CFG) for _ in cases]
    batch = run_episodes(worlds, policy, [case_seed("test", c) for c in cases], cases, record=True)
    assert [e.case for e in batch] == cases
    assert len({e.steps for e in batch}) > 1  # episodes of different lengths really dropped out
    for a, b in zip(single, batch):
        assert (a.event, a.steps) == (b.event, b.steps)
        np.testing.assert_allclose(a.actions, b.actions, atol=1e-9)
        np.testing.assert_allclose(a.rewards, b.rewards, atol=1e-9)


def test_evaluate_batch_size_does_not_change_results():
    a = evaluate(OrcaPolicy(CFG), CFG, 10, batch=10, progress=False)
    b = evaluate(OrcaPolicy(CFG), CFG, 10, batch=3, progress=False)
    assert a["cases"] == b["cases"] and a["reward_crowdnav_g0.99"] == b["reward_crowdnav_g0.99"]
    val = evaluate(OrcaPolicy(CFG), CFG, 10, phase="val", progress=False)
    assert [c["seed"] for c in val["cases"]] == list(range(10)) and val["cases"] != a["cases"]


def test_noisy_policy_rows_are_independent():
    """An episode's noise comes from its own generator: the same episode in any batch is the same."""

    def run(episodes):
        rngs = [np.random.default_rng([5, e]) for e in episodes]
        worlds = [CrowdWorld(CFG) for _ in episodes]
        eps = run_episodes(
            worlds, NoisyPolicy(OrcaPolicy(CFG), 0.1, rngs), [2000 + e for e in episodes], episodes, record=True
        )
        return {e.case: np.asarray(e.actions) for e in eps}

    alone, together = run([4]), run([1, 4, 9])
    np.testing.assert_array_equal(alone[4], together[4])
    assert not np.array_equal(together[1][:5], together[9][:5])


def test_wrong_action_shape_is_a_bug_not_a_user_error():
    class Broken(Policy):
        uses_obs = False

        def act(self, state, obs):
            return np.zeros(2)

    with pytest.raises(RuntimeError, match=r"returned shape \(2,\), expected \(1, 2\)"):
        run_episode(CrowdWorld(CFG), Broken(), 0)


def test_batched_frame_stack_matches_eq14():
    rows = [[np.full((2, 13), 10.0 * r + t) for t in range(5)] for r in range(3)]
    fs = FrameStack()
    fs.reset(np.stack([r[0] for r in rows]))
    fs.push(np.stack([r[1] for r in rows]))
    out = fs.push(np.stack([rows[0][2], rows[2][2]]), np.array([0, 2]))  # row 1 has ended
    np.testing.assert_array_equal(out[0], stack_frames(rows[0][:3]))
    np.testing.assert_array_equal(out[1], stack_frames(rows[2][:3]))
    np.testing.assert_array_equal(fs.stack[1], stack_frames(rows[1][:2]))


def test_goal_frame_round_trip_and_meaning():
    rng = np.random.default_rng(0)
    robot = np.zeros((50, 9))
    robot[:, :2], robot[:, 5:7] = rng.normal(0, 3, (50, 2)), rng.normal(0, 3, (50, 2))
    a = rng.normal(0, 1, (50, 2))
    np.testing.assert_allclose(from_goal_frame(to_goal_frame(a, robot), robot), a, atol=1e-12)
    toward = robot[:, 5:7] - robot[:, :2]
    u = to_goal_frame(toward / np.linalg.norm(toward, axis=1, keepdims=True), robot)
    np.testing.assert_allclose(u, np.tile([1.0, 0.0], (50, 1)), atol=1e-12)  # the goal is +x
    # The joint state's robot velocity columns are exactly the goal-frame velocity.
    humans = rng.normal(0, 2, (50, 3, 5))
    robot[:, 2:4] = a
    np.testing.assert_allclose(joint_state(CrowdState(robot, humans))[:, 0, 4:6], to_goal_frame(a, robot), atol=1e-12)
