"""Run a policy on the fixed test cases of the 2D world."""
from __future__ import annotations

from tqdm import tqdm

from policy.agents import Policy
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.state import FrameStack, joint_state
from policy.crowd.world import CrowdWorld
from policy.metrics import Episode, summarize


def run_episode(world: CrowdWorld, policy: Policy, case: int, phase: str = "test",
                record: bool = False, seed: int | None = None) -> Episode:
    """Play test case `case` (or episode `seed`); `record` keeps every state and action."""
    seed = case_seed(phase, case) if seed is None else seed
    state = world.reset(seed)
    frames = FrameStack()
    obs = frames.reset(joint_state(state)) if policy.uses_obs else None
    policy.reset()
    ep = Episode(case, seed, robot_xy=[world.robot_pos])
    while True:
        if record:
            ep.robot_states.append(state.robot)
            ep.human_states.append(state.humans)
        res = world.step(policy.act(state, obs))
        state = world.state()
        ep.rewards.append(res.reward)
        ep.rewards_crowdnav.append(res.reward_crowdnav)
        ep.d_min.append(res.d_min)
        ep.robot_xy.append(world.robot_pos)
        if record:
            ep.actions.append(world.robot_vel)
        if res.done:
            ep.event = res.event
            if record:
                ep.robot_states.append(state.robot)
                ep.human_states.append(state.humans)
            return ep
        if policy.uses_obs:
            obs = frames.push(joint_state(state))


def evaluate(policy: Policy, cfg: CrowdConfig, episodes: int, progress: bool = True,
             extra_config: dict | None = None) -> dict:
    world = CrowdWorld(cfg)
    eps = [run_episode(world, policy, i) for i in tqdm(range(episodes), desc=f"{policy.name} {cfg.scenario}",
                                                       unit="ep", disable=not progress, leave=False)]
    return summarize(eps, cfg, policy.name, policy.train_transitions, extra_config)
