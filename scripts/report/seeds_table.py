"""The three-seeds table of the offline methods (docs/results.md), from results/seeds.json.

    python scripts/report/seeds_table.py                       # the table (the docs block's command)
    python scripts/report/seeds_table.py --commands            # the `st2orl sweep` of every recipe and scenario
    python scripts/report/seeds_table.py --merge NAME RUN ...  # finished runs (RUN/test.json, RUN/log.jsonl,
                                                               # a name ending _sSEED) become recipe NAME's rows

Each recipe is one `st2orl sweep` per scenario (the updates differ by scenario): a plain `st2orl train ...
--seed S --threads 1` per seed, resumable, then `st2orl evaluate` on test cases 0-499. Selection is the
trainer's own (best validation success over cases 0-499). `--merge` replaces the rows of the seeds it is given
and keeps the others as they were measured.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
from pathlib import Path

from policy.training.sweep import seed_row, seed_table

ROOT = Path(__file__).resolve().parents[2]
SEEDS_JSON = ROOT / "results" / "seeds.json"
SCENARIOS = ("simple", "complex")
# name: (its label, its `st2orl train` flags beyond --algo, the updates per scenario); the long runs first
RECIPES = {
    # the critic's expectile 0.7, chosen on validation (docs/learning_notes.md sections 9 and 10); complex to
    # 30,000 updates, its curves still rising at 20,000 (section 14)
    "st2orl_tau07": ("ST2-ORL (τ = 0.7)", "st2orl", ["tau=0.7"], {"simple": 15_000, "complex": 30_000}),
    # the same with each batch row mirrored about the robot->goal axis with probability 1/2 (section 18)
    "st2orl_tau07_mirror": (
        "ST2-ORL (τ = 0.7, mirrored)",
        "st2orl",
        ["tau=0.7", "augment=mirror"],
        {"simple": 15_000, "complex": 30_000},
    ),
    # complex: first run to 15,000, then resumed (exactly) to 20,000, its validation curve still rising
    "st2orl": ("ST2-ORL (τ = 0.8, the paper's)", "st2orl", [], {"simple": 15_000, "complex": 20_000}),
    "bc": ("BC", "bc", [], {"simple": 20_000, "complex": 20_000}),
    "iql": ("IQL (β = 100, the paper's)", "iql", [], {"simple": 20_000, "complex": 20_000}),
    "iql_b3": ("IQL (β = 3, tuned)", "iql", ["beta=3"], {"simple": 20_000, "complex": 20_000}),  # section 2
}


def sweep_command(name: str, scenario: str) -> str:
    _, algo, axes, updates = RECIPES[name]
    axes = [*axes, f"updates={updates[scenario]}"]
    return shlex.join(
        ["st2orl", "sweep", "--algo", algo, "--scenarios", scenario, "--seeds", "0", "1", "2"]
        + [a for axis in axes for a in ("--axis", axis)]
        + ["--out", f"runs/seeds/{name}", "--slots", "2"]
    )


def merge(name: str, runs: list[Path], seeds_json: Path) -> None:
    if name not in RECIPES:
        raise SystemExit(f"--merge {name}: not a recipe; one of {', '.join(RECIPES)}")
    per = json.loads(seeds_json.read_text()) if seeds_json.exists() else {}
    for run in runs:
        seed = re.search(r"_s(\d+)$", run.name)
        if seed is None or not (run / "test.json").is_file():
            raise SystemExit(f"{run}: not a finished run (its name ends _sSEED, its test.json exists)")
        scenario = json.loads((run / "test.json").read_text())["scenario"]
        rows = per.setdefault(name, {}).setdefault(scenario, [])
        row = seed_row(run, int(seed.group(1)))
        rows[:] = sorted([r for r in rows if r["seed"] != row["seed"]] + [row], key=lambda r: r["seed"])
        print(f"{name} {scenario} s{row['seed']}: success {row['success']:.3f} <- {run}")
    per = {n: per[n] for n in RECIPES if n in per}
    seeds_json.write_text(json.dumps(per, indent=1) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--commands", action="store_true", help="print the sweep of every recipe and scenario")
    ap.add_argument("--merge", nargs="+", metavar=("NAME", "RUN"), help="a recipe's name, then its finished runs")
    ap.add_argument("--json", type=Path, default=SEEDS_JSON, help="the per-seed rows (default: results/seeds.json)")
    args = ap.parse_args()
    if args.commands:
        print("\n".join(sweep_command(n, s) for n in RECIPES for s in SCENARIOS))
        return
    if args.merge:
        merge(args.merge[0], [Path(r) for r in args.merge[1:]], args.json)
    per = json.loads(args.json.read_text())
    labels = {n: label for n, (label, *_) in RECIPES.items()}
    print("\n\n".join("\n".join(seed_table(per, scenario, labels)) for scenario in SCENARIOS))


if __name__ == "__main__":
    main()
