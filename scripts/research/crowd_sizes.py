"""Every shipped policy among other crowd sizes than it was trained with.

    python scripts/research/crowd_sizes.py [--sizes 3 6 9 12 18] [--episodes 500] [--json results/crowd_sizes.json]
                                  [--policies ...] [--scenarios ...]   # a part, e.g. one per process
    python scripts/research/crowd_sizes.py --figure docs/figures/crowd_sizes.png   # from the JSON, no rollouts
    python scripts/research/crowd_sizes.py --table                                 # the markdown table of the JSON
    python scripts/research/crowd_sizes.py --nearest --json results/crowd_sizes_nearest.json   # `--nearest K`

Test cases 0..N-1 of the 2D world, each scenario with its own trained policies, the value methods with
the deployable constant-velocity lookahead; IQL's MLP reads exactly its trained count, so it has that
cell only. With `--nearest` every policy perceives only as many humans, the nearest, as it was trained
among (`st2orl evaluate --nearest K`; ORCA: the scenario's count), and the MLP runs at every larger crowd
too; DS-RNN, which `--nearest` refuses, is left out. `--phase val` runs validation cases instead. The
JSON is written after every cell and a cell already in it is skipped: the script can be stopped and
started again. One torch thread.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

from policy.agents.make import make_policy
from policy.agents.methods import LEARNED
from policy.crowd.config import SCENARIOS, CrowdConfig
from policy.runner.rollout import evaluate
from policy.util.errors import UserError
from policy.util.io import write_json

POLICIES = ("orca", *LEARNED)


def cells(results: dict, sizes, policies, scenarios):
    for scenario in scenarios:
        for name in policies:
            for n in sizes:
                if str(n) not in results.get(scenario, {}).get(name, {}):
                    yield scenario, name, n


def figure(data: dict, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, scenario in zip(axes, sorted(SCENARIOS)):
        for name in POLICIES:  # one colour per policy, whatever order the cells were run in
            row = data["results"].get(scenario, {}).get(name, {})
            sizes = sorted(int(n) for n in row)
            if len(sizes) > 1:
                ax.plot(sizes, [row[str(n)]["success"] for n in sizes], marker="o", label=name)
        ax.axvline(SCENARIOS[scenario], color="grey", lw=0.8, ls=":")
        shown = f", shown the {SCENARIOS[scenario]} nearest" if data.get("nearest") else ""
        ax.set_title(f"{scenario} (trained with {SCENARIOS[scenario]} humans{shown})")
        ax.set_xlabel("humans")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"success, {data.get('phase', 'test')} cases 0-{data['episodes'] - 1}")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"figure -> {out}")


def table(data: dict) -> None:
    for scenario in sorted(data["results"]):
        by_policy = data["results"][scenario]
        sizes = sorted({int(n) for row in by_policy.values() for n in row})
        head = " | ".join(f"{n}{' (trained)' if n == SCENARIOS[scenario] else ''}" for n in sizes)
        print(f"\n| {scenario}: success / time | {head} |\n|---|{'---|' * len(sizes)}")
        for name in POLICIES:
            row = by_policy.get(name, {})
            if not row:
                continue
            cells = [
                "–" if str(n) not in row else f"{row[str(n)]['success']:.3f} / {row[str(n)]['time_s'] or 0:.1f} s"
                for n in sizes
            ]
            print(f"| {name} | {' | '.join(cells)} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", nargs="+", type=int, default=[3, 6, 9, 12, 18])
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--phase", choices=("test", "val"), default="test")
    ap.add_argument("--nearest", action="store_true", help="each policy perceives its trained count of nearest humans")
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=POLICIES)
    ap.add_argument("--scenarios", nargs="+", default=sorted(SCENARIOS), choices=sorted(SCENARIOS))
    ap.add_argument("--json", default="results/crowd_sizes.json")
    ap.add_argument("--figure", help="draw this PNG from --json and stop")
    ap.add_argument("--table", action="store_true", help="print the table of --json and stop")
    args = ap.parse_args(argv)
    path = Path(args.json)
    run = {"episodes": args.episodes, "phase": args.phase, "nearest": args.nearest}
    data = json.loads(path.read_text()) if path.exists() else {**run, "results": {}}
    if args.figure or args.table:
        figure(data, args.figure) if args.figure else table(data)
        return 0
    held = {k: data.get(k, default) for k, default in (("episodes", None), ("phase", "test"), ("nearest", False))}
    if held != run:
        sys.exit(f"{path} holds cells of {held}, not {run}: give those flags or another --json")
    torch.set_num_threads(1)
    for scenario, name, n in list(cells(data["results"], args.sizes, args.policies, args.scenarios)):
        cfg = CrowdConfig(scenario=scenario, human_num=n)
        nearest = SCENARIOS[scenario] if args.nearest else None  # every shipped policy's trained count
        t0 = time.perf_counter()
        try:
            policy = make_policy(name, cfg, lookahead="cv", nearest=nearest)
        except UserError as e:  # an MLP at another count, DS-RNN with --nearest: no cell
            print(f"{scenario} {name} {n}: none ({e})", flush=True)
            continue
        m = evaluate(policy, cfg, args.episodes, phase=args.phase, progress=False)
        data["results"].setdefault(scenario, {}).setdefault(name, {})[str(n)] = {
            "success": m["success_rate"],
            "collision": m["collision_rate"],
            "timeout": m["timeout_rate"],
            "time_s": m["nav_time_s"],
        }
        write_json(path, data)
        print(f"{scenario} {name} {n}: {m['success_rate']:.3f} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
