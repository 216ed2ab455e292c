"""ST2 encoder: the paper's spatial-temporal state transformer (eqs. 14-33).

Layout. The residual stream is kept as (N, d) with the N = T*H*B tokens ordered
(t, h, b): batch last. The Q/K/V GEMM writes its output transposed, (3d, N), i.e.
(heads, dk, T, H, B), so the attention is a multiply-sum per key whose every
kernel runs over contiguous batch memory, with a hand-written backward. On one CPU
thread this is faster than bmm on the thousands of tiny (H x H) matrices, and the
whole encoder faster than an nn.MultiheadAttention one (fwd+bwd, batch 128;
scripts/bench/bench_nets.py prints both);
what is left is mostly the GEMMs, which scale with d^2. The transposes between the
two layouts are absorbed by the GEMMs (mm of a transposed view costs nothing), so
there is no explicit permute in a block. LayerNorm, FNN and residuals stay in the
native (N, d) layout.

The maths is standard scaled dot-product attention (tests/nets/test_st2.py checks
it against F.scaled_dot_product_attention on the same Q/K/V).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import ClassVar

import torch
import torch.nn.functional as F
from torch import nn

# token axis (0 = T, 1 = H) of the (heads, dk, T, H, B) attention layout, + 2
_SEQ_DIM = {"spatial": 3, "temporal": 2}


def attend(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, seq_dim: int, bias: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """softmax(Q K^T / sqrt(dk) + bias) V over axis `seq_dim` of (heads, dk, T, H, B) tensors.

    Returns the output (same shape as q) and the weights, shaped (heads, T, H, B)
    with the query axis at seq_dim - 1 and a key axis inserted right after it:
    spatial (heads, T, Hq, Hk, B), temporal (heads, Tq, Tk, H, B). `bias` broadcasts to the
    weights (a key mask: 0 or MASKED).
    """
    return _Attention.apply(q, k, v, seq_dim, bias)


MASKED = -1e9  # a key's score bias: its weight underflows to exactly 0 (a query keeps its own key)


class _Attention(torch.autograd.Function):
    """`attend` with a hand-written backward, one key at a time.

    Broadcasting all (query, key) pairs at once builds (heads, dk, T, H, H, B) intermediates
    (1.7 MB at H = 6, 4 MB at H = 9) that autograd keeps and re-reads; looping over the H (or T)
    keys keeps every intermediate at the size of q, inside the cache, and the backward needs only
    q, k, v and the weights (scripts/bench/bench_nets.py times both).
    Only the output is differentiable: the weights are for reading.
    """

    @staticmethod
    def forward(ctx, q, k, v, s: int, bias=None):
        n, scale = q.shape[s], 1.0 / math.sqrt(q.shape[1])
        scores = torch.stack([(q * k.narrow(s, j, 1)).sum(1) for j in range(n)], dim=s)  # contract dk per key
        scores.mul_(scale)
        w = torch.softmax(scores if bias is None else scores.add_(bias), dim=s)
        out = torch.zeros_like(q)
        for j in range(n):
            out.addcmul_(w.select(s, j).unsqueeze(1), v.narrow(s, j, 1))
        ctx.save_for_backward(q, k, v, w)
        ctx.s, ctx.scale = s, scale
        ctx.mark_non_differentiable(w)
        return out, w

    @staticmethod
    def backward(ctx, d_out, _d_w):
        q, k, v, w = ctx.saved_tensors
        s, n = ctx.s, q.shape[ctx.s]
        d_w = torch.stack([(d_out * v.narrow(s, j, 1)).sum(1) for j in range(n)], dim=s)
        d_v = torch.cat([(w.select(s, j).unsqueeze(1) * d_out).sum(s, keepdim=True) for j in range(n)], dim=s)
        d_scores = w * (d_w - (w * d_w).sum(s, keepdim=True))  # the softmax's backward
        d_scores.mul_(ctx.scale)
        d_q = torch.zeros_like(q)
        for j in range(n):
            d_q.addcmul_(d_scores.select(s, j).unsqueeze(1), k.narrow(s, j, 1))
        d_k = torch.cat([(d_scores.select(s, j).unsqueeze(1) * q).sum(s, keepdim=True) for j in range(n)], dim=s)
        return d_q, d_k, d_v, None, None  # a constant bias: the softmax's backward is the same


class AxialBlock(nn.Module):
    """One MSA + FNN block over one token axis (spatial: eqs. 15-20, temporal: 24-29).

    f' = f_o(MSA(relu(f_q f), relu(f_k f), relu(f_v f))) + f ;  out = FNN(LN(f')) + f'
    No norm before the attention and none after the FNN: the paper's eqs. 19-20.
    """

    def __init__(self, d: int, heads: int, d_ff: int, axis: str):
        super().__init__()
        if heads < 1 or d % heads:  # a checkpoint's kwargs reach here: a one-line refusal, not a ZeroDivisionError
            raise ValueError(f"heads must be >= 1 and divide d = {d}, got {heads}")
        self.heads, self.seq_dim = heads, _SEQ_DIM[axis]
        self.qkv = nn.Linear(d, 3 * d)  # f_q, f_k, f_v stacked: one GEMM, same maths as three FCs
        self.out = nn.Linear(d, d)  # f_o merges the heads
        self.norm = nn.LayerNorm(d)
        self.ff1, self.ff2 = nn.Linear(d, d_ff), nn.Linear(d_ff, d)
        self.weights: torch.Tensor | None = None  # last attention map (detached, internal layout)

    def forward(self, f: torch.Tensor, shape: tuple[int, int, int], real: torch.Tensor | None = None) -> torch.Tensor:
        """f: (N, d) tokens ordered (t, h, b); shape = (T, H, B); `real` (T, H, B) bool: the tokens
        that are humans (None: all), the only keys a query reads."""
        d = f.shape[1]
        # (3d, N) = W f^T: the GEMM emits the channel-first layout for free.
        qkv = torch.relu(torch.addmm(self.qkv.bias.unsqueeze(1), self.qkv.weight, f.t()))
        q, k, v = qkv.view(3, self.heads, d // self.heads, *shape).unbind(0)
        if real is None:
            o, w = attend(q, k, v, self.seq_dim)
        else:  # (T, H, B) -> the weights' (heads, T, Hq, Hk, B) or (heads, Tq, Tk, H, B), per key
            keys = real.unsqueeze(self.seq_dim - 2).unsqueeze(0)
            o, w = attend(q, k, v, self.seq_dim, torch.where(keys, 0.0, MASKED))
        self.weights = w.detach()
        f = F.linear(o.view(d, -1).t(), self.out.weight, self.out.bias) + f  # eq. 19
        return self.ff2(torch.relu(self.ff1(self.norm(f)))) + f  # eq. 20


@dataclass(frozen=True)
class ST2Config:
    """ST2Encoder's settings: its constructor's keyword arguments, and a checkpoint's encoder spec."""

    kind: ClassVar[str] = "st2"
    n_features: int = 13
    robot_dim: int = 6
    d: int = 32
    heads: int = 4
    d_ff: int = 64
    frames: int = 3
    temporal_pos: bool = False
    mask_col: int | None = None  # the unseen-row flag's column (ObsSpec.mask_unseen); None: every row is seen

    def kwargs(self) -> dict:
        """The constructor's keyword arguments, JSON-serialisable; a mask of None is left out, so that a
        checkpoint saved before masks existed has the same spec."""
        return {k: v for k, v in asdict(self).items() if not (k == "mask_col" and v is None)}


