"""A trained actor network as a batched `Policy`: features in, the mean action (world frame) out."""
from __future__ import annotations

import numpy as np
import torch

from policy.agents import Policy
from policy.crowd.state import FRAMES, CrowdState, from_goal_frame
from policy.features import ObsSpec, robot_part, select


class LearnedPolicy(Policy):
    """Deterministic (the Gaussian's mean) acting from the spec's inputs.

    The network acts in the observation's goal frame; the action is rotated back to the world
    frame here. The robot's past states are kept per row for `ObsSpec.ego_history`.
    """

    def __init__(self, actor: torch.nn.Module, spec: ObsSpec, mean: np.ndarray, scale: np.ndarray,
                 name: str = "learned", train_transitions: int | None = None, device: str = "cpu"):
        self.actor = actor.to(device).eval()
        self.spec, self.name, self.train_transitions, self.device = spec, name, train_transitions, device
        self.mean = torch.as_tensor(mean, device=device)
        self.scale = torch.as_tensor(scale, device=device)
        self._robot_hist = None

    def reset(self, n: int) -> None:
        self._robot_hist = None

    def keep(self, mask: np.ndarray) -> None:
        self._robot_hist = self._robot_hist[mask]

    def inputs(self, obs: np.ndarray, robot_hist: np.ndarray | None) -> torch.Tensor:
        x = torch.from_numpy(select(obs, robot_hist, self.spec)).to(self.device)
        return (x - self.mean) * self.scale

    def act(self, state: CrowdState, obs: np.ndarray) -> np.ndarray:
        robot = np.asarray(state.robot, np.float32)
        if self._robot_hist is None:  # eq. 14's padding: the first state fills every frame
            self._robot_hist = np.repeat(robot[:, None], FRAMES, axis=1)
        else:
            self._robot_hist = np.concatenate([self._robot_hist[:, 1:], robot[:, None]], axis=1)
        with torch.inference_mode():
            x = self.inputs(obs, self._robot_hist)
            uv = self.actor.act(x, robot_part(x)).cpu().numpy().astype(float)
        return self.to_world(uv, state.robot)

    def to_world(self, action: np.ndarray, robot: np.ndarray) -> np.ndarray:
        """The network's action is in the goal frame (scripts/ablate.py overrides this)."""
        return from_goal_frame(action, robot)
