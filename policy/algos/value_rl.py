"""CADRL, LSTM-RL and SARL trained as CrowdNav trains them (train.config, policy.config).

1. Imitation: `il_episodes` ORCA episodes (safety space 0.15); every state of an episode that ends
   in the goal or a collision is stored with its discounted return as the value target; V is
   fitted for `il_epochs` epochs (SGD, momentum 0.9, lr 0.01, batch 100).
2. RL: epsilon-greedy lookahead episodes (epsilon 0.5 -> 0.1 over 4,000 episodes); each stored state
   gets r + gamma_bar * V_target(s_next) at the time it is stored (CrowdNav's rule: targets are fixed
   in the replay memory, capacity 100k), and `train_batches` batches of 100 follow every episode.
   The target network is copied every 50 episodes; lr 1e-3.

Episodes are sampled `lockstep` at a time (one batched lookahead serves them all), followed by
their `lockstep * train_batches` updates: the same counts as CrowdNav's one-at-a-time loop, with a
policy up to `lockstep` episodes staler. Every environment transition, demonstrations included,
is counted for Efficiency. Validation cases only select the shipped network.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from policy.agents.lookahead import LOOKAHEADS, ValuePolicy
from policy.algos.online import check_online
from policy.crowd.config import CrowdConfig
from policy.crowd.reward import COLLISION, GAMMA_HELP, SUCCESS, step_discount
from policy.crowd.state import CrowdState, joint_state
from policy.nets import VALUE_NETS
from policy.util.errors import SettingError, UserError, check_counts
from policy.util.settings import setting


@dataclass
class ValueRLConfig:
    algo: str = "sarl"
    lookahead: str = setting(
        "query_env",
        "how the lookahead predicts the humans in training: the world's true next step (query_env, CrowdNav's) or "
        "constant velocity (cv)",
        choices=LOOKAHEADS,
    )
    gamma: float = setting(0.9, GAMMA_HELP + "; default {default}, CrowdNav's")
    il_episodes: int = setting(3_000, "ORCA demonstration episodes")
    il_epochs: int = 50
    il_lr: float = 0.01
    il_safety_space: float = 0.15
    rl_episodes: int = setting(10_000, "RL episodes after imitation", flag="--episodes")
    rl_lr: float = 1e-3
    train_batches: int = setting(100, "value updates (batch 100) after each RL episode")
    batch_size: int = 100
    capacity: int = 100_000
    target_update: int = 50  # episodes between target-network copies
    eps_start: float = 0.5
    eps_end: float = 0.1
    eps_decay: int = 4_000
    lockstep: int = 10  # episodes sampled together
    eval_every: int = setting(1_000, "RL episodes between validation runs")
    eval_cases: int = setting(100, "validation cases 0..N-1 behind each selection")
    seed: int = setting(0, "network initialisation, exploration and the training episodes")
    save_every_s: float = 120.0

    def __post_init__(self):
        if self.algo not in VALUE_NETS:
            raise UserError(f"--algo: unknown {self.algo!r}; choose one of {', '.join(VALUE_NETS)}")
        if self.lookahead not in LOOKAHEADS:
            raise SettingError(
                ValueRLConfig, "lookahead", f"unknown {self.lookahead!r}; choose one of {', '.join(LOOKAHEADS)}"
            )
        check_counts(self, il_episodes=1, rl_episodes=0, train_batches=1, il_epochs=1, eval_every=1)
        check_online(self)

    def epsilon(self, episode: int) -> float:
        if episode < self.eps_decay:
            return self.eps_start + (self.eps_end - self.eps_start) / self.eps_decay * episode
        return self.eps_end


class ReplayMemory:
    """CrowdNav's ring buffer of (joint rows, value target) pairs."""

    def __init__(self, capacity: int, human_num: int):
        self.x = torch.zeros(capacity, human_num, 13)
        self.y = torch.zeros(capacity)
        self.capacity, self.pos, self.size = capacity, 0, 0

    def push(self, x: np.ndarray, y: np.ndarray) -> None:
        """Append rows, overwriting the oldest; more rows than the capacity keep the newest."""
        n = len(x)
        x, y = x[-self.capacity :], y[-self.capacity :]
        idx = (self.pos + n - len(x) + np.arange(len(x))) % self.capacity
        self.x[idx], self.y[idx] = torch.from_numpy(x.astype(np.float32)), torch.from_numpy(y.astype(np.float32))
        self.pos, self.size = (self.pos + n) % self.capacity, min(self.capacity, self.size + n)

    def state_dict(self) -> dict:
        return {"x": self.x[: self.size].clone(), "y": self.y[: self.size].clone(), "pos": self.pos}

    def load_state_dict(self, d: dict) -> None:
        self.size, self.pos = len(d["y"]), d["pos"]
        self.x[: self.size], self.y[: self.size] = d["x"], d["y"]


