"""The offline methods over three seeds: train, evaluate on the test cases, tabulate.

    python scripts/research/seed_runs.py train [--slots 2]   # every run of GRID, `--slots` at a time, one thread each
    python scripts/research/seed_runs.py eval                # test cases 0-499 of each finished run's policy.pt
    python scripts/research/seed_runs.py table               # results/seeds.json and the mean / 95% interval table
    python scripts/research/seed_runs.py curves              # validation success of every run at every validation
    python scripts/research/seed_runs.py print               # the exact commands, one a line
    ... --methods bc iql                            # any verb on some rows of GRID only

Each run is a plain `st2orl train` in runs/seeds/NAME_SCENARIO_sS with its own lock, log and resume.pt:
a run that was stopped continues with --resume, a finished one is skipped, so `train` can be started
again after any interruption. Selection is the trainer's own (best validation success over cases
0-499); test cases are read only by `eval`.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

from policy.training.sweep import seed_row, seed_table
from policy.util.io import lock_holder

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "runs" / "seeds"
SEEDS = (0, 1, 2)
SCENARIOS = ("simple", "complex")
# name: (the train flags beyond --algo/--dataset/--seed, the updates per scenario)
GRID = {
    # complex: first run to 15,000, then resumed (exactly) to 20,000, its validation curve still rising
    "st2orl": (["--algo", "st2orl"], {"simple": 15_000, "complex": 20_000}),
    # the critic's expectile 0.7, chosen on validation (docs/learning_notes.md sections 9 and 10); complex to
    # 30,000 updates, its curves still rising at 20,000 (section 14)
    "st2orl_tau07": (["--algo", "st2orl", "--tau", "0.7"], {"simple": 15_000, "complex": 30_000}),
    "bc": (["--algo", "bc"], {"simple": 20_000, "complex": 20_000}),
    "iql": (["--algo", "iql"], {"simple": 20_000, "complex": 20_000}),  # the paper's beta = 100
    # beta = 3: tuned on validation (docs/learning_notes.md section 2)
    "iql_b3": (["--algo", "iql", "--beta", "3"], {"simple": 20_000, "complex": 20_000}),
}
ORDER = ("st2orl_tau07", "st2orl", "bc", "iql", "iql_b3")
LABEL = {
    "st2orl_tau07": "ST2-ORL (τ = 0.7)",
    "st2orl": "ST2-ORL (τ = 0.8, the paper's)",
    "bc": "BC",
    "iql": "IQL (β = 100, the paper's)",
    "iql_b3": "IQL (β = 3, tuned)",
}  # the long runs first, so that the two slots end together


def run_dir(name: str, scenario: str, seed: int) -> Path:
    return RUNS / f"{name}_{scenario}_s{seed}"


def train_cmd(name: str, scenario: str, seed: int) -> list[str]:
    flags, updates = GRID[name][0], GRID[name][1][scenario]
    return [
        "st2orl",
        "train",
        *flags,
        "--dataset",
        f"data/{scenario}.h5",
        "--out",
        str(run_dir(name, scenario, seed).relative_to(ROOT)),
        "--seed",
        str(seed),
        "--updates",
        str(updates),
        "--threads",
        "1",
    ]


def eval_cmd(name: str, scenario: str, seed: int) -> list[str]:
    run = run_dir(name, scenario, seed).relative_to(ROOT)
    return [
        "st2orl",
        "evaluate",
        "--policy",
        f"{run}/policy.pt",
        "--scenario",
        scenario,
        "--episodes",
        "500",
        "--json",
        f"{run}/test.json",
    ]


def jobs(methods=ORDER) -> list[tuple[str, str, int]]:
    return [(n, sc, s) for n in ORDER if n in methods for s in SEEDS for sc in reversed(SCENARIOS)]


def finished(name: str, scenario: str, seed: int) -> bool:
    log = run_dir(name, scenario, seed) / "log.jsonl"
    rows = [json.loads(x) for x in log.read_text().splitlines()] if log.exists() else []
    return bool(rows) and rows[-1]["update"] >= GRID[name][1][scenario]


def busy(name: str, scenario: str, seed: int) -> bool:
    """A training of this run is alive (started by another driver that was stopped, say)."""
    return lock_holder(run_dir(name, scenario, seed) / "run.lock") is not None


def py(cmd: list[str]) -> list[str]:
    """`st2orl ...` as this interpreter's `python -m policy ...` (the package of this checkout)."""
    return [sys.executable, "-m", "policy", *cmd[1:]]


