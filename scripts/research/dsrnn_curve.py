"""DS-RNN's learning curves from its run logs (python scripts/research/dsrnn_curve.py [LOG ...]).

With no arguments it reads the shipped policy/checkpoints/dsrnn_*.log.jsonl and the ablation logs
results/logs/ablate_dsrnn_*.jsonl (docs/learning_notes.md §6). Prints one
markdown row per validation point (env steps, success, collision, time) and draws the validation
success of every log against env steps to docs/figures/dsrnn_curve.png.
"""

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

ROOT = Path(__file__).resolve().parents[2]


def validation(log: Path) -> list[dict]:
    return [r for r in map(json.loads, log.read_text().splitlines()) if r.get("phase") == "val"]


def main():
    logs = [Path(a) for a in sys.argv[1:]] or [
        *sorted((ROOT / "policy/checkpoints").glob("dsrnn_*.log.jsonl")),
        *sorted((ROOT / "results/logs").glob("ablate_dsrnn_*.jsonl")),
    ]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for log in logs:
        rows = validation(log)
        label = log.parent.name if log.name == "log.jsonl" else log.name.split(".")[0]
        print(f"\n{label}: | env steps | val success | val collision | val time (s) | wall (min) |")
        for r in rows:
            t = "-" if r["val_time_s"] is None else f"{r['val_time_s']:.1f}"
            print(
                f"| {r['transitions']:,} | {r['val_success']:.2f} | {r['val_collision']:.2f} | {t} "
                f"| {r['wall_s'] / 60:.1f} |"
            )
        ax.plot([r["transitions"] / 1e6 for r in rows], [r["val_success"] for r in rows], marker=".", label=label)
    ax.set(xlabel="environment steps (M)", ylabel="validation success (100 cases)", ylim=(0, 1))
    ax.grid(alpha=0.3)
    ax.legend()
    out = ROOT / "docs/figures/dsrnn_curve.png"
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"\ncurve -> {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
