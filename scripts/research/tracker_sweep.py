"""One tracker setting swept behind the laser: the 2D world through the LDS-01 pipeline with a `TrackerConfig`
field at each value, the rest as shipped. Fields worth a sweep:
- `occluded_coast` K: a confirmed track that the scan could not have seen (a nearer return on the line to its
  predicted centre) is kept for up to K more periods instead of counted as missed (shipped: 0);
- `confirm` N: a new track is reported after N consecutive hits (shipped: 3), its birth delay.

    python scripts/research/tracker_sweep.py [--field occluded_coast] [--values 0 8] [--scenario complex]
        [--episodes 200] [--policies orca st2orl bc_lds] [--json results/tracker_FIELD_SCENARIO.json]

Validation cases 0..N-1 (never a test case). Value methods look ahead at constant velocity.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import fields, replace

import torch

from policy.agents.make import make_policy
from policy.crowd.config import SCENARIOS, CrowdConfig
from policy.crowd.world import CrowdWorld
from policy.perception.sensor import SensorConfig
from policy.perception.tracker import TrackerConfig
from policy.runner.rollout import evaluate
from policy.util.io import write_json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--field", choices=[f.name for f in fields(TrackerConfig)], default="occluded_coast")
    ap.add_argument("--values", type=int, nargs="+", default=[0, 8])
    ap.add_argument("--scenario", choices=sorted(SCENARIOS), default="complex")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--policies", nargs="+", default=["orca", "st2orl", "bc_lds"])
    ap.add_argument("--json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg, laser = CrowdConfig(scenario=args.scenario), SensorConfig("laser")
    out = {"scenario": args.scenario, "episodes": args.episodes, "phase": "val", "field": args.field, "results": {}}
    for name in args.policies:
        policy = make_policy(name, cfg, lookahead="cv")
        for v in args.values:
            sensor = replace(laser, tracker=replace(laser.tracker, **{args.field: v}))
            t0 = time.perf_counter()
            m = evaluate(
                policy,
                cfg,
                args.episodes,
                phase="val",
                progress=False,
                world=lambda s=sensor: CrowdWorld(cfg, sensor=s),
            )
            row = {"success": m["success_rate"], "collision": m["collision_rate"], "time_s": m["nav_time_s"]}
            out["results"].setdefault(name, {})[str(v)] = {**row, "wall_s": round(time.perf_counter() - t0, 1)}
            print(
                f"{name} {args.scenario} {args.field} {v}: success {row['success']:.3f} "
                f"collision {row['collision']:.3f}",
                flush=True,
            )
    if args.json:
        write_json(args.json, out)


if __name__ == "__main__":
    main()
