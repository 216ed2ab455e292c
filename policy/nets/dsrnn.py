"""DS-RNN (Liu et al., ICRA 2021): a spatio-temporal graph with the robot as its centre node.

Per step the graph has one temporal edge (the robot's own velocity, along its history) and one
spatial edge per human (the human's position relative to the robot). An edge RNN per edge type
(shared by all spatial edges) carries each edge through time; the robot's temporal-edge state
attends over the spatial-edge states; a node RNN reads the robot's own features, the temporal
edge and the attended humans, and feeds a Gaussian policy over holonomic (vx, vy) and a value
head. The features come from the same goal-frame joint rows as every other policy
(`policy.crowd.state.joint_state`), so the action is in the goal frame too.

Hidden states are one (B, (1 + H) * edge_rnn + node_rnn) tensor per row, so that a runner or a
rollout buffer keeps, drops and zeroes them without knowing their parts.
"""

from __future__ import annotations

import math

import torch
from torch import nn

ROBOT_NODE = [0, 1, 3]  # joint-row columns: d_g, v_pref, r (the goal is (d_g, 0) in this frame)
TEMPORAL = [4, 5]  # the robot's velocity
SPATIAL = [6, 7]  # the human's position relative to the robot


def masked_gru(gru: nn.GRU, x: torch.Tensor, h: torch.Tensor, masks: torch.Tensor):
    """Run `gru` over x (T, B, I) from h (B, D); masks (T, B) is 0 where row b starts a new
    episode at step t, and its hidden state is zeroed there. The sequence is cut only where some
    row resets, so runs without a reset go through the fused GRU at once."""
    T = x.shape[0]
    if T == 1:  # one acting step: the same call as the loop's, without data-dependent cuts (exportable)
        o, h = gru(x, (h * masks[0][:, None])[None])
        return o, h[0]
    cuts = [0, *((masks[1:] == 0).any(1).nonzero().flatten() + 1).tolist(), T]
    out, h = [], h[None]
    for a, b in zip(cuts[:-1], cuts[1:]):
        o, h = gru(x[a:b], h * masks[a][None, :, None])
        out.append(o)
    return torch.cat(out), h[0]


class DSRNN(nn.Module):
    """The DS-RNN actor-critic. The edge RNNs and the output are half the authors' width (256) so
    that 1 M steps train in about 15 minutes on one CPU core; see docs/deviations.md."""

    def __init__(
        self,
        human_num: int,
        edge_rnn: int = 128,
        node_rnn: int = 128,
        embedding: int = 64,
        attention: int = 64,
        output: int = 128,
    ):
        super().__init__()
        self.config = dict(
            human_num=human_num,
            edge_rnn=edge_rnn,
            node_rnn=node_rnn,
            embedding=embedding,
            attention=attention,
            output=output,
        )
        self.human_num, self.edge_rnn, self.node_rnn = human_num, edge_rnn, node_rnn
        self.temporal_embed = nn.Linear(len(TEMPORAL), embedding)
        self.spatial_embed = nn.Linear(len(SPATIAL), embedding)
        self.temporal_rnn = nn.GRU(embedding, edge_rnn)
        self.spatial_rnn = nn.GRU(embedding, edge_rnn)
        self.attn_query = nn.Linear(edge_rnn, attention)
        self.attn_key = nn.Linear(edge_rnn, attention)
        self.robot_embed = nn.Linear(len(ROBOT_NODE), embedding)
        self.edges_embed = nn.Linear(2 * edge_rnn, embedding)
        self.node_rnn_cell = nn.GRU(2 * embedding, node_rnn)
        self.node_out = nn.Linear(node_rnn, output)
        self.actor = nn.Sequential(nn.Linear(output, output), nn.Tanh(), nn.Linear(output, output), nn.Tanh())
        self.critic = nn.Sequential(nn.Linear(output, output), nn.Tanh(), nn.Linear(output, output), nn.Tanh())
        self.mean = nn.Linear(output, 2)
        self.value = nn.Linear(output, 1)
        self.log_std = nn.Parameter(torch.zeros(2))  # state-independent, as in the authors' DiagGaussian
        for gru in (self.temporal_rnn, self.spatial_rnn, self.node_rnn_cell):  # the authors' GRU init
            for name, param in gru.named_parameters():
                nn.init.orthogonal_(param) if "weight" in name else nn.init.zeros_(param)
        for layer in (*self.actor, *self.critic, self.value):
            if isinstance(layer, nn.Linear):
                nn.init.orthogonal_(layer.weight, math.sqrt(2))
                nn.init.zeros_(layer.bias)
        nn.init.orthogonal_(self.mean.weight, 0.01)  # a near-zero first policy (the IQL/CleanRL rule)
        nn.init.zeros_(self.mean.bias)

    @property
    def hidden_size(self) -> int:
        return (1 + self.human_num) * self.edge_rnn + self.node_rnn

    def initial_hidden(self, n: int) -> torch.Tensor:
        return torch.zeros(n, self.hidden_size)

    def forward(self, joint: torch.Tensor, hidden: torch.Tensor, masks: torch.Tensor):
        """joint (T, B, H, 13) goal-frame rows, hidden (B, hidden_size) before step 0, masks (T, B).

        Returns the action mean (T, B, 2), the value (T, B) and the hidden state after step T-1.
        """
        T, B, H, _ = joint.shape
        e, n = self.edge_rnn, self.node_rnn
        h_edges = hidden[:, : (1 + H) * e].reshape(B, 1 + H, e)
        h_temporal, h_spatial, h_node = h_edges[:, 0], h_edges[:, 1:].reshape(B * H, e), hidden[:, -n:]

        temporal = torch.relu(self.temporal_embed(joint[:, :, 0, TEMPORAL]))  # (T, B, E)
        out_t, h_temporal = masked_gru(self.temporal_rnn, temporal, h_temporal, masks)  # (T, B, e)
        spatial = torch.relu(self.spatial_embed(joint[..., SPATIAL])).reshape(T, B * H, -1)
        out_s, h_spatial = masked_gru(self.spatial_rnn, spatial, h_spatial, masks.repeat_interleave(H, 1))
        out_s = out_s.reshape(T, B, H, e)

        # The robot's temporal edge asks which humans matter: scaled dot-product attention.
        query, keys = self.attn_query(out_t), self.attn_key(out_s)
        weights = torch.softmax((keys * query[:, :, None]).sum(-1) / math.sqrt(query.shape[-1]), dim=-1)
        attended = (weights[..., None] * out_s).sum(2)  # (T, B, e)

        edges = torch.relu(self.edges_embed(torch.cat([out_t, attended], -1)))
        robot = torch.relu(self.robot_embed(joint[:, :, 0, ROBOT_NODE]))
        out_n, h_node = masked_gru(self.node_rnn_cell, torch.cat([robot, edges], -1), h_node, masks)
        x = self.node_out(out_n)
        hidden = torch.cat([h_temporal[:, None], h_spatial.reshape(B, H, e)], 1).reshape(B, -1)
        hidden = torch.cat([hidden, h_node], 1)
        return self.mean(self.actor(x)), self.value(self.critic(x)).squeeze(-1), hidden
