import math
import subprocess
import sys

import numpy as np
import pytest

from turtlebot_sim.adapter import (
    AdapterConfig,
    command,
    holonomic_to_unicycle,
    limit_unicycle,
    unicycle_to_wheels,
    wheels_to_unicycle,
)

CFG = AdapterConfig()


def within_limits(v, omega, cfg=CFG, tol=1e-9):
    left, right = unicycle_to_wheels(v, omega, cfg.wheel_radius, cfg.separation)
    return (
        abs(v) <= cfg.max_v + tol
        and abs(omega) <= cfg.max_omega + tol
        and max(abs(left), abs(right)) <= cfg.max_wheel + tol
    )


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0, math.pi])
def test_straight_command_along_heading(yaw):
    vx, vy = 0.2 * math.cos(yaw), 0.2 * math.sin(yaw)
    v, omega = holonomic_to_unicycle(vx, vy, yaw)
    assert v == pytest.approx(0.2)
    assert omega == pytest.approx(0.0, abs=1e-12)
    left, right = command(CFG, vx, vy, yaw)
    assert left == pytest.approx(right)
    assert left == pytest.approx(0.2 / CFG.wheel_radius)


def test_lateral_command_turns_towards_it():
    v, omega = holonomic_to_unicycle(0.0, 0.1, 0.0, offset=0.1)  # command to the left
    assert v == pytest.approx(0.0, abs=1e-12)
    assert omega == pytest.approx(1.0)


def test_pure_rotation_gives_opposite_wheels():
    left, right = unicycle_to_wheels(0.0, 1.0)
    assert left == pytest.approx(-right)
    assert right > 0  # positive omega = counter-clockwise = right wheel forward
    assert right == pytest.approx(0.5 * 0.287 / 0.033)


def test_no_reverse_turns_in_place():
    # command straight behind the robot
    v, omega = holonomic_to_unicycle(-0.2, 0.0, 0.0, allow_reverse=False)
    assert v == 0.0 and omega > 0
    v, omega = holonomic_to_unicycle(-0.2, -0.05, 0.0, allow_reverse=False)
    assert v == 0.0 and omega < 0  # command behind-right -> turn right
    v, _ = holonomic_to_unicycle(-0.2, 0.0, 0.0, allow_reverse=True)
    assert v == pytest.approx(-0.2)


@pytest.mark.parametrize(
    "v,omega",
    [
        (1.0, 0.5),
        (0.1, 5.0),
        (-0.5, 3.0),
        (0.25, 1.8),
        (0.0, -4.0),
        (0.4, 0.0),
        (0.2, 1.5),
    ],
)
def test_saturation_preserves_curvature_and_limits(v, omega):
    lv, lo = limit_unicycle(v, omega)
    assert within_limits(lv, lo)
    # one common scale factor in (0, 1]: lv / v and lo / omega agree, and a zero input stays zero
    factors = [out / x for x, out in ((v, lv), (omega, lo)) if x != 0]
    assert all(0 < f <= 1 + 1e-12 for f in factors)
    assert max(factors) == pytest.approx(min(factors))
    assert (v != 0 or lv == 0) and (omega != 0 or lo == 0)
    scale = factors[0]
    if v != 0 and omega != 0:
        assert lo / lv == pytest.approx(omega / v)
        l0, r0 = unicycle_to_wheels(v, omega)
        l1, r1 = unicycle_to_wheels(lv, lo)
        assert l1 / r1 == pytest.approx(l0 / r0)
    # smallest factor: some limit is active after scaling
    if scale < 1:
        assert not within_limits(lv * 1.001, lo * 1.001)
    else:
        assert (lv, lo) == (v, omega)


def test_wheel_limit_alone_can_bind():
    # v and omega each within their own limit, but the outer wheel is not
    v, omega = 0.25, 1.8
    assert abs(v) <= CFG.max_v and abs(omega) <= CFG.max_omega
    left, right = unicycle_to_wheels(v, omega)
    assert right > CFG.max_wheel
    lv, lo = limit_unicycle(v, omega)
    _, right = unicycle_to_wheels(lv, lo)
    assert right == pytest.approx(CFG.max_wheel)


def test_within_limits_is_unchanged():
    assert limit_unicycle(0.1, 0.3) == (0.1, 0.3)


def test_wheels_unicycle_round_trip():
    rng = np.random.default_rng(0)
    for v, omega in rng.uniform(-2, 2, size=(20, 2)):
        left, right = unicycle_to_wheels(v, omega, 0.05, 0.4)
        assert wheels_to_unicycle(left, right, 0.05, 0.4) == pytest.approx((v, omega))
    for left, right in rng.uniform(-8, 8, size=(20, 2)):
        v, omega = wheels_to_unicycle(left, right)
        assert unicycle_to_wheels(v, omega) == pytest.approx((left, right))


def rollout(cfg, cmd, yaw0, seconds=10.0, hz=240):
    """Integrate unicycle kinematics under the adapter with a constant command."""
    dt = 1.0 / hz
    yaw, vel = yaw0, np.zeros(2)
    for _ in range(int(seconds * hz)):
        left, right = command(cfg, cmd[0], cmd[1], yaw)
        v, omega = wheels_to_unicycle(left, right, cfg.wheel_radius, cfg.separation)
        vel = v * np.array([math.cos(yaw), math.sin(yaw)])
        yaw += omega * dt
    return yaw, vel


def angle_diff(a, b):
    return (a - b + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize(
    "cmd,yaw0",
    [
        ((0.15, 0.10), 0.0),  # within limits throughout
        ((-0.10, 0.15), -0.5),  # needs ~150 deg of turning
        ((0.0, -0.2), 2.5),  # initially reversing
    ],
)
def test_closed_loop_converges_to_command(cmd, yaw0):
    cmd = np.asarray(cmd)
    yaw, vel = rollout(CFG, cmd, yaw0)
    assert abs(angle_diff(yaw, math.atan2(cmd[1], cmd[0]))) < 1e-3
    assert np.linalg.norm(vel - cmd) < 1e-3


def test_closed_loop_saturated_command_keeps_direction():
    # 0.5 m/s is beyond max_v: heading still converges, speed is capped
    cmd = np.array([0.0, 0.5])
    yaw, vel = rollout(CFG, cmd, 0.0)
    assert abs(angle_diff(yaw, math.pi / 2)) < 1e-3
    assert np.linalg.norm(vel) == pytest.approx(CFG.max_v, rel=1e-3)


def test_closed_loop_no_reverse():
    cfg = AdapterConfig(allow_reverse=False)
    cmd = np.array([-0.2, 0.0])  # straight behind
    yaw, vel = rollout(cfg, cmd, 0.0)
    assert abs(angle_diff(yaw, math.pi)) < 1e-3
    assert np.linalg.norm(vel - cmd) < 1e-3


@pytest.mark.parametrize(
    "field,value",
    [
        ("offset", 0.0),
        ("max_v", -0.1),
        ("max_omega", float("nan")),
        ("max_wheel", 0),
        ("wheel_radius", -1.0),
        ("separation", float("inf")),
    ],
)
def test_bad_config_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        AdapterConfig(**{field: value})


def test_adapter_and_spec_need_no_pybullet():
    # The robot spec is shared with code that runs without a physics engine.
    code = "import sys, turtlebot_sim.adapter, turtlebot_sim.waffle; assert 'pybullet' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
