"""Every shipped policy among four crowds: ORCA humans (the training crowd) and social-force humans, each
blind to the robot or seeing it; test cases 0-499 (python scripts/report/humans_table.py).

Reads results/human_models/P_S_M[_visible].json, written by `st2orl evaluate --policy P --scenario S
--human-model M [--robot-visible] --episodes 500 --json ...` (the loop: docs/humans.md). A cell is
success / collision / time (s), and in brackets the policy's rank by success in that column (ties: the
shorter time first), so a rank that moves from the first column is a policy the crowd favours or not.
"""

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results/human_models"
POLICIES = (
    "orca",
    "st2orl",
    "iql",
    "bc",
    "cadrl",
    "lstm_rl",
    "sarl",
    "dsrnn",
    "st2orl_lds",
    "iql_lds",
    "bc_lds",
    "bc_laser",
    "st2orl_laser",
)
CROWDS = (
    ("orca", "ORCA humans"),
    ("orca_visible", "ORCA, robot visible"),
    ("sfm", "SFM"),
    ("sfm_visible", "SFM, robot visible"),
)


def read(policy: str, scenario: str, crowd: str) -> dict | None:
    path = RESULTS / f"{policy}_{scenario}_{crowd}.json"
    return json.loads(path.read_text()) if path.exists() else None


def ranks(cells: dict) -> dict:
    order = sorted((m for m in cells.items() if m[1]), key=lambda m: (-m[1]["success_rate"], m[1]["nav_time_s"]))
    return {p: i + 1 for i, (p, _) in enumerate(order)}


def table(scenario: str) -> list[str]:
    cells = {c: {p: read(p, scenario, c) for p in POLICIES} for c, _ in CROWDS}
    rank = {c: ranks(cells[c]) for c, _ in CROWDS}
    lines = [f"| {scenario} | " + " | ".join(label for _, label in CROWDS) + " |", "|---" * (len(CROWDS) + 1) + "|"]
    for p in POLICIES:
        row = []
        for c, _ in CROWDS:
            m = cells[c][p]
            row.append(
                "–"
                if m is None
                else f"{m['success_rate']:.3f} / {m['collision_rate']:.3f} / {m['nav_time_s']:.1f} ({rank[c][p]})"
            )
        if any(r != "–" for r in row):
            lines.append(f"| {p} | " + " | ".join(row) + " |")
    return lines


def main():
    print("\n".join(table("simple")))
    print()
    print("\n".join(table("complex")))


if __name__ == "__main__":
    main()
