"""Networks: ST2-ORL and IQL encoders (ST2, MLP) and pi / Q / V heads; CrowdNav's value networks; DS-RNN.

Checkpoints store `spec(net)` = {"class": ..., "kwargs": ...}; `build(spec)` rebuilds.
"""

from __future__ import annotations

from torch import nn

from policy.nets.dsrnn import DSRNN
from policy.nets.heads import ENCODERS, EncoderConfig, GaussianPolicy, QNet, TwinQ, VNet, build_encoder, encoder_config
from policy.nets.mlp import MLPConfig, MLPEncoder, mlp
from policy.nets.perf import keep_freed_memory
from policy.nets.st2 import AxialBlock, ST2Config, ST2Encoder, attend
from policy.nets.value import VALUE_NETS, CADRLValue, LSTMValue, SARLValue

NETS: dict[str, type[nn.Module]] = {
    c.__name__: c
    for c in (GaussianPolicy, QNet, VNet, TwinQ, ST2Encoder, MLPEncoder, CADRLValue, LSTMValue, SARLValue, DSRNN)
}


def spec(net: nn.Module) -> dict:
    """JSON-serialisable {"class": name, "kwargs": ctor kwargs} of a net from this package."""
    return {"class": type(net).__name__, "kwargs": net.config}


def build(net_spec: dict) -> nn.Module:
    """Inverse of spec: build(spec(net)) has net's architecture (load its state_dict after)."""
    return NETS[net_spec["class"]](**net_spec["kwargs"])


__all__ = [
    "AxialBlock",
    "CADRLValue",
    "DSRNN",
    "ENCODERS",
    "EncoderConfig",
    "MLPConfig",
    "ST2Config",
    "encoder_config",
    "GaussianPolicy",
    "LSTMValue",
    "MLPEncoder",
    "NETS",
    "QNet",
    "SARLValue",
    "ST2Encoder",
    "TwinQ",
    "VALUE_NETS",
    "VNet",
    "attend",
    "build",
    "build_encoder",
    "keep_freed_memory",
    "mlp",
    "spec",
]
