"""Holonomic -> differential-drive command adapter (pure functions).

The policy outputs a holonomic world-frame velocity (vx, vy); the TurtleBot3
Waffle is a unicycle driven by two wheel speeds.  The chain is

    (vx, vy, yaw) --holonomic_to_unicycle--> (v, omega)
                  --limit_unicycle-------->  (v, omega) within robot limits
                  --unicycle_to_wheels---->  (left, right) wheel rates, rad/s

Law: offset-point feedback linearisation.  A point P a distance `offset`
ahead of the axle centre has velocity

    p_dot = R(yaw) @ [[1, 0], [0, offset]] @ [v, omega]

which is invertible for offset > 0, so we choose (v, omega) that make P move
exactly at the commanded (vx, vy):

    v     =  cos(yaw) vx + sin(yaw) vy
    omega = (-sin(yaw) vx + cos(yaw) vy) / offset

Why this law rather than a heading-error controller: it is smooth and has no
gains to tune or +-pi wrap-around, it reduces to v = |u|, omega = 0 when the
robot already faces the command, and for a constant command the heading obeys
yaw_dot = |u| sin(phi - yaw) / offset, which converges to the command's
direction phi with time constant offset / |u| (so the axle centre's velocity
converges to the command too).  Its cost is a transient lateral offset of the
body, ~`offset` metres, which is small compared with a pedestrian radius.

Limits are applied with a single scale factor for v and omega so that the
path curvature omega / v (the direction the offset point moves in) is kept.

A gain on omega would add nothing: v does not depend on the offset, so
omega = gain * lateral / offset is the law with offset / gain. The offset is the
one gain. `turn_first` (off by default) turns in place, at the angular limit,
while the heading error to the command exceeds that many radians. Both were
tried on the sim-to-sim ladder (docs/deviations.md).

Units: SI, radians.  Defaults are the TurtleBot3 Waffle's (turtlebot_sim.waffle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from policy.util.errors import SettingError
from policy.util.settings import setting
from turtlebot_sim.options import DEFAULT_OFFSET, DEFAULT_TURN_FIRST
from turtlebot_sim.waffle import MAX_ANGULAR, MAX_LINEAR, MAX_WHEEL_SPEED, WHEEL_RADIUS, WHEEL_SEPARATION


def holonomic_to_unicycle(
    vx: float, vy: float, yaw: float, offset: float = DEFAULT_OFFSET, allow_reverse: bool = True
) -> tuple[float, float]:
    """World-frame holonomic velocity -> unicycle (v, omega) via the offset point.

    With `allow_reverse=False`, a command behind the robot (v < 0) becomes a
    turn in place at the rate |u| / offset towards the command, so the robot
    never drives backwards (the Waffle's caster makes reversing poor).
    """
    c, s = math.cos(yaw), math.sin(yaw)
    v = c * vx + s * vy
    lateral = -s * vx + c * vy
    omega = lateral / offset
    if v < 0.0 and not allow_reverse:
        # Turn towards the command; exactly behind (lateral == 0) turn left so
        # the robot does not stall on the unstable equilibrium.
        speed = math.hypot(vx, vy)
        return 0.0, math.copysign(speed / offset, lateral if lateral != 0.0 else 1.0)
    return v, omega


def unicycle_to_wheels(
    v: float, omega: float, wheel_radius: float = WHEEL_RADIUS, separation: float = WHEEL_SEPARATION
) -> tuple[float, float]:
    """Unicycle (v, omega) -> (left, right) wheel angular rates in rad/s."""
    half = 0.5 * separation * omega
    return (v - half) / wheel_radius, (v + half) / wheel_radius


def wheels_to_unicycle(
    left: float, right: float, wheel_radius: float = WHEEL_RADIUS, separation: float = WHEEL_SEPARATION
) -> tuple[float, float]:
    """(left, right) wheel rates in rad/s -> unicycle (v, omega)."""
    v = 0.5 * wheel_radius * (right + left)
    omega = wheel_radius * (right - left) / separation
    return v, omega


def limit_unicycle(
    v: float,
    omega: float,
    max_v: float = MAX_LINEAR,
    max_omega: float = MAX_ANGULAR,
    max_wheel: float = MAX_WHEEL_SPEED,
    wheel_radius: float = WHEEL_RADIUS,
    separation: float = WHEEL_SEPARATION,
) -> tuple[float, float]:
    """Scale (v, omega) by one factor <= 1 so every limit holds.

    The factor is the smallest needed for |v| <= max_v, |omega| <= max_omega
    and |left|, |right| <= max_wheel; a common factor keeps omega / v (and
    the wheels' ratio) unchanged, so the robot follows the same arc, slower.
    """
    left, right = unicycle_to_wheels(v, omega, wheel_radius, separation)
    need = max(abs(v) / max_v, abs(omega) / max_omega, max(abs(left), abs(right)) / max_wheel)
    if need <= 1.0:
        return v, omega
    return v / need, omega / need


@dataclass(frozen=True)
class AdapterConfig:
    """Adapter constants (TurtleBot3 Waffle defaults); all numbers must be > 0."""

    offset: float = setting(
        DEFAULT_OFFSET,
        "m, distance of the adapter's tracked point ahead of the axle (its only gain: omega = lateral speed / offset)",
        flag="--adapter-offset",
    )
    max_v: float = MAX_LINEAR
    max_omega: float = MAX_ANGULAR
    max_wheel: float = MAX_WHEEL_SPEED  # per wheel
    wheel_radius: float = WHEEL_RADIUS
    separation: float = WHEEL_SEPARATION
    allow_reverse: bool = True
    turn_first: float | None = setting(
        DEFAULT_TURN_FIRST, "rad: turn in place while the heading error to the command exceeds this (default: never)"
    )

    def __post_init__(self):
        for f in fields(self):
            if f.name in ("allow_reverse", "turn_first"):
                continue
            value = getattr(self, f.name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and value > 0):
                raise SettingError(AdapterConfig, f.name, f"must be a finite number > 0, got {value!r}")
        t = self.turn_first
        if t is not None and not (isinstance(t, (int, float)) and not isinstance(t, bool) and 0 < t <= math.pi):
            raise SettingError(AdapterConfig, "turn_first", f"must be none (never) or in (0, pi] rad, got {t!r}")


def unicycle_command(config: AdapterConfig, vx: float, vy: float, yaw: float) -> tuple[float, float]:
    """Holonomic world-frame (vx, vy) at heading `yaw` -> (v, omega) before the robot's limits."""
    if config.turn_first is not None and (vx or vy):
        error = math.remainder(math.atan2(vy, vx) - yaw, math.tau)
        if abs(error) > config.turn_first:
            return 0.0, math.copysign(config.max_omega, error)
    v, omega = holonomic_to_unicycle(vx, vy, yaw, config.offset, config.allow_reverse)
    return v, omega


def command(config: AdapterConfig, vx: float, vy: float, yaw: float) -> tuple[float, float]:
    """Holonomic world-frame (vx, vy) at heading `yaw` -> limited (left, right) rad/s."""
    v, omega = unicycle_command(config, vx, vy, yaw)
    v, omega = limit_unicycle(
        v, omega, config.max_v, config.max_omega, config.max_wheel, config.wheel_radius, config.separation
    )
    return unicycle_to_wheels(v, omega, config.wheel_radius, config.separation)
