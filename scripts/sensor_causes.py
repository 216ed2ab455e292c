"""Where the LDS sensor costs success: the 2D world seen through one sensor change at a time (issue 20, part 1).

    python scripts/sensor_causes.py [--episodes 300] [--policies orca st2orl dsrnn sarl]
                                    [--json docs/results/sensor_causes.json]
    python scripts/sensor_causes.py --table     # the markdown table of --json, no rollouts

Validation cases 0..N-1 of both scenarios, 2D holonomic world, no PyBullet, so that what the sensor does
is apart from physics. Rows, each against the first (true perception), with the cases that flip:

- tracker: detections with 0.05 m noise through the Kalman tracker (ladder rung 5's perception);
- range: the same, nothing beyond 3.5 m (the LDS-01's reach); misses: 10% of detections missed;
- LDS: both (ladder rung 6's perception);
- LDS, confirmed at once: a new track is reported at its first detection (an oracle for the tracker's
  birth delay of `confirm` = 3 hits);
- LDS, tracks never dropped: a track that loses its human coasts at constant velocity for the rest of
  the episode instead of becoming the placeholder 10 m behind the robot (a stale track);
- range, confirmed at once: the range alone without the birth delay.

Value methods look ahead at constant velocity (the only lookahead a perceived crowd allows). One torch
thread; two processes of this script at once are fine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

from policy.agents.make import make_policy
from policy.crowd.config import SCENARIOS, CrowdConfig
from policy.crowd.sensor import SensorConfig
from policy.crowd.tracker import DetectorConfig
from policy.crowd.world import CrowdWorld
from policy.runner.rollout import evaluate
from policy.util.io import write_json
from turtlebot_sim.ladder import LDS_MISS_PROB, LDS_RANGE, flips

TRACKER = SensorConfig.tracker
LDS = DetectorConfig(miss_prob=LDS_MISS_PROB, max_range=LDS_RANGE)
ROWS = {
    "truth": SensorConfig(),
    "tracker": SensorConfig("tracker"),
    f"range {LDS_RANGE} m": SensorConfig("tracker", DetectorConfig(max_range=LDS_RANGE)),
    f"misses {LDS_MISS_PROB:.0%}": SensorConfig("tracker", DetectorConfig(miss_prob=LDS_MISS_PROB)),
    "LDS (range + misses)": SensorConfig("tracker", LDS),
    "LDS, confirmed at once": SensorConfig("tracker", LDS, replace(TRACKER, confirm=1)),
    "LDS, tracks never dropped": SensorConfig("tracker", LDS, replace(TRACKER, max_coast=10**6)),
    "range, confirmed at once": SensorConfig(
        "tracker", DetectorConfig(max_range=LDS_RANGE), replace(TRACKER, confirm=1)
    ),
}


def table(data: dict) -> None:
    rows = data["rows"]
    print(f"| scenario | policy | {' | '.join(rows)} |\n|---|---|{'---|' * len(rows)}")
    for scenario, by_policy in data["results"].items():
        for name, res in by_policy.items():
            cells = [
                f"{res[r]['success']:.3f}" + (f" (−{len(res[r]['lost'])})" if res[r].get("lost") else "") for r in rows
            ]
            print(f"| {scenario} | {name} | {' | '.join(cells)} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=300, help="validation cases 0..N-1")
    ap.add_argument("--policies", nargs="+", default=["orca", "st2orl", "dsrnn", "sarl"])
    ap.add_argument("--scenarios", nargs="+", default=sorted(SCENARIOS), choices=sorted(SCENARIOS))
    ap.add_argument("--json", default="docs/results/sensor_causes.json")
    ap.add_argument("--table", action="store_true", help="print the table of --json and stop")
    args = ap.parse_args(argv)
    if args.table:
        table(json.loads(Path(args.json).read_text()))
        return 0
    torch.set_num_threads(1)
    out = {"episodes": args.episodes, "phase": "val", "rows": list(ROWS), "results": {}}
    for scenario in args.scenarios:
        cfg = CrowdConfig(scenario=scenario)
        for name in args.policies:
            policy = make_policy(name, cfg, lookahead="cv")
            t0, res = time.perf_counter(), {}
            for label, sensor in ROWS.items():
                world = lambda s=sensor: CrowdWorld(cfg, sensor=s)  # noqa: E731
                m = evaluate(policy, cfg, args.episodes, phase="val", progress=False, world=world)
                res[label] = {"success": m["success_rate"], "collision": m["collision_rate"], "cases": m["cases"]}
            lost = flips({k: {"cases": v["cases"]} for k, v in res.items()})
            out["results"].setdefault(scenario, {})[name] = {
                label: {
                    "success": r["success"],
                    "collision": r["collision"],
                    **({"lost": lost[label]["lost"], "gained": lost[label]["gained"]} if label in lost else {}),
                }
                for label, r in res.items()
            }
            cells = " | ".join(f"{r['success']:.3f}" for r in res.values())
            print(f"| {scenario} | {name} | {cells} |  ({time.perf_counter() - t0:.0f} s)", flush=True)
            write_json(args.json, out)  # after every policy: a stopped run keeps what it measured
    print(f"-> {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
