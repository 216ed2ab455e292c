"""Behaviour cloning: the Gaussian policy's maximum likelihood on the dataset's actions."""

from __future__ import annotations

from dataclasses import dataclass, field

from policy.algos.iql import adam
from policy.nets import EncoderConfig, GaussianPolicy, ST2Config, encoder_config


@dataclass(frozen=True)
class BCConfig:
    lr: float = 5e-4  # the paper's learning rate for every network
    batch_size: int = 128  # the paper's batch
    encoder: EncoderConfig = field(default_factory=ST2Config)  # a learner override's {"kind": ...} dict is read too
    hidden: int = 256

    def __post_init__(self):
        object.__setattr__(self, "encoder", encoder_config(self.encoder))  # frozen: set once, here


class BC:
    def __init__(self, cfg: BCConfig):
        self.cfg = cfg
        self.actor = GaussianPolicy(encoder=cfg.encoder, hidden=cfg.hidden)
        self.opt = adam(self.actor.parameters(), cfg.lr)

    def update(self, b: dict) -> dict:
        loss = -self.actor.log_prob(b["x"], b["robot"], b["a"]).mean()
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        return {"actor_loss": loss.item()}

    def to(self, device: str) -> BC:
        self.actor.to(device)
        return self

    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "opt": self.opt.state_dict()}

    def load_state_dict(self, d: dict) -> None:
        self.actor.load_state_dict(d["actor"])
        self.opt.load_state_dict(d["opt"])
