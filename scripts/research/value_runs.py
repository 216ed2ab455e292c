"""The shipped value methods' training runs, from their logs (python scripts/research/value_runs.py).

For each of cadrl, lstm_rl, sarl and scenario: validation success after imitation, the validation
curve every 1,000 RL episodes, the selected checkpoint (RL episode, transitions), the run's total
transitions, wall time, and the test-case Efficiency at the checkpoint's and at the run's count.
"""

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CHECKPOINTS = ROOT / "policy" / "checkpoints"


def main():
    print(
        "| method | scenario | val success: imitation, then every 1,000 RL episodes | selected (RL ep, transitions) "
        "| run total transitions | wall | Efficiency: checkpoint / run total |"
    )
    print("|---|---|---|---|---|---|---|")
    for algo in ("cadrl", "lstm_rl", "sarl"):
        for scenario in ("simple", "complex"):
            log = CHECKPOINTS / f"{algo}_{scenario}.log.jsonl"
            if not log.exists():
                continue
            rows = [json.loads(line) for line in log.read_text().splitlines()]
            val = [r for r in rows if "val_success" in r]
            best = max(val, key=lambda r: r["val_success"])  # max keeps the first best, as the trainer does
            total, wall = val[-1]["transitions"], val[-1]["wall_s"]
            m = json.loads((CHECKPOINTS / f"{algo}_{scenario}.eval.json").read_text())
            reward = m["reward_crowdnav_g0.99"]
            curve = ", ".join(f"{r['val_success']:.2f}" for r in val)
            print(
                f"| {algo} | {scenario} | {curve} | {best['episode']}, {best['transitions']:,} | {total:,} "
                f"| {wall / 60:.0f} min | {reward / best['transitions'] * 1e5:.3f} / {reward / total * 1e5:.3f} |"
            )


if __name__ == "__main__":
    main()
