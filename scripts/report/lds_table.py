"""Which policy for the LDS: success on test cases 0-499 in 2D (truth and through the LDS) and on the
ladder's PyBullet rungs, one row per policy and scenario (python scripts/report/lds_table.py).

Reads results/ladder_P_S.json (`st2orl sim2sim --ladder`), policy/checkpoints/P_S.sensor.eval.json
(perception-trained, `scripts/ship.py`) or results/lds_2d/P_S.json (the others: `st2orl evaluate
--policy P --scenario S --episodes 500 --perception tracker --max-range 3.5 --miss-prob 0.1 --json ...`).
"""

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
POLICIES = ("orca", "st2orl", "dsrnn", "st2orl_lds", "bc_lds", "iql_lds")
RUNGS = ("1 2D holonomic", "5 PyBullet + tracker", "6 PyBullet + tracker, 3.5 m, 10% missed")


def _read(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


HEADER = (
    "| scenario | policy | trained on | 2D, truth | 2D, LDS | PyBullet + tracker (rung 5) | PyBullet + LDS (rung 6) |"
)


def main():
    print(HEADER)
    print("|---|---|---|---|---|---|---|")
    for s in ("simple", "complex"):
        for p in POLICIES:
            ladder = _read(ROOT / f"results/ladder_{p}_{s}.json")
            lds = _read(ROOT / f"policy/checkpoints/{p}_{s}.sensor.eval.json") or _read(
                ROOT / f"results/lds_2d/{p}_{s}.json"
            )
            truth = _read(ROOT / f"policy/checkpoints/{p}_{s}.eval.json") if p != "orca" else None
            if lds is None:
                continue
            rung = {r: ladder["results"][r]["success_rate"] if ladder else None for r in RUNGS}
            rung1 = rung[RUNGS[0]] if ladder else (truth or {}).get("success_rate")
            cell = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
            trained = "LDS + truth" if p.endswith("_lds") else ("online, truth" if p == "dsrnn" else "truth")
            if p == "orca":
                trained = "–"
            print(
                f"| {s} | {p} | {trained} | {cell(rung1)} | {cell(lds['success_rate'])} | "
                f"{cell(rung[RUNGS[1]])} | {cell(rung[RUNGS[2]])} |"
            )


if __name__ == "__main__":
    main()
