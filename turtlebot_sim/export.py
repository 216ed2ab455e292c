"""The Waffle's head on an exported policy: the unicycle command (v, omega) a TurtleBot3 drives, computed
inside the graph from its world-frame action (`st2orl export --unicycle`).

The graphs themselves, from world-frame states to that action, are `policy.agents.export`'s; this head is
the adapter's offset-point law and the Waffle's limits (`turtlebot_sim.adapter`, `turtlebot_sim.waffle`),
so a robot that feeds the graph needs nothing of this package either (docs/robot_interface.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from torch import nn

from policy.agents import export
from policy.util.errors import UserError
from turtlebot_sim.options import DEFAULT_OFFSET
from turtlebot_sim.waffle import MAX_ANGULAR, MAX_LINEAR, MAX_WHEEL_SPEED, WHEEL_RADIUS, WHEEL_SEPARATION


def unicycle(action: torch.Tensor, yaw: torch.Tensor, v_pref: float, speed_scale: float, offset: float) -> torch.Tensor:
    """What the harness does with an action, for tensors: the norm clipped to v_pref (as the worlds do),
    times the speed scale, then turtlebot_sim.adapter's offset-point law and the Waffle's limits."""
    norm = export.hypot(action[..., 0], action[..., 1])
    keep = v_pref / torch.maximum(norm, torch.full_like(norm, v_pref)) * speed_scale
    vx, vy = action[..., 0] * keep, action[..., 1] * keep
    c, s = torch.cos(yaw), torch.sin(yaw)
    v, omega = c * vx + s * vy, (c * vy - s * vx) / offset
    wheel = (v.abs() + 0.5 * WHEEL_SEPARATION * omega.abs()) / WHEEL_RADIUS
    need = torch.stack([v.abs() / MAX_LINEAR, omega.abs() / MAX_ANGULAR, wheel / MAX_WHEEL_SPEED]).amax(0)
    scale = 1.0 / need.clamp(min=1.0)
    return torch.stack([v * scale, omega * scale], dim=-1)


class UnicycleHead(nn.Module):
    """The graph's `unicycle` output: (v, omega) for the world-frame action and the robot's state now."""

    name = "unicycle"

    def __init__(self, v_pref: float, speed_scale: float, offset: float):
        super().__init__()
        self.v_pref, self.speed_scale, self.offset = v_pref, speed_scale, offset
        self.settings = {"speed_scale": speed_scale, "offset": offset}

    def forward(self, action: torch.Tensor, robot_now: torch.Tensor) -> torch.Tensor:
        return unicycle(action, robot_now[:, 8], self.v_pref, self.speed_scale, self.offset)


def export_onnx(ckpt: dict, out: Path, speed_scale: float | None = None, offset: float = DEFAULT_OFFSET) -> dict:
    """`policy.agents.export.export_onnx`, with the unicycle head when `speed_scale` is given."""
    for flag, value in (("--speed-scale", speed_scale), ("--offset", offset)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UserError(f"{flag}: must be a finite number > 0, got {value!r}")
    if speed_scale is None:
        return export.export_onnx(ckpt, out)
    head = UnicycleHead(float(ckpt["env_config"]["v_pref"]), speed_scale, offset)
    return export.export_onnx(ckpt, out, head)
