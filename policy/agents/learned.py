"""A trained actor network as a batched `Policy`: features in, the mean action (world frame) out."""

from __future__ import annotations

import numpy as np
import torch

from policy.agents.base import Policy
from policy.agents.features import ObsSpec, robot_part, select
from policy.crowd.state import FRAMES, CrowdState, from_goal_frame, joint_state


class LearnedPolicy(Policy):
    """Deterministic (the Gaussian's mean) acting from the spec's inputs.

    The network acts in the observation's goal frame; the action is rotated back to the world
    frame here. The robot's past states are kept per row for `ObsSpec.ego_history`.
    """

    def __init__(
        self,
        actor: torch.nn.Module,
        spec: ObsSpec,
        mean: np.ndarray,
        scale: np.ndarray,
        name: str = "learned",
        train_transitions: int | None = None,
        device: str = "cpu",
    ):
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
        """The network's action is in the goal frame (scripts/research/ablate.py overrides this)."""
        return from_goal_frame(action, robot)


class RecurrentPolicy(Policy):
    """A recurrent actor-critic (DS-RNN) acting with its mean action; one hidden state per row.

    It reads the world-frame state (its joint rows, not the frame stack): its memory is the RNN's.
    """

    uses_obs = False
    remembers_rows = "one edge RNN per human row"  # policy.agents.nearest refuses it

    def __init__(self, net: torch.nn.Module, name: str = "dsrnn", train_transitions: int | None = None):
        self.net, self.name, self.train_transitions = net.eval(), name, train_transitions
        self.hidden = None

    def reset(self, n: int) -> None:
        self.hidden = self.net.initial_hidden(n)

    def keep(self, mask: np.ndarray) -> None:
        self.hidden = self.hidden[torch.from_numpy(np.asarray(mask, bool))]

    def act(self, state: CrowdState, obs=None) -> np.ndarray:
        joint = torch.from_numpy(joint_state(state).astype(np.float32))[None]
        with torch.inference_mode():
            mean, _, self.hidden = self.net(joint, self.hidden, torch.ones(1, len(joint[0])))
        return from_goal_frame(mean[0].numpy().astype(float), state.robot)
