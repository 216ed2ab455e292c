"""CrowdNav's value networks V(s) for CADRL, LSTM-RL and SARL (policy.config's sizes).

Each takes (B, H, 13) rotated joint rows (`policy.crowd.state.joint_state`: robot part first,
column 11 the robot-human distance) and returns (B,) values. Inputs are not normalised, as in
CrowdNav.
"""

from __future__ import annotations

import torch
from torch import nn

from policy.nets.mlp import mlp

ROBOT_DIM, JOINT_DIM, DIST = 6, 13, 11


class CADRLValue(nn.Module):
    """An MLP on the joint state of the single nearest human (CrowdNav: mlp_dims 150, 100, 100, 1)."""

    def __init__(self, dims: list[int] | tuple[int, ...] = (150, 100, 100, 1)):
        super().__init__()
        self.config = dict(dims=list(dims))
        self.mlp = mlp([JOINT_DIM, *dims])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        nearest = x[..., DIST].argmin(1)
        row = x.gather(1, nearest[:, None, None].expand(-1, 1, x.shape[-1]))[:, 0]  # exportable for any batch
        return self.mlp(row).squeeze(-1)


class LSTMValue(nn.Module):
    """An LSTM over the humans sorted by descending distance (the nearest is read last); its final
    hidden state joins the robot part in a value MLP (CrowdNav: global_state_dim 50, mlp 150, 100, 100, 1)."""

    def __init__(self, hidden: int = 50, dims: list[int] | tuple[int, ...] = (150, 100, 100, 1)):
        super().__init__()
        self.config = dict(hidden=hidden, dims=list(dims))
        self.lstm = nn.LSTM(JOINT_DIM, hidden, batch_first=True)
        self.mlp = mlp([ROBOT_DIM + hidden, *dims])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        order = x[..., DIST].argsort(1, descending=True)
        x = x.gather(1, order[..., None].expand_as(x))
        _, (h, _) = self.lstm(x)
        return self.mlp(torch.cat([x[:, 0, :ROBOT_DIM], h[0]], dim=1)).squeeze(-1)


class SARLValue(nn.Module):
    """Socially attentive RL (Chen et al. 2019): a pairwise MLP per human, attention scored from each
    embedding and their mean, the weighted sum of the second MLP's features, then a value MLP on
    [robot part, crowd feature]. CrowdNav's sizes: mlp1 150, 100; mlp2 100, 50; attention 100, 100, 1;
    mlp3 150, 100, 100, 1."""

    def __init__(
        self,
        mlp1: list[int] | tuple[int, ...] = (150, 100),
        mlp2: list[int] | tuple[int, ...] = (100, 50),
        attention: list[int] | tuple[int, ...] = (100, 100, 1),
        mlp3: list[int] | tuple[int, ...] = (150, 100, 100, 1),
    ):
        super().__init__()
        self.config = dict(mlp1=list(mlp1), mlp2=list(mlp2), attention=list(attention), mlp3=list(mlp3))
        self.mlp1 = mlp([JOINT_DIM, *mlp1], out_act=nn.ReLU)
        self.mlp2 = mlp([mlp1[-1], *mlp2])
        # The attention MLP reads [e_i, mean_j e_j]; its first layer is split in two so the mean's
        # half is computed once per state instead of once per human (the same function, H times less work).
        self.att_local = nn.Linear(mlp1[-1], attention[0])
        self.att_global = nn.Linear(mlp1[-1], attention[0], bias=False)
        self.att_rest = nn.Sequential(nn.ReLU(), mlp(list(attention)))
        self.mlp3 = mlp([ROBOT_DIM + mlp2[-1], *mlp3])

    def weights(self, x: torch.Tensor, e: torch.Tensor | None = None) -> torch.Tensor:
        """(B, H) attention over the humans."""
        e = self.mlp1(x) if e is None else e
        score = self.att_rest(self.att_local(e) + self.att_global(e.mean(1, keepdim=True))).squeeze(-1)
        return torch.softmax(score, dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        e = self.mlp1(x)
        crowd = (self.weights(x, e).unsqueeze(-1) * self.mlp2(e)).sum(1)
        return self.mlp3(torch.cat([x[:, 0, :ROBOT_DIM], crowd], dim=1)).squeeze(-1)


VALUE_NETS = {"cadrl": CADRLValue, "lstm_rl": LSTMValue, "sarl": SARLValue}
