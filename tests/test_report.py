"""Every generated block of the README and docs/ is what its command prints from the committed JSONs."""

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "report", ROOT / "scripts" / "report" / "report.py"
)  # scripts/ is no package
report = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(report)


def test_no_committed_block_drifts_from_its_json():
    run = subprocess.run(
        [sys.executable, "scripts/report/report.py", "--check"], cwd=ROOT, capture_output=True, text=True
    )
    assert run.returncode == 0, "run `python scripts/report/report.py`; drifted:\n" + run.stdout + run.stderr


def test_a_hand_edited_number_is_caught_and_rewritten():
    readme = (ROOT / "README.md").read_text()
    assert "<!-- tables: python scripts/report/results_table.py -->" in readme
    edited = readme.replace("| ST2-ORL | 98.8% |", "| ST2-ORL | 99.9% |", 1)
    assert edited != readme
    fixed, changed = report.render(edited)
    assert changed == ["tables"] and fixed == readme


def test_finished_runs_merge_into_the_seeds_table_and_replace_only_their_seed(tmp_path):
    seeds = tmp_path / "seeds.json"
    row = {"seed": 0, "success": 0.5, "collision": 0.5, "time": 9.0, "reward": 0.1, "efficiency": 0.02}
    seeds.write_text('{"bc": {"complex": [' + str(row).replace("'", '"') + "]}}")
    runs = []
    for seed, success in ((0, 0.9), (1, 0.8)):
        run = tmp_path / f"bc_complex_s{seed}"
        run.mkdir()
        metrics = {"scenario": "complex", "success_rate": success, "collision_rate": 1 - success, "nav_time_s": 15.0}
        metrics |= {"reward_crowdnav_g0.99": 0.7, "efficiency": 0.14}
        (run / "test.json").write_text(str(metrics).replace("'", '"'))
        (run / "log.jsonl").write_text('{"update": 2500, "val_success": 0.7}\n{"update": 5000, "val_success": 0.8}\n')
        runs.append(str(run))
    script = [sys.executable, "scripts/report/seeds_table.py", "--json", str(seeds)]
    out = subprocess.run([*script, "--merge", "bc", *runs], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert "| BC | 85.0% ± 63.5 |" in out  # seed 0's old row replaced, seed 1 added: mean of 0.9 and 0.8
    import json

    rows = json.loads(seeds.read_text())["bc"]["complex"]
    assert [(r["seed"], r["success"], r["selected_at"]) for r in rows] == [
        (0, 0.9, {"update": 5000}),
        (1, 0.8, {"update": 5000}),
    ]
    bad = subprocess.run([*script, "--merge", "nope", *runs], cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode == 1 and "not a recipe" in bad.stderr
