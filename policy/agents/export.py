"""ONNX export of a trained policy: one graph from what a robot has to the velocity it should drive,
beside its loader (`policy.agents.onnx`).

The graphs take world-frame states (SI units, the policy's model units: docs/robot_interface.md)
and do everything else inside: the goal-frame rotation of `policy.crowd.state.joint_state`, the
frame stack's re-expression (`policy.agents.features.select`), the normalisation, the network and the
rotation of its action back to the world frame. A robot keeps a ring buffer of its last three
states and calls the graph; it needs neither torch nor this package.

- actors (st2orl, iql, bc): robot (N, 3, 9), humans (N, 3, H, 5) -> action (N, 2)
- dsrnn: robot (N, 9), humans (N, H, 5), hidden (N, D) -> action (N, 2), hidden_out (N, D)
- value methods (cadrl, lstm_rl, sarl): joint (M, H, 13) -> value (M,); the one-step lookahead over
  the 81 actions stays the caller's (`policy.agents.lookahead`), as CrowdNav's robots do it.

An acting graph may end in a robot's own head: a module with a `name` and `settings` whose output, one
more of the graph's, is computed from the action and the robot's state now (the Waffle's unicycle
command: `turtlebot_sim.export`).

The geometry runs in float64 with the same cast points as the numpy path, so an exported actor acts
as its checkpoint does to about 1e-6, DS-RNN to 2e-5 (docs/export.md, "Parity with the checkpoint";
tests/agents/test_export.py; `st2orl evaluate --policy X.onnx`).
"""

from __future__ import annotations

import io
import json
import logging
import warnings
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import torch
from torch import nn

from policy import nets
from policy.agents.features import ObsSpec
from policy.agents.methods import ACTOR, METHODS, RECURRENT
from policy.agents.onnx import METADATA
from policy.crowd.state import DIST_COL, FRAMES, GOAL, JOINT_DIM, POS, ROBOT_DIM
from policy.util.errors import UserError
from policy.util.io import atomic_write

OPSET = 18


