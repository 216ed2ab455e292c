"""The ladder's robot kinematics, rung by rung, on hand cases (rungs 1-4; 5-6 change perception only)."""

import math

import numpy as np
import pytest

from policy.agents.base import Policy
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.world import CrowdWorld
from policy.runner.rollout import run_episode
from turtlebot_sim import adapter
from turtlebot_sim.adapter import AdapterConfig
from turtlebot_sim.bodies import WHEEL_ACCEL_LIMIT
from turtlebot_sim.kinematic import UnicycleWorld, advance, ramp_wheels
from turtlebot_sim.waffle import MAX_ANGULAR, MAX_LINEAR, MAX_WHEEL_SPEED, WHEEL_RADIUS
from turtlebot_sim.world import BulletWorld, DeployConfig, adapter_blocks

CFG = CrowdConfig(scenario="simple", time_limit=3.0)
SEED = case_seed("test", 0)
# The hand cases' numbers assume this control, whatever the harness's defaults become.
FULL = DeployConfig(
    physics_hz=240,
    solver_iterations=50,
    speed_fraction=1.0,
    robot_velocity="measured",
    adapter=AdapterConfig(offset=0.1),
)


def test_advance_line_and_arc():
    assert advance(1.0, 2.0, math.pi / 2, 0.5, 0.0, 2.0) == pytest.approx((1.0, 3.0, math.pi / 2))
    x, y, yaw = advance(0.0, 0.0, 0.0, 1.0, 1.0, math.pi)  # half a circle of radius 1, turning left
    assert (x, y, yaw) == pytest.approx((0.0, 2.0, math.pi), abs=1e-12)
    # Many short arcs are one long arc.
    pose = (0.3, -0.2, 0.4)
    for _ in range(10):
        pose = advance(*pose, 0.2, -0.7, 0.1)
    assert pose == pytest.approx(advance(0.3, -0.2, 0.4, 0.2, -0.7, 1.0), abs=1e-12)


def test_rung1_holonomic_moves_action_times_dt():
    w = CrowdWorld(CFG)
    w.reset(SEED)
    w.step((0.3, 0.4))
    assert w.robot_pos == pytest.approx((0.3 * CFG.dt, -CFG.circle_radius + 0.4 * CFG.dt))


def _goal_command(world, speed=1.0):
    gx, gy = world.robot_goal
    dx, dy = gx - world.robot_pos[0], gy - world.robot_pos[1]
    d = math.hypot(dx, dy)
    return speed * dx / d, speed * dy / d


@pytest.mark.parametrize("rung", ["unicycle", "waffle"])
def test_robot_starts_facing_the_goal(rung):
    w = UnicycleWorld(CFG, FULL, rung=rung)
    s = w.reset(SEED)
    assert w.yaw == pytest.approx(math.pi / 2) and s.robot[8] == pytest.approx(math.pi / 2)


def test_rung2_straight_command_moves_v_dt():
    w = UnicycleWorld(CFG, FULL, rung="unicycle")
    w.reset(SEED)
    x0, y0 = w.robot_pos
    w.step(_goal_command(w))  # v_pref straight ahead: v = k * v_pref = 0.26 m/s for dt / k real seconds
    assert w.k == pytest.approx(MAX_LINEAR / CFG.v_pref)
    assert w.robot_pos == pytest.approx((x0, y0 + 1.0 * CFG.dt), abs=1e-12)
    assert w.yaw == pytest.approx(math.pi / 2)
    assert w.state().robot[2:4] == pytest.approx((0.0, 1.0))  # measured mean velocity, model units


def test_rung2_sideways_command_turns_within_limits():
    w = UnicycleWorld(CFG, FULL, rung="unicycle")
    w.reset(SEED)  # facing +y
    x0, y0 = w.robot_pos
    w.step((1.0, 0.0))  # all lateral: omega = -0.26 / 0.1 = -2.6 rad/s, limited to -1.82
    assert math.pi / 2 - MAX_ANGULAR * w.period - 1e-9 <= w.yaw < 0.5  # turned clockwise, within the limit
    step = math.hypot(w.robot_pos[0] - x0, w.robot_pos[1] - y0)
    assert 0 < step <= MAX_LINEAR * w.period + 1e-12  # and drove off towards +x, within the limit
    assert w.robot_pos[0] > x0


def test_rung2_offset_point_moves_at_the_command():
    """Below the limits the law makes the point `offset` ahead of the axle move exactly as commanded."""
    w = UnicycleWorld(CFG, FULL, rung="unicycle")
    w.reset(SEED)
    u = (0.25, 0.1)  # model units: 0.065, 0.026 m/s real, omega <= 0.7 rad/s, far within the limits
    point = [(x + 0.1 * math.cos(w.yaw), y + 0.1 * math.sin(w.yaw)) for x, y in [w.robot_pos]][0]
    for _ in range(3):
        w.step(u)
    after = (w.robot_pos[0] + 0.1 * math.cos(w.yaw), w.robot_pos[1] + 0.1 * math.sin(w.yaw))
    assert after == pytest.approx((point[0] + 3 * u[0] * CFG.dt, point[1] + 3 * u[1] * CFG.dt), abs=2e-3)


def test_rung2_substeps_stand_for_continuous_time(monkeypatch):
    import turtlebot_sim.kinematic as kinematic

    def run(substeps):
        monkeypatch.setattr(kinematic, "LAW_SUBSTEPS", substeps)
        w = UnicycleWorld(CFG, FULL, rung="unicycle")
        w.reset(SEED)
        for a in [(1.0, 0.0), (0.0, -1.0), (-0.7, 0.7)]:
            w.step(a)
        return np.array([*w.robot_pos, w.yaw])

    fine, used = run(512), run(64)
    assert np.abs(used[:2] - fine[:2]).max() < 2e-3 and abs(used[2] - fine[2]) < 1e-2  # 1.1 mm, 4.5 mrad
    assert np.abs(run(1) - fine).max() > 0.1  # one held command per step is another controller


