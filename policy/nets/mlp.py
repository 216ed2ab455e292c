"""MLP helpers and the IQL baseline's encoder (flattened current frame + robot state)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import ClassVar

import torch
from torch import nn


def mlp(sizes: list[int] | tuple[int, ...], out_act: type[nn.Module] | None = None) -> nn.Sequential:
    """Linear layers through `sizes` with ReLU between them (none after the last unless out_act)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    if out_act is not None:
        layers.append(out_act())
    return nn.Sequential(*layers)


@dataclass(frozen=True)
class MLPConfig:
    """MLPEncoder's settings: its constructor's keyword arguments, and a checkpoint's encoder spec."""

    kind: ClassVar[str] = "mlp"
    n_humans: int
    n_features: int = 13
    robot_dim: int = 6
    hidden: tuple[int, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "hidden", tuple(self.hidden))  # a spec read from JSON holds a list

    def kwargs(self) -> dict:
        """The constructor's keyword arguments, JSON-serialisable."""
        return {**asdict(self), "hidden": list(self.hidden)}


class MLPEncoder(nn.Module):
    """(B, T, H, F) + (B, R) -> (B, out_dim) from the current frame x[:, -1] only.

    hidden=() (default) is the plain IQL baseline: the raw flattened state goes straight
    to the heads' MLPs. Non-empty hidden adds ReLU layers here.
    """

    def __init__(self, **kwargs):  # MLPConfig's fields: a checkpoint's spec rebuilds the encoder
        super().__init__()
        cfg = MLPConfig(**kwargs)
        n_humans, n_features, robot_dim, hidden = cfg.n_humans, cfg.n_features, cfg.robot_dim, list(cfg.hidden)
        self.config = cfg.kwargs()
        self.robot_dim = robot_dim
        in_dim = n_humans * n_features + robot_dim
        self.net = mlp([in_dim, *hidden], out_act=nn.ReLU) if hidden else nn.Identity()
        self.out_dim = hidden[-1] if hidden else in_dim

    def forward(self, x: torch.Tensor, r: torch.Tensor | None = None) -> torch.Tensor:
        s = x[:, -1].flatten(1)
        return self.net(torch.cat([s, r], dim=1) if self.robot_dim else s)
