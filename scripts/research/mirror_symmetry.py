"""How mirror-symmetric the offline data is, before `train --augment mirror` leans on it.

    python scripts/research/mirror_symmetry.py --dataset data/complex.h5 [--cases 200]
                                      [--json results/mirror_symmetry_complex.json]

Two questions:
- The behaviour's sides: at each encounter (a human's closest approach to the robot in an episode, within
  `--encounter` m), is the human on the robot's left or right in the goal frame? An unbiased ORCA + noise
  robot passes as often on each side; its mean lateral action (goal frame) is then ~0 too.
- The crowd's ORCA under the mirror: a crowd state mirrored about the robot->goal (y) axis, stepped by the same ORCA,
  against the mirror of the stepped state. RVO2 solves a geometric linear program, so the two agree up to
  float32 rounding, unless it breaks ties to one side; the error after 1 and after 40 steps says which.
"""

from __future__ import annotations

import argparse
import json

import h5py
import numpy as np

from policy.crowd.config import CrowdConfig
from policy.crowd.crowd import Crowd
from policy.crowd.state import to_goal_frame
from policy.util.io import write_json

LATERAL, DIST = 7, 11  # joint-row columns (policy.crowd.state.joint_state)


def behaviour_sides(path: str, encounter: float) -> dict:
    with h5py.File(path, "r") as f:
        obs = f["observations"][:, -1]  # (N, H, 13): the current frame of each row
        episode = f["infos/episode_id"][()]
        actions = f["actions"][()]
        robot = f["infos/robot_state"][()]
        scenario = json.loads(f.attrs["env_config"])["scenario"]
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    ends = np.r_[starts[1:], len(episode)]
    left = right = 0
    for a, b in zip(starts, ends):
        closest = a + np.argmin(obs[a:b, :, DIST], axis=0)  # (H,) the row of each human's closest approach
        h = np.arange(obs.shape[1])
        near = obs[closest, h, DIST] < encounter
        side = obs[closest, h, LATERAL][near]
        left += int((side > 0).sum())
        right += int((side < 0).sum())
    n = left + right
    lateral = to_goal_frame(actions, robot)[:, 1]
    return {
        "scenario": scenario,
        "episodes": len(starts),
        "encounters": n,
        "human_on_left": left,
        "human_on_right": right,
        "left_fraction": left / n,
        "left_fraction_se": float(np.sqrt(0.25 / n)),
        "mean_lateral_action": float(lateral.mean()),
        "mean_lateral_action_se": float(lateral.std() / np.sqrt(len(lateral))),
    }


def orca_mirror_error(scenario: str, cases: int, steps: int) -> dict:
    """Max over humans of |ORCA(M s) - M ORCA(s)| in position, after 1 and after `steps` steps."""
    flip = np.array([-1.0, 1.0])  # about the y axis: the robot->goal axis of every case (0, -4) -> (0, 4)
    one, many = [], []
    for seed in range(cases):
        cfg = CrowdConfig(scenario=scenario)
        a, b = Crowd(cfg), Crowd(cfg)
        a.reset(np.random.default_rng(seed), (0.0, -4.0), (0.0, 4.0))
        for _ in range(8):  # leave the still start: a crowd in motion
            a.step((0.0, -4.0), (0.0, 0.0))
        b.reset(np.random.default_rng(seed), (0.0, -4.0), (0.0, 4.0))
        b.pos = [tuple(np.array(p) * flip) for p in a.pos]
        b.vel = [tuple(np.array(v) * flip) for v in a.vel]
        b.goal = [tuple(np.array(g) * flip) for g in a.goal]
        b.model.reset(b.pos, b.vel)
        a.rng = b.rng = None  # a goal renewal would draw: stop before any (checked below)
        errors = []
        for _ in range(steps):
            try:
                a.step((0.0, 40.0), (0.0, 0.0))  # the robot out of the way: it is invisible anyway
                b.step((0.0, -40.0), (0.0, 0.0))
            except AttributeError:  # a goal was reached and would be redrawn: the mirror ends there
                break
            errors.append(float(np.abs(np.array(b.pos) - np.array(a.pos) * flip).max()))
        if errors:
            one.append(errors[0])
            many.append(errors[-1])
    return {
        "cases": len(one),
        "steps": steps,
        "one_step_max_error_m": float(np.max(one)),
        "one_step_median_error_m": float(np.median(one)),
        "last_step_max_error_m": float(np.max(many)),
        "last_step_median_error_m": float(np.median(many)),
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", required=True)
    p.add_argument("--encounter", type=float, default=1.5, help="m: a closest approach nearer than this")
    p.add_argument("--cases", type=int, default=200)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--json")
    args = p.parse_args()
    sides = behaviour_sides(args.dataset, args.encounter)
    out = {
        "dataset": args.dataset,
        "encounter_m": args.encounter,
        "behaviour": sides,
        "orca": orca_mirror_error(sides["scenario"], args.cases, args.steps),
    }
    print(json.dumps(out, indent=2))
    if args.json:
        write_json(args.json, out)


if __name__ == "__main__":
    main()
