"""Gymnasium wrapper of the 2D crowd world: (3, H, 13) observations, holonomic (vx, vy) actions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from policy.crowd.config import SEED_CAPACITY, CrowdConfig, case_seed
from policy.crowd.reward import COLLISION, SUCCESS, TIMEOUT
from policy.crowd.state import FRAMES, JOINT_DIM, FrameStack, joint_state
from policy.crowd.world import CrowdWorld


class CrowdNavEnv(gym.Env):
    """A training episode on every reset; reset(options={"phase": "val" | "test", "case": i}) plays case i.

    As in gymnasium, reset(seed=s) seeds the generator that draws the training episodes, so training
    code that seeds its env never lands on a validation or test case. reset's info holds the raw world
    state ("state": CrowdState) and "episode_seed"; step's the state, event, d_min and CrowdNav's reward.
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
        elif "phase" in options:
            raise ValueError(f"options: phase {options['phase']!r} needs a case, e.g. {{'phase': 'val', 'case': 3}}")
        else:
            episode_seed = case_seed("train", int(self.np_random.integers(0, SEED_CAPACITY["train"])))
        state = self.world.reset(episode_seed)
        obs = self._frames.reset(joint_state(state))
        return obs, {"state": state, "episode_seed": episode_seed}

    def step(self, action):
        res = self.world.step(action)
        state = self.world.state()
        obs = self._frames.push(joint_state(state))
        terminated = res.event in (SUCCESS, COLLISION)
        truncated = res.event == TIMEOUT
        info = {"state": state, "event": res.event, "d_min": res.d_min, "reward_crowdnav": res.reward_crowdnav}
        return obs, res.reward, terminated, truncated, info
