import json

import pytest
import torch
from torch import nn

from policy.nets import GaussianPolicy, MLPEncoder, QNet, ST2Encoder, TwinQ, VNet, build, build_encoder, mlp, spec

torch.manual_seed(0)
B, H = 5, 6
ENCODERS = [{"kind": "st2", "d": 16, "heads": 2, "d_ff": 32}, {"kind": "mlp", "n_humans": H}]


def _batch():
    return torch.randn(B, 3, H, 13), torch.randn(B, 6), torch.randn(B, 2)


def test_mlp_builder():
    net = mlp([4, 8, 8, 3])
    assert [type(m) for m in net] == [nn.Linear, nn.ReLU, nn.Linear, nn.ReLU, nn.Linear]
    assert net(torch.zeros(2, 4)).shape == (2, 3)


def test_build_encoder():
    assert isinstance(build_encoder("st2", d=16, heads=2), ST2Encoder)
    enc = build_encoder("mlp", n_humans=H, hidden=[32])
    assert isinstance(enc, MLPEncoder) and enc.out_dim == 32
    with pytest.raises(KeyError):
        build_encoder("lstm")


def test_mlp_encoder_uses_current_frame_only():
    enc = MLPEncoder(n_humans=H)
    x, r, _ = _batch()
    y = enc(x, r)
    assert y.shape == (B, H * 13 + 6) == (B, enc.out_dim)
    x2 = x.clone()
    x2[:, :-1] = 0.0
    torch.testing.assert_close(enc(x2, r), y)
    assert MLPEncoder(n_humans=H, robot_dim=0)(x).shape == (B, H * 13)


@pytest.mark.parametrize("enc", ENCODERS)
def test_shapes(enc):
    x, r, a = _batch()
    pi = GaussianPolicy(act_dim=2, encoder=enc, hidden=64)
    dist = pi(x, r)
    assert dist.batch_shape == (B,) and dist.event_shape == (2,)
    assert pi.act(x, r).shape == (B, 2)
    torch.testing.assert_close(pi.act(x, r), dist.mean)
    torch.testing.assert_close(pi.log_prob(x, r, a), dist.log_prob(a))
    assert QNet(2, enc, 64)(x, r, a).shape == (B,)
    assert VNet(enc, 64)(x, r).shape == (B,)
    q1, q2 = TwinQ(2, enc, 64)(x, r, a)
    assert q1.shape == q2.shape == (B,) and not torch.allclose(q1, q2)


def test_policy_log_std_is_state_independent_and_trained():
    pi = GaussianPolicy(encoder=ENCODERS[0], hidden=32)
    x, r, a = _batch()
    assert pi.log_std.shape == (2,)
    (-pi.log_prob(x, r, a).mean()).backward()
    assert pi.log_std.grad is not None and pi.log_std.grad.abs().sum() > 0
    assert all(p.grad is not None for p in pi.encoder.parameters())


def test_each_net_owns_its_encoder():
    tq = TwinQ(2, ENCODERS[0], 32)
    assert tq.q1.encoder is not tq.q2.encoder
    assert not torch.equal(tq.q1.encoder.embed.weight, tq.q2.encoder.embed.weight)


@pytest.mark.parametrize("enc", ENCODERS)
@pytest.mark.parametrize("cls", [GaussianPolicy, QNet, VNet, TwinQ])
def test_rebuild_from_spec(cls, enc):
    net = cls(encoder=enc, hidden=32)
    s = json.loads(json.dumps(spec(net)))  # what a checkpoint stores
    assert s["class"] == cls.__name__ and s["kwargs"]["encoder"]["kind"] == enc["kind"]
    twin = build(s)
    twin.load_state_dict(net.state_dict())
    x, r, a = _batch()
    args = (x, r, a) if cls in (QNet, TwinQ) else (x, r)
    out, out2 = net(*args), twin(*args)
    if cls is GaussianPolicy:
        out, out2 = out.mean, out2.mean
    torch.testing.assert_close(out, out2)


def test_spec_fills_encoder_defaults():
    s = spec(VNet(encoder={"kind": "st2"}))
    assert s["kwargs"]["encoder"] == {"kind": "st2", **ST2Encoder().config}