def returns(rewards: np.ndarray, gamma_bar: float) -> np.ndarray:
    """The imitation target of each state: its discounted return to the end of the episode."""
    out, g = np.empty(len(rewards)), 0.0
    for i in range(len(rewards) - 1, -1, -1):
        g = rewards[i] + gamma_bar * g
        out[i] = g
    return out


def episode_states(ep) -> np.ndarray:
    """(T + 1, H, 13) joint rows of the states before each action and the final one."""
    return joint_state(CrowdState(np.array(ep.robot_states), np.array(ep.human_states))).astype(np.float32)


class ValueRL:
    """The network, its target copy, the optimiser and the replay memory."""

    def __init__(self, cfg: ValueRLConfig, env: CrowdConfig):
        self.cfg, self.env = cfg, env
        self.gamma_bar = step_discount(cfg.gamma, env.dt, env.v_pref)
        torch.manual_seed(cfg.seed)
        self.net = VALUE_NETS[cfg.algo]()
        self.target = copy.deepcopy(self.net)
        self.memory = ReplayMemory(cfg.capacity, env.human_num)
        self.set_lr(cfg.il_lr)

    def set_lr(self, lr: float) -> None:
        self.opt = torch.optim.SGD(self.net.parameters(), lr=lr, momentum=0.9)

    def update(self, idx: torch.Tensor) -> float:
        self.net.train()
        loss = torch.nn.functional.mse_loss(self.net(self.memory.x[idx]), self.memory.y[idx])
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return loss.item()

    def store(self, episodes, imitation: bool) -> None:
        """CrowdNav keeps the episodes that end in the goal or a collision (not timeouts)."""
        for ep in episodes:
            if ep.event not in (SUCCESS, COLLISION):
                continue
            x, rew = episode_states(ep), np.asarray(ep.rewards)
            if imitation:
                y = returns(rew, self.gamma_bar)
            else:  # r + gamma_bar * V_target(s_next); the last state's target is its reward
                with torch.no_grad():
                    v_next = self.target(torch.from_numpy(x[1:-1])).numpy() if len(rew) > 1 else np.zeros(0)
                y = rew + self.gamma_bar * np.append(v_next, 0.0)
            self.memory.push(x[:-1], y)

    def policy(self, lookahead: str, epsilon: float = 0.0, rng=None) -> ValuePolicy:
        return ValuePolicy(
            self.net, self.env, lookahead, name=self.cfg.algo, gamma=self.cfg.gamma, epsilon=epsilon, rng=rng
        )

    def state_dict(self) -> dict:
        return {
            "net": self.net.state_dict(),
            "target": self.target.state_dict(),
            "opt": self.opt.state_dict(),
            "memory": self.memory.state_dict(),
        }

    def load_state_dict(self, d: dict) -> None:
        self.net.load_state_dict(d["net"])
        self.target.load_state_dict(d["target"])
        self.opt.load_state_dict(d["opt"])
        self.memory.load_state_dict(d["memory"])
