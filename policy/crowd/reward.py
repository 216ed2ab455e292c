"""Swept collision test, the paper's reward (eq. 5), CrowdNav's reward, and discounted returns."""

from __future__ import annotations

import math

import numpy as np

SUCCESS, COLLISION, TIMEOUT, RUNNING = "success", "collision", "timeout", "running"
COLLISION_PENALTY, SUCCESS_REWARD = -0.25, 1.0


def swept_surface_distance(rel_pos, rel_vel, dt: float, radii_sum) -> list:
    """CrowdNav's collision test: the closest approach of each human to the robot over the step.

    rel_pos[i] is human i minus robot at the start of the step, rel_vel[i] their relative velocity
    during it. Returns, per human, the boundary-to-boundary distance (<= 0 means contact) from the
    origin to the segment rel_pos -> rel_pos + rel_vel * dt, minus the radii. Plain floats: this
    runs every step for 6-9 humans, where numpy's call overhead costs more than the arithmetic.
    """
    out = []
    for (px, py), (vx, vy), rs in zip(rel_pos, rel_vel, radii_sum):
        sx, sy = vx * dt, vy * dt
        ss = sx * sx + sy * sy
        u = min(1.0, max(0.0, -(px * sx + py * sy) / ss)) if ss > 0 else 0.0
        out.append(math.hypot(px + u * sx, py + u * sy) - rs)
    return out


def step_event(collided: bool, dg: float, robot_radius: float, steps: int, max_steps: int) -> str:
    """How a step ends the episode: a collision first, then reaching the goal, then the time limit."""
    if collided:
        return COLLISION
    if dg <= robot_radius:
        return SUCCESS
    if steps >= max_steps:
        return TIMEOUT
    return RUNNING


def paper_reward(
    d_min: float,
    dg_prev: float,
    dg: float,
    robot_radius: float,
    discomfort_dist: float = 0.2,
    discomfort_scale: float = 1.0,
) -> float:
    """Eq. 5 of the paper, in its order: collision, danger zone, goal, progress towards the goal.

    discomfort_scale = 0.5 * dt gives CrowdNav's discomfort factor (off by default).
    """
    if d_min <= 0:
        return COLLISION_PENALTY
    if d_min < discomfort_dist:
        return (d_min - discomfort_dist) * discomfort_scale
    if dg <= robot_radius:
        return SUCCESS_REWARD
    return dg_prev - dg


def crowdnav_reward(event: str, d_min: float, dt: float, discomfort_dist: float = 0.2) -> float:
    """CrowdNav's env reward (crowd_sim.py): 0 on timeout, then collision, goal, discomfort, else 0."""
    if event == TIMEOUT:
        return 0.0
    if event == COLLISION:
        return COLLISION_PENALTY
    if event == SUCCESS:
        return SUCCESS_REWARD
    if d_min < discomfort_dist:
        return (d_min - discomfort_dist) * 0.5 * dt
    return 0.0


GAMMA_HELP = "discount per second of travel (one step of dt discounts gamma ** (dt * v_pref), CrowdNav's rule)"


def step_discount(gamma: float, dt: float, v_pref: float) -> float:
    """The discount of one step for a gamma per second of travel at v_pref: gamma^(dt * v_pref).

    CrowdNav's rule, and the one meaning of every gamma here: each `--gamma`, each config's default
    and the metrics' REWARD_GAMMA are per second (at the robot's v_pref, per metre of travel)."""
    return gamma ** (dt * v_pref)


def discounted_return(rewards, gamma: float, dt: float, v_pref: float) -> float:
    """CrowdNav's return: sum_t gamma^(t * dt * v_pref) * r_t (t from 0; gamma per second, as `step_discount`)."""
    r = np.asarray(rewards, dtype=float)
    return float(np.sum(gamma ** (np.arange(len(r)) * dt * v_pref) * r))
