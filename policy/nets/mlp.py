"""MLP helpers and the IQL baseline's encoder (flattened current frame + robot state)."""

from __future__ import annotations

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


class MLPEncoder(nn.Module):
    """(B, T, H, F) + (B, R) -> (B, out_dim) from the current frame x[:, -1] only.

    hidden=() (default) is the plain IQL baseline: the raw flattened state goes straight
    to the heads' MLPs. Non-empty hidden adds ReLU layers here.
    """

    def __init__(
        self, n_humans: int, n_features: int = 13, robot_dim: int = 6, hidden: list[int] | tuple[int, ...] = ()
    ):
        super().__init__()
        hidden = list(hidden)
        self.config = dict(n_humans=n_humans, n_features=n_features, robot_dim=robot_dim, hidden=hidden)
        self.robot_dim = robot_dim
        in_dim = n_humans * n_features + robot_dim
        self.net = mlp([in_dim, *hidden], out_act=nn.ReLU) if hidden else nn.Identity()
        self.out_dim = hidden[-1] if hidden else in_dim

    def forward(self, x: torch.Tensor, r: torch.Tensor | None = None) -> torch.Tensor:
        s = x[:, -1].flatten(1)
        return self.net(torch.cat([s, r], dim=1) if self.robot_dim else s)
