"""The one list of methods: what each is called, how it trains and what its checkpoint acts with.

The CLI's choices, `make_policy`'s shipped names, the checkpoint loader and the ONNX export all read
it, so a method is added here once. Plain data (no torch), so building the parser stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

ACTOR, VALUE, RECURRENT = "actor", "value", "recurrent"  # how a checkpoint acts (policy.agents.checkpoint)


@dataclass(frozen=True)
class Method:
    name: str
    training: str  # "offline" (a dataset), "value" (CrowdNav's value RL online) or "ppo" (online)
    acting: str  # ACTOR: a Gaussian actor's mean; VALUE: a one-step lookahead on V; RECURRENT: DS-RNN
    network: str  # the acting network's class in policy.nets
    label: str


METHODS = {
    m.name: m
    for m in (
        Method("st2orl", "offline", ACTOR, "GaussianPolicy", "IQL + ST2 encoders"),
        Method("iql", "offline", ACTOR, "GaussianPolicy", "IQL + MLP on the current frame"),
        Method("bc", "offline", ACTOR, "GaussianPolicy", "ST2 behaviour cloning"),
        Method("cadrl", "value", VALUE, "CADRLValue", "CrowdNav's value RL, nearest human"),
        Method("lstm_rl", "value", VALUE, "LSTMValue", "an LSTM over the humans"),
        Method("sarl", "value", VALUE, "SARLValue", "socially attentive"),
        Method("dsrnn", "ppo", RECURRENT, "DSRNN", "structural RNN, PPO"),
    )
}
LEARNED = tuple(METHODS)  # shipped as policy/checkpoints/NAME_SCENARIO.pt
SENSOR_SUFFIX = "_lds"  # NAME_lds: the offline method trained on what the LDS showed (`train --perceived`)
PERCEPTION_TRAINED = tuple(m.name + SENSOR_SUFFIX for m in METHODS.values() if m.training == "offline")
SHIPPED = LEARNED + PERCEPTION_TRAINED  # the names `--policy` takes besides orca and paths


def trained(how: str) -> tuple[str, ...]:
    """The methods trained `how` ("offline", "value" or "ppo")."""
    return tuple(m.name for m in METHODS.values() if m.training == how)