def test_rung3_straight_command_ramps_up_at_the_wheel_limit():
    w = UnicycleWorld(CFG, FULL, rung="waffle")
    w.reset(SEED)
    assert len(w.blocks) == len(adapter_blocks(231, 8)) == 29 and w.period == pytest.approx(231 / 240)
    y0 = w.robot_pos[1]
    w.step(_goal_command(w))
    # Each 8-step update raises the rim speed by at most 2 m/s² * 8/240 s.
    expected, v = 0.0, 0.0
    for steps in adapter_blocks(231, 8):
        v = min(w.k * CFG.v_pref, v + WHEEL_ACCEL_LIMIT * 8 / 240)  # the command, k * v_pref m/s
        expected += v * steps / 240
    assert w.robot_pos[1] - y0 == pytest.approx(expected, abs=1e-12)
    assert expected < 1.0 * CFG.dt  # the ramp costs distance against rung 2


def test_rung3_sideways_command_respects_each_wheel():
    w = UnicycleWorld(CFG, FULL, rung="waffle")
    w.reset(SEED)
    dw = WHEEL_ACCEL_LIMIT / WHEEL_RADIUS * 8 / 240
    for i in range(3):
        yaw0 = w.yaw
        w.step((1.0, 0.3))
        assert max(map(abs, w.wheels)) <= MAX_WHEEL_SPEED + 1e-12
        if i == 0:
            assert w.yaw < yaw0  # turning clockwise, towards +x
    prev = w.wheels
    # The wheel targets come from the same adapter law as PyBullet's.
    left, right = adapter.command(AdapterConfig(), 0.0, 0.0, w.yaw)
    assert ramp_wheels(left, right, prev, 8 / 240, MAX_WHEEL_SPEED, WHEEL_RADIUS) == pytest.approx(
        [p - math.copysign(min(dw, abs(p)), p) for p in prev]
    )


def test_ramp_wheels_is_set_wheel_speeds():
    """Rung 3 asks for exactly the wheel targets the PyBullet Waffle gets."""
    with BulletWorld(CFG, FULL) as world:
        world.reset(SEED)
        robot, prev = world.robot, (0.0, 0.0)
        for left, right in [(9.0, 3.0), (9.0, 3.0), (-2.0, 8.0), (0.5, -9.5), (0.5, -9.5)]:
            robot.set_wheel_speeds(left, right, dt=8 / 240)
            prev = ramp_wheels(left, right, prev, 8 / 240, MAX_WHEEL_SPEED, WHEEL_RADIUS)
            assert robot.wheel_targets == pytest.approx(prev, abs=1e-12)


class Script(Policy):
    """Fixed world-frame commands, one per step (the last repeats)."""

    name, uses_obs = "script", False

    def __init__(self, commands):
        self.commands, self.t = commands, 0

    def reset(self, n):
        self.t = 0

    def act(self, state, obs):
        a = self.commands[min(self.t, len(self.commands) - 1)]
        self.t += 1
        return np.array([a])


@pytest.mark.parametrize("deploy", [FULL, DeployConfig()], ids=["240Hz-full-speed", "defaults"])
def test_rung4_pybullet_follows_rung3_on_a_hand_case(deploy):
    """Straight, then a hard turn: the physics robot stays within 1.5 cm of its kinematic twin (9 mm
    measured at 240 Hz), while rung 2 (no wheel limit, no ramp) is several cm off."""
    script = [(0.0, 1.0)] * 3 + [(1.0, 0.2)] * 3 + [(-0.5, 0.5)] * 2
    cfg = CrowdConfig(scenario="simple", time_limit=len(script) * 0.25)
    kin = run_episode(UnicycleWorld(cfg, deploy, rung="waffle"), Script(script), 0)
    with BulletWorld(cfg, deploy) as world:
        phys = run_episode(world, Script(script), 0)
    a, b = np.array(kin.robot_xy), np.array(phys.robot_xy)
    assert len(a) == len(b) == len(script) + 1
    assert np.ptp(a[:, 1]) > 0.4 and np.ptp(a[:, 0]) > 0.1  # it drove and turned
    assert np.abs(a - b).max() < 0.015
    rung2 = np.array(run_episode(UnicycleWorld(cfg, deploy, rung="unicycle"), Script(script), 0).robot_xy)
    assert np.abs(rung2 - a).max() > 0.03  # 5.5 cm with the defaults, 30 cm at full speed


@pytest.mark.parametrize("rung", ["unicycle", "waffle"])
def test_commanded_robot_velocity_is_the_action(rung):
    w = UnicycleWorld(CFG, FULL.replace(robot_velocity="commanded"), rung=rung)
    w.reset(SEED)
    w.step((0.6, 0.8))
    assert w.state().robot[2:4] == pytest.approx((0.6, 0.8))
    with BulletWorld(CFG, FULL.replace(robot_velocity="commanded")) as world:
        world.reset(SEED)
        world.step((0.6, 0.8))
        assert world.state().robot[2:4] == pytest.approx((0.6, 0.8))


def test_adapter_steps_follow_the_physics_rate():
    assert DeployConfig(physics_hz=240).adapter_steps_at_rate == 8
    assert DeployConfig(physics_hz=120).adapter_steps_at_rate == 4
    assert DeployConfig(physics_hz=60).adapter_steps_at_rate == 2
    assert DeployConfig(physics_hz=60, adapter_steps=3).adapter_steps_at_rate == 3
    assert adapter_blocks(58, 2) == [2] * 29 and adapter_blocks(10, 4) == [4, 4, 2]
