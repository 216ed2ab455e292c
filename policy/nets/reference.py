"""The ST2 forward on an ST2Encoder's own weights, written the textbook way (batch first, tokens
(B, groups, seq, d), heads split from the channel axis, F.scaled_dot_product_attention): the ground truth
that tests/nets/test_st2.py and scripts/bench/bench_nets.py hold the fast batch-last layout to.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from policy.nets.st2 import AxialBlock, ST2Encoder


def qkv_std(blk: AxialBlock, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """f: (B, G, S, d) -> Q, K, V each (B, G, heads, S, dk), ReLU FCs as in the paper."""
    b, g, s, d = f.shape
    qkv = torch.relu(F.linear(f, blk.qkv.weight, blk.qkv.bias))
    return tuple(t.view(b, g, s, blk.heads, d // blk.heads).transpose(2, 3) for t in qkv.chunk(3, dim=-1))


def block_std(blk: AxialBlock, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """f: (B, G, S, d), attention over S. Returns the block output and the (B, G, heads, S, S) weights."""
    b, g, s, d = f.shape
    q, k, v = qkv_std(blk, f)
    o = F.scaled_dot_product_attention(q, k, v)
    w = torch.softmax(q @ k.transpose(-1, -2) / (d // blk.heads) ** 0.5, dim=-1)
    f = F.linear(o.transpose(2, 3).reshape(b, g, s, d), blk.out.weight, blk.out.bias) + f
    return blk.ff2(torch.relu(blk.ff1(blk.norm(f)))) + f, w


def tokens_std(enc: ST2Encoder, x: torch.Tensor) -> tuple[torch.Tensor, dict]:
    """(B, T, H, F) -> tokens (B, T, H, d) and the weights in ST2Encoder.attention_weights' layout."""
    f = torch.relu(enc.embed(x))
    if enc.pos is not None:
        f = f + enc.pos.squeeze(2).unsqueeze(0)  # (T, 1, 1, d) -> (1, T, 1, d)
    f, ws = block_std(enc.spatial, f)  # groups = frames, sequence = humans
    ft, wt = block_std(enc.temporal, f.transpose(1, 2))  # the paper's transpose: groups = humans
    return ft.transpose(1, 2), {"spatial": ws.transpose(1, 2), "temporal": wt.transpose(1, 2)}


def forward_std(enc: ST2Encoder, x: torch.Tensor, r: torch.Tensor | None) -> torch.Tensor:
    pooled = tokens_std(enc, x)[0].mean(dim=(1, 2))
    return torch.cat([pooled, r], 1) if enc.robot_dim else pooled
