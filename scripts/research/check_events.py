"""Every shipped policy's test events against its committed metrics JSON, case by case.

    python scripts/research/check_events.py [--only st2orl sarl ...]

Evaluates policy/checkpoints/NAME_SCENARIO.pt on the cases its `NAME_SCENARIO[.cv].eval.json` was
made on (same lookahead, same episodes, the same sensor), with today's code and one torch thread, and compares every
case's (event, time_s). A refactor that keeps behaviour prints "identical" on every row and exits 0;
any difference is listed with the first cases that moved, and the exit status is 1.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from policy.agents.make import make_policy
from policy.crowd.config import CrowdConfig
from policy.crowd.world import CrowdWorld
from policy.perception.sensor import SensorConfig
from policy.runner.rollout import evaluate

SHIPPED = Path(__file__).resolve().parents[2] / "policy" / "checkpoints"


def check(path: Path) -> list[int]:
    """Case ids whose (event, time_s) differ from the JSON at `path`."""
    ref = json.loads(path.read_text())
    conf = ref["config"]
    cfg = CrowdConfig(scenario=ref["scenario"], time_limit=conf["time_limit"], robot_visible=conf["robot_visible"])
    policy = make_policy(conf["checkpoint"], cfg, lookahead=conf.get("lookahead", "cv"))
    phase = "test" if ref.get("seeds", [1000])[0] >= 1000 else "val"  # older JSONs: test cases, no "seeds"
    sensor = SensorConfig.from_dict(conf["sensor"]) if "sensor" in conf else None  # a `*.sensor.eval.json`
    world = lambda: CrowdWorld(cfg, sensor=sensor)  # noqa: E731
    got = evaluate(policy, cfg, ref["episodes"], phase=phase, progress=False, world=world)
    return [
        a["case"] for a, b in zip(ref["cases"], got["cases"]) if (a["event"], a["time_s"]) != (b["event"], b["time_s"])
    ]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", help="policy names (default: every shipped one)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    bad = 0
    for path in sorted(SHIPPED.glob("*.eval.json")):
        if args.only and not any(path.name.startswith(name + "_") for name in args.only):
            continue
        moved = check(path)
        bad += bool(moved)
        print(
            f"{path.name:36s} " + ("identical" if not moved else f"{len(moved)} cases differ: {moved[:10]}"), flush=True
        )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
