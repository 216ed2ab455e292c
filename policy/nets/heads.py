"""IQL networks (pi, Q, V), each owning its encoder (the paper's eqs. 31-33).

Constructor kwargs are JSON-serialisable, and every net keeps them in `.config`, so a
checkpoint can store {"class": name, "kwargs": config} and rebuild with policy.nets.build.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.distributions import Independent, Normal

from policy.nets.mlp import MLPConfig, MLPEncoder, mlp
from policy.nets.st2 import ST2Config, ST2Encoder

ENCODERS = {"st2": ST2Encoder, "mlp": MLPEncoder}
CONFIGS = {c.kind: c for c in (ST2Config, MLPConfig)}  # each encoder's settings, by the same kind
EncoderConfig = ST2Config | MLPConfig
EncoderSpec = EncoderConfig | dict | None  # a config, a checkpoint's {"kind": ..., **kwargs}, or None: ST2's defaults
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # CORL's IQL


def encoder_config(spec: EncoderSpec) -> EncoderConfig:
    """A typed encoder config from itself, a spec {"kind": ..., **kwargs} (a checkpoint's, a learner's
    override) or None (ST2's defaults)."""
    if spec is None or isinstance(spec, tuple(CONFIGS.values())):
        return spec or ST2Config()
    kwargs = dict(spec)
    kind = kwargs.pop("kind", "st2")
    if kind not in CONFIGS:
        raise ValueError(f"encoder kind {kind!r}: choose one of {', '.join(CONFIGS)}")
    return CONFIGS[kind](**kwargs)


def build_encoder(kind: str, **kwargs) -> nn.Module:
    """kind in {"st2", "mlp"}; kwargs go to the encoder's constructor."""
    return ENCODERS[kind](**encoder_config({"kind": kind, **kwargs}).kwargs())


def _encoder(spec: EncoderSpec) -> tuple[nn.Module, dict]:
    """Build from a config or {"kind": ..., **kwargs}; also return the spec with every default filled
    in, so a checkpoint's config does not depend on later changes of the defaults."""
    cfg = encoder_config(spec)
    return ENCODERS[cfg.kind](**cfg.kwargs()), {"kind": cfg.kind, **cfg.kwargs()}


class _Net(nn.Module):
    """Encoder + ReLU MLP head with n_hidden layers of `hidden` units ("2-layer MLP" as in IQL)."""

    def __init__(self, in_extra: int, out_dim: int, encoder: EncoderSpec, hidden: int, n_hidden: int, **config):
        super().__init__()
        self.encoder, enc_spec = _encoder(encoder)
        self.config = dict(**config, encoder=enc_spec, hidden=hidden, n_hidden=n_hidden)
        self.head = mlp([self.encoder.out_dim + in_extra, *[hidden] * n_hidden, out_dim])


class GaussianPolicy(_Net):
    """pi(a|s) = N(mean(s), diag(exp(log_std))); mean raw (no tanh), log_std state-independent."""

    def __init__(self, act_dim: int = 2, encoder: EncoderSpec = None, hidden: int = 256, n_hidden: int = 2):
        super().__init__(0, act_dim, encoder, hidden, n_hidden, act_dim=act_dim)
        self.log_std = nn.Parameter(torch.zeros(act_dim))

    def mean_log_std(self, x: torch.Tensor, r: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        return self.head(self.encoder(x, r)), self.log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def forward(self, x: torch.Tensor, r: torch.Tensor | None = None) -> Independent:
        mean, log_std = self.mean_log_std(x, r)
        return Independent(Normal(mean, log_std.exp(), validate_args=False), 1, validate_args=False)

    def log_prob(self, x: torch.Tensor, r: torch.Tensor | None, a: torch.Tensor) -> torch.Tensor:
        """(B,) log pi(a|s) in closed form: the same value as forward(x, r).log_prob(a), fewer ops."""
        mean, log_std = self.mean_log_std(x, r)
        z = (a - mean) * torch.exp(-log_std)
        return -0.5 * (z * z).sum(-1) - log_std.sum() - 0.5 * math.log(2 * math.pi) * a.shape[-1]

    @torch.no_grad()
    def act(self, x: torch.Tensor, r: torch.Tensor | None = None) -> torch.Tensor:
        """Deterministic action: the mean, (B, act_dim)."""
        return self.head(self.encoder(x, r))


class QNet(_Net):
    """Q(s, a) = f([encoder(s), a]) -> (B,)."""

    def __init__(self, act_dim: int = 2, encoder: EncoderSpec = None, hidden: int = 256, n_hidden: int = 2):
        super().__init__(act_dim, 1, encoder, hidden, n_hidden, act_dim=act_dim)

    def forward(self, x: torch.Tensor, r: torch.Tensor | None, a: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.encoder(x, r), a], dim=1)).squeeze(-1)


class VNet(_Net):
    """V(s) = f(encoder(s)) -> (B,)."""

    def __init__(self, encoder: EncoderSpec = None, hidden: int = 256, n_hidden: int = 2):
        super().__init__(0, 1, encoder, hidden, n_hidden)

    def forward(self, x: torch.Tensor, r: torch.Tensor | None = None) -> torch.Tensor:
        return self.head(self.encoder(x, r)).squeeze(-1)


class TwinQ(nn.Module):
    """Two independent QNets (own encoders); forward returns (q1, q2), each (B,)."""

    def __init__(self, act_dim: int = 2, encoder: EncoderSpec = None, hidden: int = 256, n_hidden: int = 2):
        super().__init__()
        self.q1, self.q2 = (QNet(act_dim, encoder, hidden, n_hidden) for _ in range(2))
        self.config = dict(self.q1.config)

    def forward(self, x: torch.Tensor, r: torch.Tensor | None, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.q1(x, r, a), self.q2(x, r, a)
