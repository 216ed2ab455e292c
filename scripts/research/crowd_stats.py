"""The crowd's own statistics: ORCA vs social-force humans, the robot visible or not.

    python scripts/research/crowd_stats.py [--cases 50] [--json results/crowd_stats.json]
    python scripts/research/crowd_stats.py --table        # the markdown table of the JSON, no rollouts

Each row runs the ORCA robot (safety space 0.2, what `st2orl evaluate --policy orca` runs) on test cases
0..N-1 of the 2D world, among humans moved by `--human-model` orca or sfm, seeing the robot or not, and
measures the humans over every step of every episode: their mean speed, the human-human pairs whose
discs overlap (surface distance < 0), and the goals they reach (each a renewal, `Crowd._new_goal`) per
human per minute. The robot's success and collision rates stand beside them. One process, no torch.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from itertools import combinations
from pathlib import Path

from policy.agents.orca import OrcaPolicy
from policy.crowd.config import HUMAN_MODELS, SCENARIOS, CrowdConfig
from policy.crowd.reward import COLLISION, SUCCESS
from policy.crowd.world import CrowdWorld
from policy.runner.rollout import run_episode
from policy.util.io import write_json

SCHEMA_VERSION = 1


class CrowdCounter:
    """An observer of one world: the humans' speeds, overlaps and goal renewals at every step."""

    def __init__(self):
        self.steps = self.speed_sum = self.overlaps = self.renewals = self.human_steps = 0
        self.min_gap = math.inf

    def on_reset(self, i, world, ep) -> None:
        self.goals = list(world.crowd.goal)

    def on_step(self, i, world, ep, res) -> None:
        crowd = world.crowd
        self.steps += 1
        self.human_steps += len(crowd.pos)
        self.speed_sum += sum(math.hypot(vx, vy) for vx, vy in crowd.vel)
        for (a, ra), (b, rb) in combinations(zip(crowd.pos, crowd.radius), 2):
            gap = math.dist(a, b) - ra - rb
            self.overlaps += gap < 0
            self.min_gap = min(self.min_gap, gap)
        self.renewals += sum(g != h for g, h in zip(crowd.goal, self.goals))
        self.goals = list(crowd.goal)


def crowd_row(cfg: CrowdConfig, cases: int) -> dict:
    world, robot, counter = CrowdWorld(cfg), OrcaPolicy(cfg, 0.2), CrowdCounter()
    t0 = time.perf_counter()
    events = [run_episode(world, robot, case, observers=[counter]).event for case in range(cases)]
    human_minutes = counter.human_steps * cfg.dt / 60
    return {
        "mean_speed_mps": counter.speed_sum / counter.human_steps,
        "overlaps_per_step": counter.overlaps / counter.steps,
        "goals_per_human_minute": counter.renewals / human_minutes,
        "min_gap_m": counter.min_gap,
        "steps": counter.steps,
        "robot_success": events.count(SUCCESS) / cases,
        "robot_collision": events.count(COLLISION) / cases,
        "wall_s": time.perf_counter() - t0,
    }


def table(data: dict) -> None:
    print(
        f"ORCA robot on test cases 0-{data['cases'] - 1}; humans' statistics over every step\n\n"
        "| scenario | humans | robot | mean speed (m/s) | overlaps / step | goals / human / min | min gap (m) "
        "| ORCA robot success / collision |\n|---|---|---|---|---|---|---|---|"
    )
    for r in data["rows"]:
        print(
            f"| {r['scenario']} | {r['human_model']} | {'visible' if r['robot_visible'] else 'invisible'} "
            f"| {r['mean_speed_mps']:.3f} | {r['overlaps_per_step']:.4f} | {r['goals_per_human_minute']:.2f} "
            f"| {r['min_gap_m']:.3f} | {r['robot_success']:.2f} / {r['robot_collision']:.2f} |"
        )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=50)
    ap.add_argument("--json", default="results/crowd_stats.json")
    ap.add_argument("--table", action="store_true", help="print the table of --json and stop")
    args = ap.parse_args(argv)
    if args.table:
        table(json.loads(Path(args.json).read_text()))
        return 0
    rows = []
    for scenario in sorted(SCENARIOS):
        for model in HUMAN_MODELS:
            for visible in (False, True):
                cfg = CrowdConfig(scenario=scenario, human_model=model, robot_visible=visible)
                row = {
                    "scenario": scenario,
                    "human_model": model,
                    "robot_visible": visible,
                    **crowd_row(cfg, args.cases),
                }
                print(json.dumps(row), flush=True)
                rows.append(row)
    command = "python scripts/research/crowd_stats.py " + " ".join(sys.argv[1:] if argv is None else argv)
    data = {"schema_version": SCHEMA_VERSION, "command": command.strip(), "cases": args.cases, "rows": rows}
    write_json(args.json, data)
    print(f"crowd statistics -> {args.json}")
    table(data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