class ST2Encoder(nn.Module):
    """(B, T, H, F) joint states + (B, R) robot state -> (B, d + R), eqs. 14-33.

    embed (ReLU FC, eq. 14) -> spatial block (attention over the H humans of each
    frame) -> temporal block (over the T frames of each human) -> mean over all
    T*H tokens, concatenated with the robot state (eqs. 31-33).

    Defaults (the paper gives no sizes): d=32 because the step time is GEMM-bound and
    grows ~2.1x per doubling of d, and d=16 is hardly the "higher dimension" of eq. 14;
    heads=4 (dk=8) since the head count changes the time by < 10%; d_ff=2d since the
    paper's FNN maps to a higher-dimensional space and 4d costs ~17% more.

    `mask_col` (not in the paper, which sees every human): the input column that is 1 on a row the
    sensor does not see (`policy.agents.features.ObsSpec.mask_unseen`). Such a token is no key of either
    attention and no part of the mean, so its content changes nothing; with no human seen at all
    the pooled part is 0.
    """

    def __init__(self, **kwargs):  # ST2Config's fields: a checkpoint's spec rebuilds the encoder
        super().__init__()
        cfg = ST2Config(**kwargs)
        n_features, robot_dim, d, heads, d_ff = cfg.n_features, cfg.robot_dim, cfg.d, cfg.heads, cfg.d_ff
        frames, temporal_pos, mask_col = cfg.frames, cfg.temporal_pos, cfg.mask_col
        self.config = cfg.kwargs()
        self.mask_col = mask_col
        self.robot_dim, self.out_dim = robot_dim, d + robot_dim
        self.embed = nn.Linear(n_features, d)  # f_p
        # Not in the paper: without it the encoder is invariant to the order of the frames.
        self.pos = nn.Parameter(torch.zeros(frames, 1, 1, d)) if temporal_pos else None
        self.spatial = AxialBlock(d, heads, d_ff, "spatial")
        self.temporal = AxialBlock(d, heads, d_ff, "temporal")

    def real(self, x: torch.Tensor) -> torch.Tensor | None:
        """(B, T, H) bool: the rows that are humans (None without a mask column)."""
        return None if self.mask_col is None else x[..., self.mask_col] < 0.5

    def tokens(self, x: torch.Tensor) -> torch.Tensor:
        """Token features f_st before pooling, (B, T, H, d)."""
        b, t, h, _ = x.shape
        real = self.real(x)
        real = None if real is None else real.permute(1, 2, 0)  # (T, H, B), the tokens' order
        f = torch.relu(self.embed(x.permute(1, 2, 0, 3)))  # (T, H, B, d): batch inner for attention
        if self.pos is not None:
            f = f + self.pos
        f = f.reshape(t * h * b, -1)
        f = self.temporal(self.spatial(f, (t, h, b), real), (t, h, b), real)
        return f.view(t, h, b, -1).permute(2, 0, 1, 3)

    def forward(self, x: torch.Tensor, r: torch.Tensor | None = None) -> torch.Tensor:
        f = self.tokens(x)
        real = self.real(x)
        if real is None:
            pooled = f.mean(dim=(1, 2))  # Average(f_st) over T*H tokens
        else:  # over the real tokens only
            w = real.unsqueeze(-1)
            pooled = torch.where(w, f, 0.0).sum(dim=(1, 2)) / w.sum(dim=(1, 2)).clamp(min=1)
        return torch.cat([pooled, r], dim=1) if self.robot_dim else pooled

    @property
    def attention_weights(self) -> dict[str, torch.Tensor]:
        """Last forward's maps: spatial (B, heads, T, Hq, Hk), temporal (B, heads, H, Tq, Tk)."""
        s, t = self.spatial.weights, self.temporal.weights
        return {"spatial": s.permute(4, 0, 1, 2, 3), "temporal": t.permute(4, 0, 3, 1, 2)}
