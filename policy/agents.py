"""Robot policies behind one interface, so every world and every command runs any of them.

A policy sees the world-frame `CrowdState` and the (3, H, 13) feature stack made from it; reaction
methods (ORCA) read the former, learned ones the latter.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from policy.crowd.config import CrowdConfig
from policy.crowd.orca import RobotORCA
from policy.crowd.state import CrowdState


class Policy(Protocol):
    name: str
    train_transitions: int | None  # for the paper's Efficiency metric; None for ORCA
    uses_obs: bool                 # False lets runners skip building the feature stack

    def reset(self) -> None: ...

    def act(self, state: CrowdState, obs: np.ndarray) -> np.ndarray: ...


class OrcaPolicy:
    """CrowdNav's ORCA robot with a safety space (the paper uses 0.2, as in its dataset)."""

    train_transitions = None
    uses_obs = False

    def __init__(self, cfg: CrowdConfig, safety_space: float = 0.2):
        self.name = "orca"
        self.cfg, self.safety_space = cfg, safety_space
        self._orca = RobotORCA(cfg, np.full(cfg.human_num, cfg.radius), safety_space)

    def reset(self) -> None:
        pass

    def act(self, state: CrowdState, obs: np.ndarray) -> np.ndarray:
        r, h = state.robot.tolist(), state.humans.tolist()
        return self._orca.act(r[0:2], r[2:4], r[5:7], [q[0:2] for q in h], [q[2:4] for q in h])


class NoisyPolicy:
    """Algorithm 1's behaviour policy: the wrapped action plus N(0, std) on each component.

    The world clips the norm to v_pref, so the executed (stored) action is the clipped one.
    """

    def __init__(self, policy: Policy, std: float, rng: np.random.Generator):
        if not (np.isfinite(std) and std >= 0):
            raise ValueError(f"noise std: must be >= 0, got {std!r}")
        self.policy, self.std, self.rng = policy, std, rng
        self.name, self.uses_obs = f"{policy.name}+noise", policy.uses_obs
        self.train_transitions = policy.train_transitions

    def reset(self) -> None:
        self.policy.reset()

    def act(self, state: CrowdState, obs: np.ndarray) -> np.ndarray:
        vx, vy = self.policy.act(state, obs)
        nx, ny = self.rng.normal(0.0, self.std, 2)
        return vx + nx, vy + ny


POLICY_NAMES = ("orca",)


def make_policy(name: str, cfg: CrowdConfig, safety_space: float = 0.2) -> Policy:
    if name == "orca":
        return OrcaPolicy(cfg, safety_space)
    raise ValueError(f"--policy: unknown {name!r}; this version has {', '.join(POLICY_NAMES)} "
                     "(learned checkpoints come with training)")