def train(slots: int, methods=ORDER) -> None:
    """Every unfinished run, `slots` at a time. A run whose training is alive elsewhere (a driver that was
    stopped leaves its trainings running) holds a slot until it ends."""
    queue = [j for j in jobs(methods) if not finished(*j)]
    running: list[tuple[subprocess.Popen, tuple]] = []
    while True:
        queue = [j for j in queue if not finished(*j)]
        elsewhere = [j for j in queue if busy(*j)]
        free = [j for j in queue if j not in elsewhere]
        if not (free or elsewhere or running):
            return
        while free and len(running) + len(elsewhere) < slots:
            job = free.pop(0)
            queue.remove(job)
            cmd, out = train_cmd(*job), run_dir(*job)
            resume = (out / "resume.pt").exists()
            out.parent.mkdir(parents=True, exist_ok=True)
            log = open(f"{out}.out", "a")
            print(f"{time.strftime('%H:%M:%S')} start {shlex.join(cmd)}{' --resume' if resume else ''}", flush=True)
            running.append(
                (
                    subprocess.Popen(
                        py(cmd) + (["--resume"] if resume else []), cwd=ROOT, stdout=log, stderr=subprocess.STDOUT
                    ),
                    job,
                )
            )
        time.sleep(5)
        for p, job in list(running):
            if p.poll() is not None:
                running.remove((p, job))
                print(f"{time.strftime('%H:%M:%S')} done {job} exit {p.returncode}", flush=True)


def evaluate(slots: int, methods=ORDER) -> None:
    todo = [job for job in jobs(methods) if finished(*job) and not (run_dir(*job) / "test.json").exists()]
    for i in range(0, len(todo), slots):  # `slots` at a time, one thread each
        procs = [
            subprocess.Popen(py(eval_cmd(*job)), cwd=ROOT, stdout=subprocess.DEVNULL) for job in todo[i : i + slots]
        ]
        if any(p.wait() for p in procs):
            sys.exit("an evaluation failed")


def table(methods=ORDER) -> None:
    """results/seeds.json, each run found here replacing its row (the others stay as they were
    measured, on whatever machine trained them), and the table of its means."""
    out = ROOT / "results" / "seeds.json"
    per = json.loads(out.read_text()) if out.exists() else {}
    for name, scenario, seed in jobs(methods):
        run = run_dir(name, scenario, seed)
        if not (run / "test.json").exists():
            continue
        rows = per.setdefault(name, {}).setdefault(scenario, [])
        rows[:] = sorted([r for r in rows if r["seed"] != seed] + [seed_row(run, seed)], key=lambda r: r["seed"])
    for rows in (r for by in per.values() for r in by.values()):
        for r in rows:  # the rows of earlier stops named the selected update alone
            if "selected_update" in r:
                r["selected_at"] = {"update": r.pop("selected_update")}
    per = {name: per[name] for name in ORDER if name in per}
    out.write_text(json.dumps(per, indent=1) + "\n")
    print(f"per-seed numbers -> {out.relative_to(ROOT)}")
    for scenario in SCENARIOS:
        print("\n" + "\n".join(seed_table(per, scenario, LABEL)))


def curves() -> None:
    """Markdown rows: validation success (cases 0-499) per run and validation point, the pick in bold."""
    for name in ORDER:
        for scenario in SCENARIOS:
            for seed in SEEDS:
                log = run_dir(name, scenario, seed) / "log.jsonl"
                if not log.exists():
                    continue
                rows = [json.loads(x) for x in log.read_text().splitlines()]
                best = max(rows, key=lambda r: r["val_success"])
                cells = [f"**{r['val_success']:.3f}**" if r is best else f"{r['val_success']:.3f}" for r in rows]
                rate = [
                    (b["update"] - a["update"]) / (b["wall_s"] - a["wall_s"])
                    for a, b in zip(rows, rows[1:])
                    if b["wall_s"] > a["wall_s"]
                ]
                print(
                    f"| {name} | {scenario} | {seed} | {' / '.join(cells)} | {best['val_time_s']:.2f} s | "
                    f"{min(rate):.1f}–{max(rate):.1f} |"
                    if rate
                    else "|"
                )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("train", "eval", "table", "markdown", "curves", "print"))
    ap.add_argument("--slots", type=int, default=2, help="trainings (or evaluations) at once, one torch thread each")
    ap.add_argument("--methods", nargs="+", choices=ORDER, default=ORDER, help="only these rows of GRID")
    args = ap.parse_args()
    if args.what == "train":
        train(args.slots, args.methods)
    elif args.what == "eval":
        evaluate(args.slots, args.methods)
    elif args.what == "table":
        table(args.methods)
    elif args.what == "markdown":  # the table of results/seeds.json as committed, nothing read from runs/
        per = json.loads((ROOT / "results" / "seeds.json").read_text())
        print("\n\n".join("\n".join(seed_table(per, scenario, LABEL)) for scenario in SCENARIOS))
    elif args.what == "curves":
        curves()
    else:
        for job in jobs(args.methods):
            print(shlex.join(train_cmd(*job)))
            print(shlex.join(eval_cmd(*job)))


if __name__ == "__main__":
    main()
