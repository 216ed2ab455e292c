"""`st2orl plot`: the picked checkpoint is the trainers' own, sweeps become mean and band, and every bad
input is one line naming the file."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from policy.cli.main import main
from policy.runner.curves import load_curves, mean_band, read_log

CHECKPOINTS = Path(__file__).resolve().parents[2] / "policy/checkpoints"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _write_log(path: Path, successes, x="update", step=100, **extra) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [{x: step * (i + 1), "actor_loss": 1 / (i + 1), "val_success": s, **extra} for i, s in enumerate(successes)]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def test_pick_is_the_first_strictly_best_row_as_run_validate_keeps_it(tmp_path):
    log = read_log(_write_log(tmp_path / "log.jsonl", [0.5, 0.8, 0.8, 0.7, 0.8]))
    assert log.pick() == 1  # the tie at rows 2 and 4 does not replace the first 0.8


RECORD = re.compile(r"# trained \((?:update (\d+)|RL episode (\d+)|(\d+) env steps), validation success ([\d.]+)")


@pytest.mark.parametrize("name", ["st2orl_complex", "iql_simple", "bc_complex", "cadrl_simple", "dsrnn_complex"])
def test_pick_matches_the_shipped_checkpoints_record(name):
    """Each shipped .cmd says which validation row its policy.pt came from (the trainers' own keep)."""
    log = read_log(CHECKPOINTS / f"{name}.log.jsonl")
    update, episode, steps, success = RECORD.search((CHECKPOINTS / f"{name}.cmd").read_text()).groups()
    picked = log.validation()[log.pick()]
    assert picked["val_success"] == float(success)
    key, value = next((k, v) for k, v in zip(("update", "episode", "transitions"), (update, episode, steps)) if v)
    assert picked[key] == int(value)


def test_plot_one_log_writes_a_png_and_prints_the_pick(tmp_path, capsys):
    out = tmp_path / "curves.png"
    assert main(["plot", str(CHECKPOINTS / "st2orl_complex.log.jsonl"), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == PNG_MAGIC
    text = capsys.readouterr().out
    assert "st2orl_complex: picked update 25,000 (val_success 0.960" in text and f"figure -> {out}" in text
    assert main(["plot", str(CHECKPOINTS / "st2orl_complex.log.jsonl"), "--out", str(out)]) == 0
    assert "(replaced the previous file)" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curves.png"]  # no temp file left


def test_online_logs_count_env_steps_and_split_a_loss_by_phase():
    (cadrl,) = load_curves([str(CHECKPOINTS / "cadrl_simple.log.jsonl")])
    run = cadrl.runs[0]
    assert run.x_axis() == "transitions"
    losses = run.losses("transitions")
    assert set(losses) == {"loss (il_fit)", "loss (rl)"} and len(losses["loss (il_fit)"][0]) == 1
    (dsrnn,) = load_curves([str(CHECKPOINTS / "dsrnn_simple.log.jsonl")])
    assert dsrnn.runs[0].x_axis() == "transitions"
    assert set(dsrnn.runs[0].losses("transitions")) == {"policy_loss", "value_loss"}


def test_sweep_folder_groups_seeds_into_mean_and_band(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    _write_log(sweep / "bc_simple_s0" / "log.jsonl", [0.2, 0.6, 0.9])
    _write_log(sweep / "bc_simple_s1" / "log.jsonl", [0.4, 0.8, 0.7])
    _write_log(sweep / "iql_simple_s0" / "log.jsonl", [0.1, 0.3, 0.5])
    (sweep / "bc_simple_s0.cmd").write_text("not a run")  # a sweep's side files are not runs
    curves = load_curves([str(sweep)])
    assert [(c.label, len(c.runs)) for c in curves] == [("bc_simple", 2), ("iql_simple_s0", 1)]
    x, mean, low, high = mean_band([r.success("update") for r in curves[0].runs])
    assert x.tolist() == [100, 200, 300]
    np.testing.assert_allclose(mean, [0.3, 0.7, 0.8])
    np.testing.assert_allclose(low, [0.2, 0.6, 0.7])
    np.testing.assert_allclose(high, [0.4, 0.8, 0.9])
    out = tmp_path / "s.png"
    assert main(["plot", str(sweep), "--band", "se", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert capsys.readouterr().out.count("picked update") == 3  # each run's own pick


def test_mean_band_interpolates_runs_on_different_grids():
    a = (np.array([0.0, 2.0, 4.0]), np.array([0.0, 2.0, 4.0]))
    b = (np.array([0.0, 1.0, 3.0]), np.array([1.0, 1.0, 1.0]))  # ends at 3: the common range is [0, 3]
    x, mean, low, high = mean_band([a, b])
    assert x.tolist() == [0.0, 1.0, 2.0, 3.0]
    np.testing.assert_allclose(mean, [0.5, 1.0, 1.5, 2.0])
    _, mean_se, lo_se, hi_se = mean_band([a, b], "se")
    np.testing.assert_allclose(hi_se - mean_se, [0.5, 0.0, 0.5, 1.0])  # two runs: SE = |a - b| / 2
    np.testing.assert_allclose(mean_se - lo_se, hi_se - mean_se)


def _one_line_error(capsys, argv, *needles):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err
    return err


def test_bad_inputs_are_one_line_naming_the_file(tmp_path, capsys):
    good = str(CHECKPOINTS / "bc_simple.log.jsonl")
    out = str(tmp_path / "c.png")
    missing = tmp_path / "nope.jsonl"
    _one_line_error(capsys, ["plot", str(missing), "--out", out], str(missing), "no such file")
    junk = tmp_path / "junk.jsonl"
    junk.write_bytes(b"\x00\xff\xfe not a log" * 20)
    _one_line_error(capsys, ["plot", str(junk), "--out", out], str(junk), "not a text file")
    garbage = tmp_path / "garbage.jsonl"
    garbage.write_text('{"update": 1, "val_success": 0.5}\n{"update": 2, \n')
    _one_line_error(capsys, ["plot", str(garbage), "--out", out], str(garbage), "line 2 is not JSON")
    no_val = tmp_path / "noval.jsonl"
    no_val.write_text('{"update": 1, "actor_loss": 0.5}\n')
    _one_line_error(capsys, ["plot", str(no_val), "--out", out], str(no_val), "no validation row")
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line_error(capsys, ["plot", str(empty), "--out", out], str(empty), "not a run or sweep folder")
    _one_line_error(capsys, ["plot", good, "--out", "/no/such/folder/c.png"], "/no/such/folder", "does not exist")
    _one_line_error(capsys, ["plot", good, "--out", str(tmp_path / "c.txt")], ".png")
    # /sys takes no new file, root or not: refused before (not writable) or at the write (could not be written)
    err = _one_line_error(capsys, ["plot", good, "--out", "/sys/c.png"], "/sys/c.png")
    assert "writ" in err
    cadrl = str(CHECKPOINTS / "cadrl_simple.log.jsonl")
    _one_line_error(capsys, ["plot", good, cadrl, "--out", out], "different units")
    _one_line_error(capsys, ["plot", good, "--x", "transitions", "--out", out], "--x transitions", "bc_simple")
    assert main(["plot", good, cadrl, "--x", "wall_s", "--out", out]) == 0  # a unit both hold
    capsys.readouterr()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["c.png", "junk.jsonl", "garbage.jsonl", "noval.jsonl", "empty"]
    )
