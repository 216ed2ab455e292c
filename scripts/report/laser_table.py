"""The laser's rung of the ladder beside the tracker's rungs, from the committed JSONs (no rollouts).

    python scripts/report/laser_table.py [--rung7 results/rung7] [--ladders results]

Rung 7 of each policy and scenario is `results/rung7/P_S.json`, made by
`st2orl deploy --policy P --scenario S --perception laser --episodes 500 --workers 2 --json ...`, and the
same laser in the 2D world `results/laser2d/P_S.json`, by
`st2orl evaluate --policy P --scenario S --perception laser --episodes 500 --json ...`; rungs 1, 5 and 6 come
from the policy's ladder (`results/ladder_P_S.json`) where there is one, rung 1 otherwise from the
checkpoint's own evaluation (`policy/checkpoints/P_S.eval.json`, the same 500 cases); a laser-trained
model's 2D + laser cell is its own `P_S.sensor.eval.json`.
Cells are success / disc overlap; a dash where no JSON holds the row.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

LADDER_ROWS = ("1 2D holonomic", "5 PyBullet + tracker", "6 PyBullet + tracker, 3.5 m, 10% missed")
POLICIES = ("orca", "st2orl", "dsrnn", "bc_lds", "st2orl_lds", "bc_laser", "st2orl_laser")


def cell(m: dict | None) -> str:
    if m is None:
        return "–"
    overlap = m.get("deploy", {}).get("model_overlap_rate", m["collision_rate"])
    return f"{m['success_rate']:.3f} / {overlap:.3f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rung7", default="results/rung7")
    ap.add_argument("--ladders", default="results")
    args = ap.parse_args(argv)
    head = ["policy", "scenario", *LADDER_ROWS, "2D + laser", "7 PyBullet + laser", "laser's share of the deploy"]
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for scenario in ("simple", "complex"):
        for policy in POLICIES:
            seven = Path(args.rung7) / f"{policy}_{scenario}.json"
            if not seven.is_file():
                continue
            m7 = json.loads(seven.read_text())
            ladder = Path(args.ladders) / f"ladder_{policy}_{scenario}.json"
            rows = json.loads(ladder.read_text())["results"] if ladder.is_file() else {}
            own = Path("policy/checkpoints") / f"{policy}_{scenario}.eval.json"
            if LADDER_ROWS[0] not in rows and own.is_file():
                rows[LADDER_ROWS[0]] = json.loads(own.read_text())
            flat = Path(args.rung7).parent / "laser2d" / f"{policy}_{scenario}.json"
            if policy.endswith("_laser"):  # its own sensor: the evaluation it ships with
                flat = Path("policy/checkpoints") / f"{policy}_{scenario}.sensor.eval.json"
            two_d = json.loads(flat.read_text()) if flat.is_file() else None
            share = f"{m7['deploy']['time_split'].get('laser', 0):.0%}"
            cells = [cell(rows.get(r)) for r in LADDER_ROWS] + [cell(two_d), cell(m7), share]
            print(f"| {policy} | {scenario} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
