"""Gymnasium wrapper of the 2D crowd world: (3, H, 13) observations, holonomic (vx, vy) actions."""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.reward import COLLISION, SUCCESS, TIMEOUT
from policy.crowd.state import FRAMES, JOINT_DIM, FrameStack, joint_state
from policy.crowd.world import CrowdWorld


class CrowdNavEnv(gym.Env):
    """reset(seed=s) plays episode s; reset(options={"phase": "test", "case": i}) plays test case i.

    info carries the raw world state ("state": CrowdState), the event, d_min and CrowdNav's reward.
    """

    metadata = {"render_modes": []}

    def __init__(self, config: CrowdConfig | None = None):
        self.cfg = config or CrowdConfig()
        self.world = CrowdWorld(self.cfg)
        h, v = self.cfg.human_num, self.cfg.v_pref
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (FRAMES, h, JOINT_DIM), np.float32)
        self.action_space = gym.spaces.Box(-v, v, (2,), np.float64)
        self._frames = FrameStack()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        if "case" in options:
            episode_seed = case_seed(options.get("phase", "test"), int(options["case"]))
        elif seed is not None:
            episode_seed = seed
        else:  # a fresh train-range episode drawn from the env's generator
            episode_seed = case_seed("train", int(self.np_random.integers(0, 2**31 - 1)))
        state = self.world.reset(episode_seed)
        obs = self._frames.reset(joint_state(state))
        return obs, {"state": state, "episode_seed": episode_seed}

    def step(self, action):
        res = self.world.step(action)
        state = self.world.state()
        obs = self._frames.push(joint_state(state))
        terminated = res.event in (SUCCESS, COLLISION)
        truncated = res.event == TIMEOUT
        info = {"state": state, "event": res.event, "d_min": res.d_min,
                "reward_crowdnav": res.reward_crowdnav}
        return obs, res.reward, terminated, truncated, info
