"""Every generated block of the README and docs/ is what its command prints from the committed JSONs."""

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("report", ROOT / "scripts" / "report" / "report.py")  # scripts/ is no package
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
    edited = readme.replace("| ST2-ORL | 98.4% |", "| ST2-ORL | 99.9% |", 1)
    assert edited != readme
    fixed, changed = report.render(edited)
    assert changed == ["tables"] and fixed == readme
