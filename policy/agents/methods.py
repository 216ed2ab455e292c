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
# NAME_lds / NAME_laser: the offline method trained on what a sensor showed (`train --perceived`): the tracker's
# noisy centres within the LDS's range (perception "tracker"), or the laser's scan through the detector ("laser")
SENSOR_SUFFIXES = {"tracker": "_lds", "laser": "_laser"}
PERCEPTION_TRAINED = tuple(
    m.name + suffix for suffix in SENSOR_SUFFIXES.values() for m in METHODS.values() if m.training == "offline"
)
SHIPPED = LEARNED + PERCEPTION_TRAINED  # the names `--policy` takes besides orca and paths


def trained(how: str) -> tuple[str, ...]:
    """The methods trained `how` ("offline", "value" or "ppo")."""
    return tuple(m.name for m in METHODS.values() if m.training == how)


def sensor_name(algo: str, sensor: dict | None) -> str:
    """The shipped-style name of a checkpoint trained on `sensor` (a SensorConfig dict; None: the truth)."""
    return algo + (SENSOR_SUFFIXES[sensor["perception"]] if sensor else "")


def base_method(name: str) -> str:
    """The method a shipped name trains with: st2orl_laser -> st2orl."""
    for suffix in SENSOR_SUFFIXES.values():
        if name.endswith(suffix):
            return name.removesuffix(suffix)
    return name
