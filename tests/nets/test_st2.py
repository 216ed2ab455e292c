import math

import pytest
import torch
import torch.nn.functional as F

from policy.nets import ST2Encoder, attend
from policy.nets.reference import forward_std, tokens_std

torch.manual_seed(0)


def _inputs(b=4, t=3, h=6, f=13, r=6, dtype=torch.float32):
    return torch.randn(b, t, h, f, dtype=dtype), torch.randn(b, r, dtype=dtype)


@pytest.mark.parametrize("f,r,d,heads", [(13, 6, 32, 4), (10, 0, 16, 2), (13, 6, 24, 1)])
def test_shapes(f, r, d, heads):
    enc = ST2Encoder(n_features=f, robot_dim=r, d=d, heads=heads)
    x, rv = _inputs(f=f, r=r, h=5)
    y = enc(x, rv)
    assert y.shape == (4, d + r) == (4, enc.out_dim)
    assert enc.tokens(x).shape == (4, 3, 5, d)
    w = enc.attention_weights
    assert w["spatial"].shape == (4, heads, 3, 5, 5) and w["temporal"].shape == (4, heads, 5, 3, 3)
    for m in w.values():  # rows are distributions over the keys
        torch.testing.assert_close(m.sum(-1), torch.ones_like(m.sum(-1)))


@pytest.mark.parametrize("seq_dim", [3, 2])
def test_attend_equals_sdpa(seq_dim):
    heads, dk, t, h, b = 4, 8, 3, 6, 5
    q, k, v = (torch.randn(heads, dk, t, h, b, dtype=torch.double) for _ in range(3))
    out, w = attend(q, k, v, seq_dim)
    # to the textbook (B, group, heads, seq, dk) layout
    perm = (4, 2, 0, 3, 1) if seq_dim == 3 else (4, 3, 0, 2, 1)
    std = [a.permute(*perm) for a in (q, k, v)]
    ref = F.scaled_dot_product_attention(*std)
    torch.testing.assert_close(out.permute(*perm), ref)
    ref_w = torch.softmax(std[0] @ std[1].transpose(-1, -2) / math.sqrt(dk), -1)
    w_std = w.permute(4, 1, 0, 2, 3) if seq_dim == 3 else w.permute(4, 3, 0, 1, 2)
    torch.testing.assert_close(w_std, ref_w)


@pytest.mark.parametrize("temporal_pos", [False, True])
def test_encoder_equals_reference(temporal_pos):
    """Whole encoder, forward, attention maps and parameter gradients, against the SDPA reference."""
    enc = ST2Encoder(temporal_pos=temporal_pos).double()
    if temporal_pos:
        torch.nn.init.normal_(enc.pos)
    x, r = _inputs(h=7, dtype=torch.double)
    y = enc(x, r)
    g = torch.autograd.grad(y.square().sum(), list(enc.parameters()))
    y_ref = forward_std(enc, x, r)
    g_ref = torch.autograd.grad(y_ref.square().sum(), list(enc.parameters()))
    torch.testing.assert_close(y, y_ref)
    for a, b in zip(g, g_ref):
        torch.testing.assert_close(a, b)
    _, w_ref = tokens_std(enc, x)
    for key in ("spatial", "temporal"):
        torch.testing.assert_close(enc.attention_weights[key], w_ref[key])


def test_float32_matches_reference():
    enc = ST2Encoder()
    x, r = _inputs(b=16)
    torch.testing.assert_close(enc(x, r), forward_std(enc, x, r), atol=1e-5, rtol=1e-4)


def test_gradients_reach_every_parameter():
    enc = ST2Encoder(temporal_pos=True)
    x, r = _inputs()
    enc(x, r).square().sum().backward()
    for name, p in enc.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_batch_items_independent():
    """The batch-last layout must not mix samples."""
    enc = ST2Encoder()
    x, r = _inputs(b=8)
    torch.testing.assert_close(enc(x, r)[:1], enc(x[:1], r[:1]), atol=1e-6, rtol=1e-5)


def test_permutation_over_humans():
    enc = ST2Encoder()
    x, r = _inputs()
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    torch.testing.assert_close(enc.tokens(x[:, :, perm]), enc.tokens(x)[:, :, perm], atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(enc(x[:, :, perm], r), enc(x, r), atol=1e-6, rtol=1e-5)


def test_frame_order_needs_temporal_pos():
    """As in the paper (no positional encoding) the pooled output ignores frame order."""
    x, r = _inputs()
    perm = torch.tensor([2, 0, 1])
    enc = ST2Encoder()
    torch.testing.assert_close(enc(x[:, perm], r), enc(x, r), atol=1e-6, rtol=1e-5)
    enc = ST2Encoder(temporal_pos=True)
    torch.nn.init.normal_(enc.pos)
    assert not torch.allclose(enc(x[:, perm], r), enc(x, r), atol=1e-4)


def test_attention_is_content_based():
    """One near and one far human get different spatial weights, and swapping them swaps the weights."""
    torch.manual_seed(1)
    enc = ST2Encoder()
    x = torch.zeros(1, 3, 2, 13)
    x[..., 6:8] = torch.tensor([[0.5, 0.0], [6.0, 4.0]])  # human positions in the robot frame
    x[..., 11] = torch.tensor([0.5, 7.2])  # distances
    enc(x, torch.zeros(1, 6))
    w = enc.attention_weights["spatial"]  # (1, heads, T, Hq, Hk)
    assert (w - 0.5).abs().max() > 0.05
    enc(x.flip(2), torch.zeros(1, 6))
    torch.testing.assert_close(enc.attention_weights["spatial"], w.flip(3, 4))
