"""The observation seam: `CrowdState` and the paper's state features (eqs. 1-3, 14).

Both worlds (the 2D crowd world and the PyBullet harness) produce a `CrowdState`; the policy
only ever sees what these pure functions make of it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

ROBOT_DIM, HUMAN_DIM = 6, 7
JOINT_DIM = ROBOT_DIM + HUMAN_DIM  # 13
FRAMES = 3
HUMAN_PX, HUMAN_PY, HUMAN_VX, HUMAN_VY = 6, 7, 8, 9  # joint-row columns: the human in the robot-goal frame
HUMAN_RADIUS_COL, DIST_COL, RADIUS_SUM_COL = 10, 11, 12  # joint-row columns; a human not seen has radius 0 there
# The columns of CrowdState.robot, so that no module indexes the robot's state by number.
POS, VEL, RADIUS, GOAL, V_PREF, THETA = slice(0, 2), slice(2, 4), 4, slice(5, 7), 7, 8

STILL_SPEED = 1e-3  # m/s: a holonomic robot slower than this keeps its heading


def facing(heading: float, vx: float, vy: float) -> float:
    """A holonomic robot's heading, where its laser faces: its direction of motion, kept while it stands
    (the goal's at the start, as the Waffle's). A world with a body (PyBullet, the unicycle rungs) has
    the body's own yaw instead."""
    return math.atan2(vy, vx) if math.hypot(vx, vy) > STILL_SPEED else heading


class CrowdState(NamedTuple):
    """One instant of the world as the robot knows it, in the world frame.

    robot:  (9,)   [px, py, vx, vy, radius, gx, gy, v_pref, theta]  full state
    humans: (H, 5) [px, py, vx, vy, radius]                          observable states
    seen:   (H,)   bool, or None (every row is a real human)          rows a sensor's tracker holds

    A row that is not seen is the tracker's placeholder (policy.perception.tracker): a still human far
    behind the robot, which every policy can read. Only the joint rows mark it (`joint_state`).
    """

    robot: np.ndarray
    humans: np.ndarray
    seen: np.ndarray | None = None


def joint_state(state: CrowdState) -> np.ndarray:
    """(..., H, 13) robot-centric joint rows, CADRL's rotation (x axis towards the goal).

    Robot part [d_g, v_pref, theta, r, vx, vy]; human part [px, py, vx, vy, r, d, r + r_n].
    theta is 0 for the holonomic robot, as in CrowdNav's rotate(). Works on one state
    (robot (9,), humans (H, 5)) or a batch (robot (T, 9), humans (T, H, 5)).
    A row the sensor does not see gets human radius 0 (r + r_n = r): the mask of real rows that
    `ObsSpec.mask_unseen` reads. Policies that drop the radius columns see no difference.
    """
    robot, h = np.asarray(state.robot, float), np.asarray(state.humans, float)
    px, py, vx, vy, r, gx, gy, v_pref = np.moveaxis(robot[..., :8], -1, 0)[..., None]  # each (..., 1)
    dx, dy = gx - px, gy - py
    rot = np.arctan2(dy, dx)
    c, s = np.cos(rot), np.sin(rot)
    rx, ry = h[..., 0] - px, h[..., 1] - py
    out = np.empty(h.shape[:-1] + (JOINT_DIM,))
    out[..., 0] = np.hypot(dx, dy)
    out[..., 1] = v_pref
    out[..., 2] = 0.0
    out[..., 3] = r
    out[..., 4] = vx * c + vy * s
    out[..., 5] = vy * c - vx * s
    out[..., 6] = rx * c + ry * s
    out[..., 7] = ry * c - rx * s
    out[..., 8] = h[..., 2] * c + h[..., 3] * s
    out[..., 9] = h[..., 3] * c - h[..., 2] * s
    out[..., 10] = seen_radius(h, state.seen)
    out[..., DIST_COL] = np.hypot(rx, ry)
    out[..., 12] = r + out[..., 10]
    return out


def seen_radius(humans: np.ndarray, seen: np.ndarray | None) -> np.ndarray:
    """(..., H) the humans' radii, 0 where the sensor does not see the row: the one mark of a row not
    seen, in the joint rows and in what an exported graph is given (docs/robot_interface.md)."""
    return humans[..., 4] if seen is None else np.where(seen, humans[..., 4], 0.0)


def stack_frames(history: list[np.ndarray]) -> np.ndarray:
    """Eq. 14: [s0,s0,s0] at t=0, [s0,s0,s1] at t=1, then [s(t-2), s(t-1), s(t)].

    `history` holds the joint states s0..st of the episode so far (only the last 3 are read).
    """
    last = history[-FRAMES:]
    frames = [last[0]] * (FRAMES - len(last)) + last
    return np.stack(frames).astype(np.float32)


class FrameStack:
    """The (..., 3, H, 13) stack of eq. 14 for one episode or a batch of them.

    Shifting in each new joint state from [s0, s0, s0] gives exactly `stack_frames`'s padding.
    `push(joint, rows)` advances only the given rows of a batch (the episodes still running).
    """

    def reset(self, joint: np.ndarray) -> np.ndarray:
        j = np.asarray(joint, np.float32)
        self.stack = np.repeat(j[..., None, :, :], FRAMES, axis=-3)
        return self.stack.copy()

    def push(self, joint: np.ndarray, rows=None) -> np.ndarray:
        j = np.asarray(joint, np.float32)[..., None, :, :]
        if rows is None:
            self.stack = np.concatenate([self.stack[..., 1:, :, :], j], axis=-3)
            return self.stack
        self.stack[rows] = np.concatenate([self.stack[rows, 1:], j], axis=1)
        return self.stack[rows]


def to_goal_frame(vxy: np.ndarray, robot: np.ndarray) -> np.ndarray:
    """World-frame (..., 2) vectors into the frame of `joint_state` (x towards the goal).

    The observation is rotated into this frame, so a policy that acts from it must act in it too:
    a world-frame action is not a function of the observation.
    """
    c, s = goal_axes(robot)
    vx, vy = vxy[..., 0], vxy[..., 1]
    return np.stack([vx * c + vy * s, vy * c - vx * s], axis=-1)


def from_goal_frame(uv: np.ndarray, robot: np.ndarray) -> np.ndarray:
    """The inverse of `to_goal_frame`."""
    c, s = goal_axes(robot)
    u, v = uv[..., 0], uv[..., 1]
    return np.stack([u * c - v * s, u * s + v * c], axis=-1)


def goal_axes(robot: np.ndarray):
    """cos and sin of the goal direction of each (..., 9) robot state: `joint_state`'s rotation."""
    robot = np.asarray(robot, float)
    to_goal = robot[..., GOAL] - robot[..., POS]
    rot = np.arctan2(to_goal[..., 1], to_goal[..., 0])
    return np.cos(rot), np.sin(rot)
