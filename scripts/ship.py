"""Ship a training run's best-on-validation checkpoint as policy/checkpoints/NAME_SCENARIO.pt.

    python scripts/ship.py RUN_DIR NAME

Beside it: NAME_SCENARIO.log.jsonl (the run's validation curve), NAME_SCENARIO.eval.json (test
cases 0-499, the `st2orl evaluate` metrics; for a value method with the query_env lookahead, and
NAME_SCENARIO.cv.eval.json with cv; for a perception-trained one, NAME_SCENARIO.sensor.eval.json through
its sensor in 2D) and NAME_SCENARIO.cmd (the commands that made them).
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

from policy.agents.checkpoint import read_checkpoint
from policy.agents.make import SHIPPED_DIR
from policy.cli.args import sensor_flags
from policy.crowd.config import SCENARIOS

ROOT = Path(__file__).resolve().parents[1]


def main():
    run, name = Path(sys.argv[1]), sys.argv[2]
    ck = read_checkpoint(run / "policy.pt")
    scenario = ck["env_config"]["scenario"]
    stem = SHIPPED_DIR / f"{name}_{scenario}"
    SHIPPED_DIR.mkdir(exist_ok=True)
    shutil.copy(run / "policy.pt", stem.with_suffix(".pt"))
    shutil.copy(run / "log.jsonl", f"{stem}.log.jsonl")
    base = ["st2orl", "evaluate", "--policy", name, "--scenario", scenario, "--episodes", "500"]
    stem_rel = stem.relative_to(ROOT)
    if "value_rl" in ck:
        runs = [
            base + ["--lookahead", "query_env", "--json", f"{stem_rel}.eval.json"],
            base + ["--lookahead", "cv", "--json", f"{stem_rel}.cv.eval.json"],
        ]
        at = f"RL episode {ck['episode']}"
    else:
        runs = [base + ["--json", f"{stem_rel}.eval.json"]]
        if ck.get("sensor"):
            runs.append(base + [*sensor_flags(ck["sensor"]), "--json", f"{stem_rel}.sensor.eval.json"])
        at = f"{ck['train_transitions']} env steps" if "ppo" in ck else f"update {ck['update']}"
    for cmd in runs:
        subprocess.run([sys.executable, "-m", "policy", *cmd[1:]], check=True, cwd=ROOT)
    threads, command = ck.get("threads", 1), ck["command"]
    if command.endswith(" --resume"):  # a continued run: resuming is exact, so one plain run gives the same
        command = (
            f"{command[: -len(' --resume')]}\n# (the run was started with a smaller --updates and "
            "continued with this command plus --resume; a resumed run equals an uninterrupted one)"
        )
    data = ck.get("dataset") or []
    collect = "".join(  # a run on several datasets (crowd sizes) lists each
        f"# its dataset (sha256 {d['sha256'][:12]}...):\nst2orl collect --scenario {d['attrs']['scenario']} "
        f"--transitions {d['attrs']['transitions']} --seed {d['attrs']['seed']}"
        + _humans_flag(d["attrs"])
        + "".join(f" {f}" for f in sensor_flags(d["attrs"].get("sensor")))
        + f" --out {d['path']}\n"
        for d in ([data] if isinstance(data, dict) else data)
    )
    Path(f"{stem}.cmd").write_text(
        collect + f"# trained ({at}, validation success {ck['val_success']:.3f}, {threads} torch thread"
        f"{'s' * (threads > 1)}):\n{command}\n"
        f"# evaluated on test cases 0-499:\n" + "".join(" ".join(c) + "\n" for c in runs)
    )


def _humans_flag(attrs: dict) -> str:
    """`--humans N` where the dataset's crowd is not its scenario's paper size."""
    humans = json.loads(attrs["env_config"])["human_num"]
    return "" if humans == SCENARIOS[attrs["scenario"]] else f" --humans {humans}"


if __name__ == "__main__":
    main()
