"""Regression guard: the first test cases of every shipped evaluation, run again, end as its committed JSON says.

Each `policy/checkpoints/NAME.cmd` holds the `st2orl evaluate` lines that wrote NAME's `*.eval.json`
(true crowd, `--lookahead cv`, `--perception tracker ...`); ORCA's tables come from
`st2orl evaluate --policy orca --scenario S --json results/orca_S.json` (docs/results.md). The test
runs each of those command lines as written, with only `--episodes` and `--json` replaced, and compares
case by case: seed, event and time exactly (times are whole steps times dt, so exact in binary), the
per-case Reward (where the JSON records it) to 1e-5. Rewards cannot be exact: a float32 network's
actions round differently in another lock-step batch shape (the JSONs ran 500 or 100 episodes together,
this runs 20) and on another CPU's kernels; that moves a case's Reward by up to 6e-7 here, and not one
event or step count. Through the laser it moves more: a robot 1e-7 m elsewhere can turn a beam that grazes
a leg into a miss, the detector's person moves by centimetres and the episode by a step (6 of bc_laser's
first 20 simple cases, none of its events). Laser evaluations are compared by event, in at least 18 of 20.
"""

import json
import shlex
from pathlib import Path

import pytest

from policy.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINTS = ROOT / "policy" / "checkpoints"
RESULTS = ROOT / "results"
CASES = 20
LASER_EVENTS_KEPT = 18  # of CASES: a laser evaluation's events, rerun in another lock-step batch
REWARD_TOLERANCE = 1e-5  # 15x the largest drift measured over these cases (6.2e-7, bc_lds_complex.sensor)


def _shipped_evaluations() -> dict[str, tuple[list[str], Path]]:
    """JSON file name -> (the argv after `st2orl` that wrote it, its path)."""
    found = {}
    for cmd in sorted(CHECKPOINTS.glob("*.cmd")):
        for line in cmd.read_text().splitlines():
            if line.startswith("st2orl evaluate "):
                argv = shlex.split(line)[1:]
                path = ROOT / argv[argv.index("--json") + 1]
                found[path.name] = (argv, path)
    for path in sorted(RESULTS.glob("orca_*.json")):  # made by the command in docs/results.md
        config = json.loads(path.read_text())["config"]
        argv = ["evaluate", "--policy", "orca", "--scenario", config["scenario"], "--episodes", "500"]
        found[path.name] = ([*argv, "--safety-space", str(config["safety_space"]), "--json", str(path)], path)
    return found


EVALUATIONS = _shipped_evaluations()


def _replace(argv: list[str], flag: str, value: str) -> list[str]:
    i = argv.index(flag)
    return [*argv[: i + 1], value, *argv[i + 2 :]]


def _missing_or_changed(recorded: dict, rerun: dict, prefix: str = "") -> list[str]:
    """Keys of the recorded config the rerun lacks or holds another value for (new keys are fine)."""
    out = []
    for key, value in recorded.items():
        if key not in rerun:
            out.append(f"{prefix}{key}: missing")
        elif isinstance(value, dict) and isinstance(rerun[key], dict):
            out += _missing_or_changed(value, rerun[key], f"{prefix}{key}.")
        elif rerun[key] != value:
            out.append(f"{prefix}{key}: {value!r} -> {rerun[key]!r}")
    return out


def test_every_shipped_checkpoint_has_an_evaluation_this_file_reruns():
    evaluated = {p.name for p in CHECKPOINTS.glob("*.json")}
    assert evaluated and evaluated <= set(EVALUATIONS), f"no .cmd line wrote {sorted(evaluated - set(EVALUATIONS))}"
    for weights in CHECKPOINTS.glob("*.pt"):
        assert (CHECKPOINTS / f"{weights.stem}.eval.json").is_file(), f"{weights.name} ships without its eval JSON"
    assert {"orca_simple.json", "orca_complex.json"} <= set(EVALUATIONS)


@pytest.mark.parametrize("name", sorted(EVALUATIONS), ids=lambda name: name.removesuffix(".json"))
def test_shipped_evaluation_reproduces_its_first_cases(name, tmp_path, capsys):
    argv, path = EVALUATIONS[name]
    recorded = json.loads(path.read_text())
    rerun_json = tmp_path / name
    argv = _replace(_replace(argv, "--episodes", str(CASES)), "--json", str(rerun_json))
    assert main(argv) == 0, f"st2orl {shlex.join(argv)}: {capsys.readouterr().err}"
    rerun = json.loads(rerun_json.read_text())

    changed = _missing_or_changed(recorded["config"], rerun["config"])
    assert not changed, f"{name}: its command no longer evaluates as recorded: {changed}"
    want, got = recorded["cases"][:CASES], rerun["cases"]
    assert len(want) == len(got) == CASES
    if recorded["config"].get("sensor", {}).get("perception") == "laser":
        kept = sum(w["seed"] == g["seed"] and w["event"] == g["event"] for w, g in zip(want, got))
        assert kept >= LASER_EVENTS_KEPT, f"{name}: {CASES - kept} of {CASES} cases end otherwise than committed"
        return
    differ = []
    for w, g in zip(want, got):
        same = all(w[key] == g[key] for key in ("case", "seed", "event", "time_s"))
        if "reward" in w:
            same = same and abs(w["reward"] - g["reward"]) <= REWARD_TOLERANCE
        if not same:
            differ.append(f"case {w['case']}: {w} -> { {key: g[key] for key in w} }")
    assert not differ, f"{name}: {len(differ)} of {CASES} cases no longer as committed:\n" + "\n".join(differ)


@pytest.mark.parametrize("cmd", sorted(CHECKPOINTS.glob("*.cmd")), ids=lambda p: p.stem)
def test_each_cmds_train_line_parses_to_its_checkpoints_config(cmd):
    """The last `st2orl train` line of each `.cmd` (the one that made the checkpoint) still parses under
    the generated flags, into the very config the checkpoint records (fields added since take defaults)."""
    from dataclasses import asdict

    from policy.agents.checkpoint import read_checkpoint
    from policy.cli.main import build_parser
    from policy.cli.train import train_config

    lines = [line for line in cmd.read_text().splitlines() if line.startswith("st2orl train ")]
    ck = read_checkpoint(cmd.with_suffix(".pt"))
    made = asdict(train_config(build_parser().parse_args(shlex.split(lines[-1])[1:])))
    recorded = next(ck[k] for k in ("train", "value_rl", "ppo") if k in ck)
    if "ppo" in ck:  # trained when DS-RNN's gamma was per 0.25 s step (0.99); per second it is 0.99 ** 4
        recorded = {**recorded, "gamma": recorded["gamma"] ** 4}
    for key, value in recorded.items():
        if key == "obs":
            assert {k: made["obs"][k] for k in value} == value
        elif key == "gamma":
            assert made[key] == pytest.approx(value, rel=1e-12)
        else:
            assert made[key] == value, key