def hypot(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """hypot as ONNX has it (no overflow at room scale in float64); heads use it too."""
    return torch.sqrt(x * x + y * y)


def goal_axes(robot: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """cos, sin of the goal direction of (..., 9) robot states (float64), without atan2 (ONNX Runtime has
    no float64 Atan); at the goal itself the direction is (1, 0), as arctan2(0, 0) = 0 gives."""
    to_goal = robot[..., GOAL] - robot[..., POS]
    dx, dy = to_goal[..., 0], to_goal[..., 1]
    d = hypot(dx, dy)
    safe = torch.where(d > 0, d, torch.ones_like(d))
    return torch.where(d > 0, dx / safe, torch.ones_like(d)), dy / safe


def joint_rows(robot: torch.Tensor, humans: torch.Tensor) -> torch.Tensor:
    """`policy.crowd.state.joint_state` for float64 tensors: (..., 9), (..., H, 5) -> (..., H, 13)."""
    px, py, vx, vy, r, gx, gy, v_pref = (robot[..., k, None] for k in range(8))
    c, s = (a[..., None] for a in goal_axes(robot))
    rx, ry = humans[..., 0] - px, humans[..., 1] - py
    hvx, hvy, hr = humans[..., 2], humans[..., 3], humans[..., 4]
    one = torch.ones_like(rx)
    cols = [
        hypot(gx - px, gy - py) * one,
        v_pref * one,
        0 * one,
        r * one,
        (vx * c + vy * s) * one,
        (vy * c - vx * s) * one,
        rx * c + ry * s,
        ry * c - rx * s,
        hvx * c + hvy * s,
        hvy * c - hvx * s,
        hr,
        hypot(rx, ry),
        r + hr,
    ]
    return torch.stack(cols, dim=-1)


def ego_rows(obs: torch.Tensor, robot: torch.Tensor) -> torch.Tensor:
    """`policy.agents.features.ego_frames` for tensors: obs (N, 3, H, 13) float32, robot (N, 3, 9) float32."""
    c, s = goal_axes(robot.double())
    cn, sn = c[:, -1:, None], s[:, -1:, None]
    c, s = c[..., None], s[..., None]
    o = obs.double()
    px, py, vx, vy = o[..., 6], o[..., 7], o[..., 8], o[..., 9]
    shift = robot.double()[:, :, None, :2] - robot.double()[:, -1:, None, :2]
    wx, wy = px * c - py * s + shift[..., 0], px * s + py * c + shift[..., 1]
    wvx, wvy = vx * c - vy * s, vx * s + vy * c
    moved = torch.stack(
        [wx * cn + wy * sn, wy * cn - wx * sn, wvx * cn + wvy * sn, wvy * cn - wvx * sn, o[..., 10], hypot(wx, wy)],
        dim=-1,
    ).float()
    robot_now = obs[:, -1:, :, :6].expand(-1, obs.shape[1], -1, -1)
    return torch.cat([robot_now, moved, obs[..., 12:]], dim=-1)


def world_action(uv: torch.Tensor, robot_now: torch.Tensor) -> torch.Tensor:
    """A goal-frame action (N, 2) rotated back to the world frame of the (N, 9) states, in float64."""
    c, s = goal_axes(robot_now)
    return torch.stack([uv[:, 0] * c - uv[:, 1] * s, uv[:, 0] * s + uv[:, 1] * c], dim=-1)


class ActorGraph(nn.Module):
    """An offline actor (ST2-ORL, IQL, BC) from world-frame histories to a world-frame action
    (and the `head`'s output of it, if any)."""

    def __init__(self, actor: nn.Module, spec: ObsSpec, mean: np.ndarray, scale: np.ndarray, head: nn.Module | None):
        super().__init__()
        self.actor, self.spec, self.head = actor.eval(), spec, head
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, robot: torch.Tensor, humans: torch.Tensor):
        obs = joint_rows(robot.double(), humans.double()).float()  # FrameStack keeps float32
        if self.spec.ego_history and self.spec.frames > 1:
            obs = ego_rows(obs, robot)
        obs = obs[:, FRAMES - self.spec.frames :]
        if self.spec.sort_humans:
            d = obs[:, -1, :, DIST_COL]  # ONNX's TopK breaks ties by index: numpy's stable argsort
            order = torch.topk(d, d.shape[1], dim=1, largest=False, sorted=True).indices
            obs = obs.gather(2, order[:, None, :, None].expand(-1, obs.shape[1], -1, obs.shape[3]))
        x = (obs - self.mean) * self.scale
        now = robot[:, -1].double()
        action = world_action(self.actor.act(x, x[:, -1, 0, :ROBOT_DIM]).double(), now)
        if self.head is None:
            return action.float()
        return action.float(), self.head(action, now).float()


class RecurrentGraph(nn.Module):
    """DS-RNN's acting step: the state now and the hidden state before it -> action and hidden after
    (and the `head`'s output of the action, if any)."""

    def __init__(self, net: nn.Module, head: nn.Module | None):
        super().__init__()
        self.net, self.head = net.eval(), head

    def forward(self, robot: torch.Tensor, humans: torch.Tensor, hidden: torch.Tensor):
        joint = joint_rows(robot.double(), humans.double()).float()
        mean, _, hidden = self.net(joint[None], hidden, torch.ones(1, joint.shape[0]))
        action = world_action(mean[0].double(), robot.double()).float()
        if self.head is None:
            return action, hidden
        return action, hidden, self.head(action.double(), robot.double()).float()


def graph_for(ckpt: dict, head: nn.Module | None = None):
    """(graph, example inputs, input names, output names) for a read checkpoint; the batch is free. A `head`
    (action (N, 2), robot now (N, 9), both float64 -> (N, K)) adds the output `head.name` to an acting graph."""
    method = METHODS.get(ckpt["algo"])
    if method is None or ckpt["network"].get("class") != method.network:
        raise UserError(
            f"--policy: a checkpoint of {ckpt['algo']!r} with a {ckpt['network'].get('class')!r}, "
            f"not one of {', '.join(METHODS)}; export a checkpoint that `st2orl train` wrote"
        )
    if head is not None and method.acting not in (ACTOR, RECURRENT):
        raise UserError(
            f"--{head.name}: a {ckpt['algo']} value network returns values, not a velocity; "
            f"export it without --{head.name} (the lookahead picks the action)"
        )
    net = nets.build(ckpt["network"])
    net.load_state_dict(ckpt["network"]["state_dict"])
    h = int(ckpt["obs_spec"]["human_num"])
    head_out = [] if head is None else [head.name]
    if method.acting == ACTOR:
        spec, norm = ObsSpec.from_dict(ckpt["obs_spec"]), ckpt["norm"]
        graph = ActorGraph(net, spec, norm["mean"].numpy(), norm["scale"].numpy(), head)
        return (
            graph,
            (torch.zeros(2, FRAMES, 9), torch.zeros(2, FRAMES, h, 5)),
            ["robot", "humans"],
            ["action", *head_out],
        )
    if method.acting == RECURRENT:
        example = (torch.zeros(2, 9), torch.zeros(2, h, 5), net.initial_hidden(2))
        return RecurrentGraph(net, head), example, ["robot", "humans", "hidden"], ["action", "hidden_out", *head_out]
    return net.eval(), (torch.zeros(2, h, JOINT_DIM),), ["joint"], ["value"]


def describe(ckpt: dict, inputs: list[str], outputs: list[str]) -> dict:
    """What a robot-side caller needs to know, stored in the ONNX file's metadata."""
    out = {
        "algo": ckpt["algo"],
        "acting": METHODS[ckpt["algo"]].acting,
        "network": ckpt["network"]["class"],
        "inputs": inputs,
        "outputs": outputs,
        "frames": FRAMES,
        "env_config": ckpt["env_config"],
        "train_transitions": ckpt["train_transitions"],
        "interface": "docs/robot_interface.md",
    }
    if "value_rl" in ckpt:
        out["gamma"] = float(ckpt["value_rl"]["gamma"])
    if ckpt.get("sensor"):  # a perception-trained actor: rows not seen come with radius 0
        out["sensor"], out["mask_unseen"] = ckpt["sensor"], True
    return out


def export_onnx(ckpt: dict, out: Path, head: nn.Module | None = None) -> dict:
    """Write the checkpoint's graph to `out` (atomically) and return its description (with the head's
    settings under its name)."""
    try:  # the onnx extra: pip install 'st2orl[onnx]' (torch's exporter needs onnxscript too)
        import onnx
        import onnxscript  # noqa: F401
    except ImportError as e:
        raise UserError(f"export needs the onnx extra ({e.name} is missing); pip install 'st2orl[onnx]'") from None

    graph, example, inputs, outputs = graph_for(ckpt, head)
    batch = torch.export.Dim("batch", min=1)
    torch_log = logging.getLogger("torch")
    level = torch_log.level
    torch_log.setLevel(logging.CRITICAL)  # the exporter logs its own internals (torchvision, guards) at length
    try:
        with warnings.catch_warnings(), redirect_stdout(io.StringIO()), torch.no_grad():
            warnings.simplefilter("ignore")
            program = torch.onnx.export(
                graph.eval(),
                example,
                input_names=inputs,
                output_names=outputs,
                dynamic_shapes=tuple({0: batch} for _ in inputs),
                opset_version=OPSET,
                dynamo=True,
                verbose=False,
            )
    finally:
        torch_log.setLevel(level)
    model = program.model_proto
    info = describe(ckpt, inputs, outputs)
    if head is not None:
        info[head.name] = head.settings
    info["shapes"] = {
        v.name: [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim]
        for v in [*model.graph.input, *model.graph.output]
    }
    onnx.helper.set_model_props(model, {METADATA: json.dumps(info)})
    atomic_write(out, lambda tmp: tmp.write_bytes(model.SerializeToString()))
    return info
