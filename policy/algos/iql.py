"""Implicit Q-Learning (Kostrikov et al. 2022), the paper's eqs. 9-11 and Algorithm 2.

    V:  expectile regression of min(Q_target1, Q_target2)(s, a) - V(s), expectile tau   (eq. 9)
    Q:  (Q_i(s, a) - [r + (1 - terminal) gamma V(s')])^2 for both Q's                   (eq. 10)
    pi: -exp(beta (Q_target - V)) log pi(a | s), the weight clipped at exp_clip          (eq. 11)
    Q_target <- Polyak average of Q

ST2-ORL and the IQL baseline differ only in their encoders (`encoder`).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import torch

from policy.crowd.config import CrowdConfig
from policy.crowd.reward import GAMMA_HELP, step_discount
from policy.nets import EncoderConfig, GaussianPolicy, ST2Config, TwinQ, VNet, encoder_config
from policy.util.errors import SettingError, UserError
from policy.util.settings import setting


@dataclass(frozen=True)
class IQLConfig:
    tau: float = setting(0.8, "IQL expectile (default {default}, the paper's)")
    beta: float = setting(100.0, "IQL inverse temperature (default {default}, the paper's)")
    exp_clip: float = setting(100.0, "clip of exp(beta * advantage) (default {default}, CORL's)")
    gamma: float = setting(0.9, GAMMA_HELP + "; default {default}, the paper's")  # 0.9 ** 0.25 per 0.25 s step
    polyak: float = 0.005  # CORL's target update rate
    lr: float = 5e-4
    batch_size: int = 128
    encoder: EncoderConfig = field(default_factory=ST2Config)  # a learner override's {"kind": ...} dict is read too
    hidden: int = 256
    actor_lr_decay: int = 0  # > 0: the actor's lr falls to 0 by a cosine over this many updates (the IQL authors')

    def __post_init__(self):
        object.__setattr__(self, "encoder", encoder_config(self.encoder))  # frozen: set once, here
        for name, value, ok, bound in (
            ("tau", self.tau, 0 < self.tau < 1, "in (0, 1)"),
            ("beta", self.beta, self.beta > 0, "> 0"),
            ("exp_clip", self.exp_clip, self.exp_clip > 0, "> 0"),
            ("gamma", self.gamma, 0 < self.gamma < 1, "in (0, 1)"),
        ):
            if not ok:  # NaN fails every comparison, so it lands here too
                raise SettingError(IQLConfig, name, f"must be {bound}, got {value}")
        if self.actor_lr_decay < 0:
            raise UserError(f"actor_lr_decay: updates >= 0, got {self.actor_lr_decay}")


def adam(params, lr: float) -> torch.optim.Adam:
    """Adam with its fused kernel where this torch has one for CPU (2.4 and later)."""
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):
        return torch.optim.Adam(params, lr=lr, foreach=True)


def lerp_params(dst: list[torch.Tensor], src: list[torch.Tensor], rate: float) -> None:
    """dst <- dst + rate (src - dst), in place and untracked: a Polyak target or a moving average."""
    with torch.no_grad():
        torch._foreach_lerp_(dst, src, rate)


def expectile_loss(diff: torch.Tensor, tau: float) -> torch.Tensor:
    """mean |tau - 1(diff < 0)| diff^2: an asymmetric square that, for tau > 0.5, fits an upper expectile."""
    weight = torch.where(diff > 0, tau, 1.0 - tau)
    return (weight * diff.square()).mean()


class IQL:
    def __init__(self, cfg: IQLConfig, env: CrowdConfig = CrowdConfig()):
        self.cfg = cfg
        self.gamma = step_discount(cfg.gamma, env.dt, env.v_pref)  # of one step of the dataset's world
        self.actor = GaussianPolicy(encoder=cfg.encoder, hidden=cfg.hidden)
        self.q = TwinQ(encoder=cfg.encoder, hidden=cfg.hidden)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.v = VNet(encoder=cfg.encoder, hidden=cfg.hidden)
        # One Adam over the three networks: Adam is per parameter, so this is three Adams at one lr,
        # stepped by one fused kernel instead of one small op per tensor.
        self.opt = adam(
            [{"params": [*self.v.parameters(), *self.q.parameters()]}, {"params": list(self.actor.parameters())}],
            cfg.lr,
        )
        self._q_params, self._target_params = list(self.q.parameters()), list(self.q_target.parameters())
        self.steps = 0

    def update(self, b: dict) -> dict:
        cfg = self.cfg
        x, r, a = b["x"], b["robot"], b["a"]
        with torch.no_grad():
            q_t = torch.min(*self.q_target(x, r, a))
            target = b["rew"] + (1.0 - b["done"]) * self.gamma * self.v(b["x2"], b["robot2"])

        v = self.v(x, r)
        adv = q_t - v
        v_loss = expectile_loss(adv, cfg.tau)
        q1, q2 = self.q(x, r, a)
        q_loss = 0.5 * ((q1 - target).square().mean() + (q2 - target).square().mean())
        weight = torch.exp(cfg.beta * adv.detach()).clamp(max=cfg.exp_clip)
        actor_loss = -(weight * self.actor.log_prob(x, r, a)).mean()
        # Every loss reads the networks as they were before this update (the target and the weight
        # are detached), and no two losses share a parameter: one backward of the sum gives each
        # network exactly its own gradient, as three separate steps would.
        self.opt.zero_grad(set_to_none=True)
        (v_loss + q_loss + actor_loss).backward()
        if cfg.actor_lr_decay:
            self.opt.param_groups[1]["lr"] = (
                cfg.lr * 0.5 * (1 + math.cos(math.pi * min(self.steps, cfg.actor_lr_decay) / cfg.actor_lr_decay))
            )
        self.opt.step()
        self.steps += 1
        lerp_params(self._target_params, self._q_params, cfg.polyak)
        return {
            "v_loss": v_loss.item(),
            "q_loss": q_loss.item(),
            "actor_loss": actor_loss.item(),
            "adv_mean": adv.mean().item(),
            "weight_clipped": (weight >= cfg.exp_clip).float().mean().item(),
        }

    def to(self, device: str) -> IQL:
        for net in (self.actor, self.q, self.q_target, self.v):
            net.to(device)
        return self

    def state_dict(self) -> dict:
        return {
            "steps": self.steps,
            **{name: getattr(self, name).state_dict() for name in ("actor", "q", "q_target", "v", "opt")},
        }

    def load_state_dict(self, d: dict) -> None:
        self.steps = d["steps"]
        for name in ("actor", "q", "q_target", "v", "opt"):
            getattr(self, name).load_state_dict(d[name])
