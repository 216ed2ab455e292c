"""Where a sensor costs success: the 2D world seen through one sensor change at a time.

    python scripts/research/sensor_causes.py [--rows tracker|laser] [--episodes 300] [--policies orca st2orl dsrnn sarl]
                                    [--json results/sensor_causes.json]
    python scripts/research/sensor_causes.py [--rows laser] --table     # the markdown table of the JSON, no rollouts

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

`--rows laser` (default JSON results/laser_causes.json), through the scan detector and the tracker
but the first two: truth; tracker (every true centre + 0.05 m, rung 5's); the laser with no range limit
and exact ranges (occlusion and the detector alone); + the 3.5 m range; + the spec's noise (the LDS-01,
rung 7's); the LDS-01 cutting the 0.3 m disc instead of two shins.

Value methods look ahead at constant velocity (the only lookahead a perceived crowd allows). One torch
thread; two processes of this script at once are fine (one per scenario: each merges its rows into the
JSON as it is when it writes).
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
from policy.crowd.world import CrowdWorld
from policy.perception.centres import DetectorConfig
from policy.perception.laser import LaserConfig
from policy.perception.sensor import SensorConfig
from policy.runner.rollout import evaluate
from policy.util.io import write_json
from turtlebot_sim.quiet import import_pybullet_quietly

import_pybullet_quietly()  # its build-time line would land in the table's stdout
from turtlebot_sim.ladder import LDS_MISS_PROB, LDS_RANGE, flips  # noqa: E402

TRACKER = SensorConfig.tracker
LDS = DetectorConfig(miss_prob=LDS_MISS_PROB, max_range=LDS_RANGE)
TRACKER_ROWS = {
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


def laser(**kw) -> SensorConfig:
    return SensorConfig("laser", laser=LaserConfig(**kw))


LASER_ROWS = {
    "truth": SensorConfig(),
    "tracker": SensorConfig("tracker"),
    "laser, ideal": laser(range_max=None, noise=False),
    "+ range 3.5 m": laser(noise=False),
    "LDS-01 (+ noise)": laser(),
    "LDS-01, disc bodies": laser(body="disc"),
}
ROWS = {"tracker": TRACKER_ROWS, "laser": LASER_ROWS}
JSONS = {"tracker": "results/sensor_causes.json", "laser": "results/laser_causes.json"}


def save(path: Path, scenario: str, name: str, entry: dict, meta: dict) -> None:
    """Merged into the file as it is now: a process for the other scenario may be writing it too."""
    data = json.loads(path.read_text()) if path.is_file() else {"results": {}}
    data.update(meta)
    data["results"].setdefault(scenario, {})[name] = entry
    write_json(path, data)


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
    ap.add_argument("--rows", choices=sorted(ROWS), default="tracker", help="the tracker's causes or the laser's")
    ap.add_argument("--episodes", type=int, default=300, help="validation cases 0..N-1")
    ap.add_argument("--policies", nargs="+", default=["orca", "st2orl", "dsrnn", "sarl"])
    ap.add_argument("--scenarios", nargs="+", default=sorted(SCENARIOS), choices=sorted(SCENARIOS))
    ap.add_argument("--json", help="default: results/sensor_causes.json, or laser_causes.json for --rows laser")
    ap.add_argument("--table", action="store_true", help="print the table of --json and stop")
    args = ap.parse_args(argv)
    path = Path(args.json or JSONS[args.rows])
    if args.table:
        table(json.loads(path.read_text()))
        return 0
    torch.set_num_threads(1)
    rows = ROWS[args.rows]
    meta = {"episodes": args.episodes, "phase": "val", "rows": list(rows)}
    for scenario in args.scenarios:
        cfg = CrowdConfig(scenario=scenario)
        for name in args.policies:
            policy = make_policy(name, cfg, lookahead="cv")
            t0, res = time.perf_counter(), {}
            for label, sensor in rows.items():
                world = lambda s=sensor: CrowdWorld(cfg, sensor=s)  # noqa: E731
                m = evaluate(policy, cfg, args.episodes, phase="val", progress=False, world=world)
                res[label] = {"success": m["success_rate"], "collision": m["collision_rate"], "cases": m["cases"]}
            lost = flips({k: {"cases": v["cases"]} for k, v in res.items()})
            entry = {
                label: {
                    "success": r["success"],
                    "collision": r["collision"],
                    **({"lost": lost[label]["lost"], "gained": lost[label]["gained"]} if label in lost else {}),
                }
                for label, r in res.items()
            }
            cells = " | ".join(f"{r['success']:.3f}" for r in res.values())
            print(f"| {scenario} | {name} | {cells} |  ({time.perf_counter() - t0:.0f} s)", flush=True)
            save(path, scenario, name, entry, meta)  # after every policy: a stopped run keeps what it measured
    print(f"-> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
