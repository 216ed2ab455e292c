"""One table of sim-to-sim ladders: Success / disc overlap per rung, one row per JSON written by
`st2orl sim2sim --ladder --json ...` (python scripts/report/ladder_table.py FILE.json [...]).

With no arguments it reads results/ladder_P_{simple,complex}.json (test cases) for P in orca, st2orl,
dsrnn and the perception-trained st2orl_lds, bc_lds and iql_lds, where they exist.
"""

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
POLICIES = ("orca", "st2orl", "dsrnn", "st2orl_lds", "bc_lds", "iql_lds")


def cells(m: dict) -> str:
    overlap = m["deploy"]["model_overlap_rate"] if "deploy" in m else m["collision_rate"]
    return f"{m['success_rate']:.2f} / {overlap:.2f}"


def main():
    files = [Path(a) for a in sys.argv[1:]] or [
        ROOT / f"results/ladder_{p}_{s}.json" for p in POLICIES for s in ("simple", "complex")
    ]
    ladders = [json.loads(f.read_text()) for f in files if f.exists()]
    # every rung any ladder ran, in order: a ladder run before the laser's rung 7 shows "–" there
    rungs = list(dict.fromkeys(r for d in ladders for r in d["results"]))
    print("| policy | scenario | cases | " + " | ".join(rungs) + " | wall (workers) |")
    print("|---|---|---|" + "---|" * len(rungs) + "---|")
    for d in ladders:
        row = " | ".join(cells(d["results"][r]) if r in d["results"] else "–" for r in rungs)
        print(
            f"| {d['policy']} | {d['scenario']} | {d['phase']} 0–{d['episodes'] - 1} | {row} "
            f"| {d['elapsed_s'] / 60:.1f} min ({d['workers']}) |"
        )


if __name__ == "__main__":
    main()
