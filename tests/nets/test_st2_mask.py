"""The masked ST2 encoder: rows the sensor does not see change nothing."""

import pytest
import torch

from policy.nets import ST2Encoder

MASK_COL = 10


def _masked_inputs(b=5, t=3, h=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    x, r = torch.randn(b, t, h, 13, generator=g, dtype=torch.double), torch.randn(b, 6, generator=g, dtype=torch.double)
    unseen = torch.rand(b, t, h, generator=g) < 0.4
    unseen[0] = True  # one state sees nobody at all
    unseen[1, :, 0] = False  # and one sees every human in one slot
    x[..., MASK_COL] = unseen.double()
    return x, r, unseen


@pytest.mark.parametrize("temporal_pos", [False, True])
def test_a_masked_row_changes_nothing(temporal_pos):
    torch.manual_seed(0)
    enc = ST2Encoder(mask_col=MASK_COL, temporal_pos=temporal_pos).double()
    x, r, unseen = _masked_inputs()
    y = enc(x, r)
    other = x.clone()
    noise = torch.randn_like(other) * 10
    noise[..., MASK_COL] = 0
    other[unseen] += noise[unseen]  # new content in every masked row, the mask unchanged
    torch.testing.assert_close(enc(other, r), y, rtol=0, atol=0)
    assert torch.equal(y[0, : enc.out_dim - 6], torch.zeros(enc.out_dim - 6, dtype=torch.double))  # nobody seen
    # and the real rows do count: changing one changes the output of its state only
    moved = x.clone()
    b, t, h = (~unseen).nonzero()[-1].tolist()
    moved[b, t, h, :MASK_COL] += 1.0
    out = enc(moved, r)
    assert not torch.allclose(out[b], y[b]) and torch.equal(out[:b], y[:b])


def test_masked_equals_the_encoder_on_the_real_rows_alone():
    """With every frame seeing the same humans, the masked encoder is the plain one on those rows."""
    torch.manual_seed(1)
    enc = ST2Encoder(mask_col=MASK_COL).double()
    plain = ST2Encoder().double()
    plain.load_state_dict(enc.state_dict())
    x, r = torch.randn(3, 3, 6, 13, dtype=torch.double), torch.randn(3, 6, dtype=torch.double)
    x[..., MASK_COL] = 0.0
    x[:, :, 4:, MASK_COL] = 1.0  # slots 4 and 5 never seen
    torch.testing.assert_close(enc(x, r), plain(x[:, :, :4], r))


def test_gradients_skip_masked_rows():
    torch.manual_seed(2)
    enc = ST2Encoder(mask_col=MASK_COL).double()
    x, r, unseen = _masked_inputs(seed=3)
    x.requires_grad_(True)
    enc(x, r).square().sum().backward()
    assert torch.all(x.grad[unseen][:, :MASK_COL] == 0) and x.grad[~unseen].abs().sum() > 0


def test_old_configs_are_unchanged():
    """A checkpoint saved before the mask rebuilds the same encoder (no mask_col in its config)."""
    assert "mask_col" not in ST2Encoder().config
    assert ST2Encoder(mask_col=MASK_COL).config["mask_col"] == MASK_COL
