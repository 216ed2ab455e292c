"""`st2orl sweep`: a grid of plain trainings, each evaluated, tabulated across seeds, and resumable."""

import json
import signal
import subprocess
import sys
import time

import pytest

from policy.cli.main import main
from policy.crowd.config import CrowdConfig
from policy.data.collect import collect
from policy.training.sweep import RunSpec, grid, mean_interval, parse_axes

TINY = ["--axis", "updates=40", "--axis", "eval-every=20", "--axis", "eval-cases=2", "--episodes", "3"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep_data")
    collect(CrowdConfig(scenario="simple"), 400, root / "simple.h5", progress=False)
    return root


def test_grid_names_and_commands(tmp_path):
    specs = grid(["st2orl", "sarl"], ["simple", "complex"], [0, 1], parse_axes(["tau=0.7,0.8"]))
    assert len(specs) == 2 * 2 * 2 * 2 and len({s.name for s in specs}) == 16
    s = RunSpec("st2orl", "complex", 2, (("tau", "0.7"),))
    assert s.name == "st2orl_tau0.7_complex_s2" and s.label == "st2orl_tau0.7"
    argv = s.train_argv(tmp_path, tmp_path / "data", 1)
    assert argv[:5] == ["train", "--algo", "st2orl", "--dataset", str(tmp_path / "data" / "complex.h5")]
    assert argv[-2:] == ["--tau", "0.7"]
    assert "--scenario" in RunSpec("sarl", "simple", 0).train_argv(tmp_path, tmp_path, 1)  # an online method


def test_interval_is_the_t_interval():
    mean, half = mean_interval([0.9, 0.95, 1.0])
    assert mean == pytest.approx(0.95) and half == pytest.approx(4.303 * 0.05 / 3**0.5)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--axis", "tau"], "expected FLAG=V1[,V2...]"),
        (["--axis", "seed=1,2"], "the sweep sets --seed itself"),
        (["--axis", "taux=1"], "--axis: --taux: not a flag of --algo bc"),
        (["--data", "/no/such"], "does not exist; make it with st2orl collect"),
        (["--seeds", "0", "0"], "repeat a value"),
    ],
)
def test_sweep_user_errors_are_one_line(argv, needle, tmp_path, capsys):
    assert main(["sweep", "--algo", "bc", "--scenarios", "simple", "--out", str(tmp_path / "s"), *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_an_out_that_cannot_be_created_is_one_line(data, capsys):
    """/sys takes no new folder, root or not (as a read-only file system takes none)."""
    argv = ["sweep", "--algo", "bc", "--scenarios", "simple", "--data", str(data), "--out", "/sys/kernel/st2orl-sweep"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out /sys/kernel/st2orl-sweep: cannot create it" in err[0], err


def test_a_sweep_trains_evaluates_tabulates_and_skips_what_is_done(data, tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", "--algo", "bc", "--scenarios", "simple", "--seeds", "0", "1", "--data", str(data)]
    assert main([*argv, *TINY, "--out", str(out), "--slots", "2"]) == 0
    per = json.loads((out / "sweep.json").read_text())
    rows = per["bc_updates40_evalevery20_evalcases2"]["simple"]
    assert [r["seed"] for r in rows] == [0, 1] and all(0 <= r["success"] <= 1 for r in rows)
    for seed in (0, 1):
        run = out / f"bc_updates40_evalevery20_evalcases2_simple_s{seed}"
        cmd = (run.parent / f"{run.name}.cmd").read_text()
        assert cmd.startswith("st2orl train --algo bc") and (run.parent / f"{run.name}.done").read_text() == cmd
        assert json.loads((run / "test.json").read_text())["episodes"] == 3
    table = (out / "table.md").read_text()
    assert "| bc_updates40_evalevery20_evalcases2 |" in table and "(s0), " in table
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")}
    capsys.readouterr()
    assert main([*argv, *TINY, "--out", str(out)]) == 0
    assert "0 with work left" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.pt")} == before


def test_a_stopped_sweep_continues_where_it_was(data, tmp_path):
    """SIGINT to the sweep: the training child saves its resume.pt; the same command then finishes
    the run from it, not from the start (the rows logged before the stop are kept as they were)."""
    # IQL's MLP: the cheapest update (25 ms on a loaded core), so the 400 updates after the first validation
    # leave the signal 10 s to land in, and the whole test takes a minute
    argv = ["sweep", "--algo", "iql", "--scenarios", "simple", "--seeds", "0", "--data", str(data), "--episodes", "2"]
    axes = ["--axis", "updates=600", "--axis", "eval-every=200", "--axis", "eval-cases=2"]
    out = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "policy", *argv, *axes, "--out", str(out)])
    run = out / "iql_updates600_evalevery200_evalcases2_simple_s0"
    deadline = time.monotonic() + 120
    while not (run / "log.jsonl").exists() and time.monotonic() < deadline:
        time.sleep(0.2)  # stopped after its first validation
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=120) == 130
    assert (run / "resume.pt").exists() and not (run.parent / f"{run.name}.done").exists()
    before = (run / "log.jsonl").read_text().splitlines()
    assert main([*argv, *axes, "--out", str(out)]) == 0
    assert (run.parent / f"{run.name}.done").exists() and (run / "test.json").exists()
    log = [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]
    assert [r["update"] for r in log] == [200, 400, 600]
    assert before and (run / "log.jsonl").read_text().splitlines()[: len(before)] == before  # wall_s too


@pytest.mark.parametrize(
    "file, text, says",
    [
        ("test.json", '{"success_rate": 0.9', "test.json: not a finished run's file \\(JSONDecodeError\\)"),
        ("test.json", '{"success_rate": 0.9}', "test.json: not a finished run's file \\(no 'collision_rate'\\)"),
        ("log.jsonl", '{"update": 1, "val_success": 0.5}\ngarbage', "log.jsonl: not a finished run's file"),
        ("log.jsonl", "[1, 2]", "log.jsonl: not a finished run's file \\(AttributeError\\)"),
        (
            "test.json",
            '{"success_rate": "x", "collision_rate": 0, "nav_time_s": 1, "reward_crowdnav_g0.99": 0, "efficiency": 0}',
            "test.json: not a finished run's file \\(success is not a number\\)",
        ),
        ("test.json", None, "test.json: not a finished run's file \\(IsADirectoryError\\)"),
    ],
)
def test_table_only_over_a_damaged_run_is_one_line(file, text, says, tmp_path):
    from policy.training.sweep import collect_rows
    from policy.util.errors import UserError

    spec = RunSpec("iql", "simple", 0)
    run = tmp_path / spec.name
    run.mkdir()
    good = {"success_rate": 0.9, "collision_rate": 0.1, "nav_time_s": 12.0, "reward_crowdnav_g0.99": 0.5}
    (run / "test.json").write_text(json.dumps({**good, "efficiency": 0.2}))
    (run / "log.jsonl").write_text('{"update": 1, "val_success": 0.5}\n')
    assert collect_rows([spec], tmp_path)["iql"]["simple"][0]["success"] == 0.9
    if text is None:  # a folder where the file should be
        (run / file).unlink()
        (run / file).mkdir()
    else:
        (run / file).write_text(text)
    with pytest.raises(UserError, match=says + ".*delete .* and run the sweep again"):
        collect_rows([spec], tmp_path)
