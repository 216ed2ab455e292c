"""The reaction policies: CrowdNav's ORCA robot, and Algorithm 1's noisy behaviour policy around it."""

from __future__ import annotations

import numpy as np

from policy.agents.base import Policy, Wrapper
from policy.crowd.config import CrowdConfig
from policy.crowd.orca import RobotORCA
from policy.crowd.state import GOAL, POS, VEL, CrowdState
from policy.util.errors import UserError


class OrcaPolicy(Policy):
    """CrowdNav's ORCA robot with a safety space (the paper uses 0.2, as in its dataset)."""

    name = "orca"
    uses_obs = False
    lockstep = 16  # RVO2 answers row by row; a few worlds at a time keep them in cache (500: 25% slower)

    def __init__(self, cfg: CrowdConfig, safety_space: float = 0.2):
        self.cfg, self.safety_space = cfg, safety_space
        # RVO2 gets every agent's position and velocity on each call, so one simulator serves all rows.
        self._orca = RobotORCA(cfg, np.full(cfg.human_num, cfg.radius), safety_space)

    def act(self, state: CrowdState, obs=None) -> np.ndarray:
        out = np.empty((len(state.robot), 2))
        for i, (r, h) in enumerate(zip(state.robot.tolist(), state.humans.tolist())):
            out[i] = self._orca.act(r[POS], r[VEL], r[GOAL], [q[0:2] for q in h], [q[2:4] for q in h])
        return out


class NoisyPolicy(Wrapper):
    """Algorithm 1's behaviour policy: the wrapped action plus N(0, std) on each component.

    Each row (episode) draws from its own generator, so an episode's noise does not depend on
    which other episodes share its batch. The world clips the norm to v_pref, so the executed
    (stored) action is the clipped one.
    """

    def __init__(self, policy: Policy, std: float, rngs: list[np.random.Generator]):
        if not (np.isfinite(std) and std >= 0):
            raise UserError(f"noise std: must be >= 0, got {std!r}")
        super().__init__(policy)
        self.name, self.std, self.rngs = f"{policy.name}+noise", std, list(rngs)

    def reset(self, n: int) -> None:
        if n != len(self.rngs):
            raise ValueError(f"NoisyPolicy has {len(self.rngs)} generators, reset asked for {n} episodes")
        super().reset(n)

    def keep(self, mask: np.ndarray) -> None:
        self.rngs = [g for g, k in zip(self.rngs, mask) if k]
        super().keep(mask)

    def act(self, state: CrowdState, obs) -> np.ndarray:
        a = self.inner.act(state, obs)
        return a + np.array([g.normal(0.0, self.std, 2) for g in self.rngs])
