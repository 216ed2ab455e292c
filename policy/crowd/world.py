"""The 2D crowd world: a holonomic robot among the ORCA crowd, with the paper's reward and events."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from policy.crowd.config import CrowdConfig
from policy.crowd.crowd import Crowd
from policy.crowd.reward import RUNNING, crowdnav_reward, paper_reward, step_event, swept_surface_distance
from policy.crowd.state import CrowdState, facing

if TYPE_CHECKING:
    from policy.perception.sensor import SensorConfig


@dataclass
class StepResult:
    reward: float  # the paper's eq. 5
    event: str  # success | collision | timeout | running
    d_min: float  # closest robot-human surface distance over the step
    reward_crowdnav: float  # CrowdNav's env reward for the same step (for evaluation)

    @property
    def done(self) -> bool:
        return self.event != RUNNING


def score_step(
    cfg: CrowdConfig,
    d_min: float,
    dg_prev: float,
    dg: float,
    steps: int,
    contact: bool | None = None,
    discomfort_scale: float = 1.0,
) -> StepResult:
    """The event and rewards of one step, the same rule in every world.

    `contact` is None where collision *is* the discs overlapping (2D). A world with bodies (PyBullet)
    passes its contact test: contact is a collision whatever the discs say, and discs that overlap
    without contact (the 0.3 m disc is larger than the Waffle) count as the deepest discomfort.
    """
    if contact is None:
        collided, d_r = d_min <= 0, d_min
    else:
        collided, d_r = contact, (min(d_min, 0.0) if contact else max(d_min, 1e-9))
    event = step_event(collided, dg, cfg.radius, steps, cfg.max_steps)
    reward = paper_reward(d_r, dg_prev, dg, cfg.radius, cfg.discomfort_dist, discomfort_scale)
    return StepResult(reward, event, d_min, crowdnav_reward(event, d_r, cfg.dt, cfg.discomfort_dist))


def clip_action(action, v_pref: float) -> tuple[float, float]:
    """Holonomic (vx, vy) with its norm clipped to v_pref; NaN or inf is a caller bug, so it raises."""
    try:
        ax, ay = action
        ax, ay = float(ax), float(ay)
    except (ValueError, TypeError):
        raise ValueError(f"action: expected (vx, vy), got {action!r}") from None
    if not (math.isfinite(ax) and math.isfinite(ay)):
        raise ValueError(f"action: must be finite, got ({ax}, {ay})")
    speed = math.hypot(ax, ay)
    if speed > v_pref:
        return ax * v_pref / speed, ay * v_pref / speed
    return ax, ay


class CrowdWorld:
    """Robot state as plain floats, crowd state in `Crowd`; `state()` assembles the CrowdState.

    The humans in the state are the truth, or with a `sensor` what it perceives (`policy.perception.sensor`);
    events and rewards always come from the true crowd. A world with another robot body (the unicycle
    rungs, PyBullet) overrides `place_robot` and `move_robot`, and where its body senses and touches,
    `sensed`, `perceive` and `contact`.
    """

    yaw = 0.0  # the robot row's theta: a holonomic disc has no heading (its laser faces where it moves)
    contact: bool | None = None  # None: collision is the discs overlapping; a world with bodies tests contact

    def __init__(self, cfg: CrowdConfig | None = None, crowd_cls=Crowd, sensor: SensorConfig | None = None):
        self.cfg = cfg or CrowdConfig()
        self.crowd = crowd_cls(self.cfg)
        # the config builds its sensor: perception sits above the world, which never imports it
        self.sensor = sensor.build(self.cfg.human_num, self.cfg.radius, self.cfg.dt) if sensor is not None else None
        self._radii_sum = [r + self.cfg.radius for r in self.crowd.radius]
        self._discomfort_scale = 0.5 * self.cfg.dt if self.cfg.crowdnav_discomfort else 1.0

    def reset(self, seed: int, stop: Callable[[], bool] | None = None) -> CrowdState:
        """Episode `seed` is the same episode forever: all its randomness comes from this seed. `stop()`,
        asked between the humans' spawns, ends a long spawn (a dense crowd) with KeyboardInterrupt."""
        cfg = self.cfg
        self.seed = int(seed)
        self.robot_pos = (0.0, -cfg.circle_radius)
        self.robot_goal = (0.0, cfg.circle_radius)
        self.robot_vel = (0.0, 0.0)
        self.crowd.reset(np.random.default_rng(self.seed), self.robot_pos, self.robot_goal, stop)
        self.steps = 0
        self._facing = self.goal_heading()
        self.place_robot()
        self.perceive(reset=True)
        return self.state()

    def place_robot(self) -> None:
        """The robot's body at its start (a holonomic disc has nothing to place; a body with a heading
        faces the goal)."""

    def sensed(self) -> np.ndarray:
        """(H, 5) what the sensor looks at: the crowd's rows (PyBullet: its pedestrian bodies')."""
        return self.crowd.observable()

    def perceive(self, reset: bool = False) -> None:
        """The sensor's view of the crowd after a reset or a step (nothing to do for the truth)."""
        if self.sensor is not None:
            rows, pos, goal, yaw = self.sensed(), self.robot_pos, self.robot_goal, self.laser_heading()
            self.humans = (
                self.sensor.reset(self.seed, rows, pos, goal, yaw)
                if reset
                else self.sensor.observe(rows, pos, goal, yaw)
            )

    def laser_heading(self) -> float:
        """Where the robot's laser faces (`policy.perception.sensor.facing`); a body's own yaw where it has one."""
        self._facing = facing(self._facing, *self.robot_vel)
        return self._facing

    @property
    def time(self) -> float:
        return self.steps * self.cfg.dt

    def goal_heading(self) -> float:
        """The direction from the robot to its goal: where a body with a heading starts facing."""
        return math.atan2(self.robot_goal[1] - self.robot_pos[1], self.robot_goal[0] - self.robot_pos[0])

    def goal_distance(self) -> float:
        return math.hypot(self.robot_goal[0] - self.robot_pos[0], self.robot_goal[1] - self.robot_pos[1])

    def state(self) -> CrowdState:
        cfg = self.cfg
        robot = np.array([*self.robot_pos, *self.robot_vel, cfg.radius, *self.robot_goal, cfg.v_pref, self.yaw])
        if self.sensor is None:
            return CrowdState(robot, self.crowd.observable())
        return CrowdState(robot, self.humans.copy(), self.sensor.seen)

    def peek_humans(self) -> np.ndarray:
        """(H, 4) [px, py, vx, vy] of the humans after this step, whatever the robot does now: the
        humans react to the robot's current state only (CrowdNav's query_env lookahead)."""
        pos, vel = self.crowd.peek(self.robot_pos, self.robot_vel)
        return np.concatenate([pos, vel], axis=1)

    def step(self, action) -> StepResult:
        """The one world step: the crowd moves (`move_crowd`), the robot's body moves (`move_robot`),
        the sensor looks (`perceive`), then `score_step`. Each world supplies only its body."""
        ax, ay = clip_action(action, self.cfg.v_pref)
        start = self.crowd.pos  # the crowd's step replaces the list
        human_vel = self.move_crowd()
        dg_prev = self.goal_distance()
        d_min = self.move_robot(ax, ay, start, human_vel)
        self.steps += 1
        self.perceive()
        return score_step(
            self.cfg, d_min, dg_prev, self.goal_distance(), self.steps, self.contact, self._discomfort_scale
        )

    def move_crowd(self) -> list:
        """One ORCA step of the humans, who react to the robot's state before its move; their velocities."""
        return self.crowd.step(self.robot_pos, self.robot_vel)

    def move_robot(self, ax: float, ay: float, start: list, human_vel: list) -> float:
        """Move the robot for one step at the clipped command; the closest surface distance to the
        humans (from `start`, at `human_vel`) over the step. Here holonomic: a straight line."""
        dt, (rx, ry) = self.cfg.dt, self.robot_pos
        rel_pos = [(px - rx, py - ry) for px, py in start]
        rel_vel = [(vx - ax, vy - ay) for vx, vy in human_vel]
        self.robot_pos = (rx + ax * dt, ry + ay * dt)
        self.robot_vel = (ax, ay)
        return min(swept_surface_distance(rel_pos, rel_vel, dt, self._radii_sum))
