import json
import subprocess
import sys
from contextlib import contextmanager

import pytest

import policy.cli.main as cli_main
from policy.cli.main import build_parser, main


def test_evaluate_writes_metrics_json(tmp_path, capsys):
    out = tmp_path / "m.json"
    assert (
        main(
            [
                "evaluate",
                "--policy",
                "orca",
                "--scenario",
                "simple",
                "--episodes",
                "5",
                "--safety-space",
                "0.2",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    m = json.loads(out.read_text())
    for key in (
        "success_rate",
        "collision_rate",
        "timeout_rate",
        "nav_time_s",
        "reward_crowdnav_g0.9",
        "reward_crowdnav_g0.99",
        "reward_paper",
        "efficiency",
        "min_separation_m",
        "discomfort_frequency",
        "episodes",
        "scenario",
        "policy",
        "config",
    ):
        assert key in m
    assert m["episodes"] == 5 and m["efficiency"] is None and m["config"]["safety_space"] == 0.2
    assert m["success_rate"] + m["collision_rate"] + m["timeout_rate"] == pytest.approx(1.0)
    assert "orca" in capsys.readouterr().out


def test_cli_typo_is_one_line_exit_2():
    r = subprocess.run(
        [sys.executable, "-m", "policy", "evaluate", "--scenario", "simpel"], capture_output=True, text=True
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "simpel" in r.stderr
    r = subprocess.run([sys.executable, "-m", "policy", "evaluat"], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["evaluate", "--episodes", "0"], "--episodes"),
        (["evaluate", "--policy", "nope", "--episodes", "1"], "--policy"),
        (["evaluate", "--json", "/no/such/dir/m.json", "--episodes", "1"], "does not exist"),
        (["evaluate", "--safety-space", "-1", "--episodes", "1"], "--safety-space"),
        (["render", "--out", "x.txt"], ".png"),
        (["evaluate", "--policy", "st2orl", "--lookahead", "cv", "--episodes", "1"], "--lookahead: only the value"),
        (["render", "--policy", "orca", "bc", "--lookahead", "cv", "--out", "x.png"], "--lookahead: only the value"),
        (["deploy", "--policy", "orca", "--lookahead", "cv", "--episodes", "1"], "--lookahead: only the value"),
        (["train", "--algo", "bc", "--dataset", "d.h5", "--out", "r", "--threads", "0"], "--threads: 1.."),
        (["deploy", "--episodes", "1", "--video", "v.mp4", "--width", "641"], "--width: must be an even number"),
        (["deploy", "--episodes", "1", "--video", "v.mp4", "--height", "100000"], "in 16..4096"),
        (["evaluate", "--miss-prob", "0.1", "--episodes", "1"], "--miss-prob: a setting of the tracker's sensor"),
        (["evaluate", "--humans", "0", "--episodes", "1"], "--humans: must be an integer >= 1"),
        (["evaluate", "--policy", "iql", "--humans", "12", "--episodes", "1"], "reads exactly 6 humans"),
        (["evaluate", "--policy", "iql", "--humans", "12", "--nearest", "5", "--episodes", "1"], "shows it 5"),
        (["evaluate", "--nearest", "0", "--episodes", "1"], "--nearest: at least 1 human"),
        (["deploy", "--policy", "dsrnn", "--nearest", "4", "--episodes", "1"], "--nearest: dsrnn remembers"),
        (["evaluate", "--policy", "sarl", "--nearest", "4", "--episodes", "1"], "--nearest: --lookahead query_env"),
        (["deploy", "--max-range", "3.5", "--episodes", "1"], "--max-range: a setting of the tracker's sensor"),
        (["collect", "--max-range", "3.5", "--out", "c.h5"], "--max-range: a setting of the tracker's sensor"),
        (["train", "--dataset", "d.h5", "--out", "r", "--also-true"], "--also-true: mixes the true stacks"),
        (["evaluate", "--perception", "tracker", "--miss-prob", "2", "--episodes", "1"], "--miss-prob: must be in"),
        (["evaluate", "--laser-range", "3", "--episodes", "1"], "--laser-range: a setting of the laser"),
        (["render", "--perception", "tracker", "--laser-body", "disc"], "--laser-body: a setting of the laser"),
        (["evaluate", "--perception", "laser", "--laser-beams", "4", "--episodes", "1"], "--laser-beams: must be"),
        (["evaluate", "--perception", "laser", "--laser-range", "0.1", "--episodes", "1"], "--laser-range: must be"),
        (["evaluate", "--perception", "laser", "--max-range", "3", "--episodes", "1"], "--max-range: a setting of"),
        (["sim2sim", "--policy", "st2orl", "--ladder", "--perception", "laser"], "--ladder has a rung for each"),
        (["sim2sim", "--policy", "st2orl", "--ladder", "--laser-range", "2"], "--ladder fixes its sensor rungs"),
        (
            ["evaluate", "--policy", "sarl", "--perception", "tracker", "--lookahead", "query_env", "--episodes", "1"],
            "--lookahead query_env reads the true crowd",
        ),
    ],
)
def test_user_errors_are_one_line(argv, needle, capsys):
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse's own (a flag's type)
        rc = e.code
    assert rc == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--algo", "dsrnn", "--out", "r", "--episodes", "5"], "--episodes: a setting of cadrl, lstm_rl, sarl, not of"),
        (["--algo", "sarl", "--out", "r", "--env-steps", "5"], "--env-steps: a setting of dsrnn, not of --algo sarl"),
        (["--algo", "st2orl", "--dataset", "d.h5", "--out", "r", "--env-steps", "5"], "--env-steps: a setting of"),
        (["--algo", "dsrnn", "--out", "r", "--dataset", "d.h5"], "--dataset: a setting of st2orl, iql, bc, not of"),
        (["--algo", "cadrl", "--out", "r", "--perceived"], "--perceived: a setting of st2orl, iql, bc, not of"),
        (["--algo", "bc", "--dataset", "d.h5", "--out", "r", "--beta", "3"], "--beta: a setting of st2orl, iql, not"),
        (["--algo", "bc", "--out", "r"], "the following arguments are required: --dataset"),
        (["--dataset", "d.h5", "--out", "r", "--nope"], "--nope: not a flag of --algo st2orl"),
    ],
)
def test_a_flag_of_another_trainer_family_is_unknown_to_train(argv, needle, capsys):
    """`st2orl train` parses only --algo's family's flags, generated from its configs: the rest are unknown."""
    with pytest.raises(SystemExit) as stop:
        main(["train", *argv])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and needle in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--dataset", "d.h5", "--out", "r", "--tau", "2"], "--tau: must be in (0, 1), got 2.0"),
        (["--dataset", "d.h5", "--out", "r", "--updates", "0"], "--updates: must be >= 1, got 0"),
        (["--algo", "sarl", "--out", "r", "--gamma", "1.5"], "--gamma: must be in (0, 1), got 1.5"),
        (["--algo", "dsrnn", "--out", "r", "--env-steps", "0"], "--env-steps: must be >= 1, got 0"),
        (["--dataset", "d.h5", "--out", "r", "--eval-cases", "5000"], "--eval-cases: must be in 1..1000"),
    ],
)
def test_a_configs_check_names_the_flag(argv, needle, capsys):
    """Configs validate with their field names (`tau: ...`); the CLI says each as the flag generated from it."""
    assert main(["train", *argv]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err


def test_evaluate_with_the_lds_sensor(tmp_path):
    """The 2D world seen through the tracker: the JSON records the sensor; a value method looks ahead at cv."""
    out = tmp_path / "m.json"
    argv = ["evaluate", "--policy", "sarl", "--perception", "tracker", "--max-range", "3.5", "--miss-prob", "0.1"]
    assert main([*argv, "--episodes", "3", "--json", str(out)]) == 0
    config = json.loads(out.read_text())["config"]
    assert config["lookahead"] == "cv"
    assert config["sensor"]["perception"] == "tracker"
    assert config["sensor"]["detector"] == {"sigma": 0.05, "miss_prob": 0.1, "max_range": 3.5}


@pytest.mark.parametrize("name", ["st2orl", "dsrnn", "cadrl"])
def test_set_based_policies_read_other_crowd_sizes(name, tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["evaluate", "--policy", name, "--humans", "13", "--episodes", "2", "--json", str(out)]) == 0
    config = json.loads(out.read_text())["config"]
    assert (config["human_num"], config["trained_humans"]) == (13, 6)
    err = capsys.readouterr().err
    assert "was trained among 6 humans; this run has 13" in err
    assert ("--nearest 6 shows it the 6 nearest" in err) == (name != "dsrnn")  # DS-RNN cannot take it


def test_render_png_and_video(tmp_path):
    from policy.util.video import read_frame_count

    png, mp4 = tmp_path / "t.png", tmp_path / "e.mp4"
    assert main(["render", "--case", "1", "--out", str(png), "--video", str(mp4), "--time-limit", "3"]) == 0
    assert png.stat().st_size > 10_000
    assert read_frame_count(mp4) == 13  # start + 12 steps of the 3 s limit (or fewer on an early end)


def test_a_bug_keeps_its_traceback(monkeypatch):
    """Only UserError is a user mistake: a policy returning the wrong shape is a bug, not exit 2."""
    import numpy as np

    from policy.agents.orca import OrcaPolicy

    monkeypatch.setattr(OrcaPolicy, "act", lambda self, state, obs=None: np.zeros(3))
    with pytest.raises(RuntimeError, match="returned shape"):
        main(["evaluate", "--episodes", "2"])


def test_a_lock_names_its_file_and_a_reused_pid_is_stale(tmp_path):
    import json
    import os
    import time

    from policy.util.errors import UserError
    from policy.util.io import output_lock

    out, lock = tmp_path / "x.h5", tmp_path / "x.h5.lock"
    holder = subprocess.Popen(["sleep", "30"])
    try:
        time.sleep(0.05)
        lock.write_text(str(holder.pid))  # written after its process started: a live holder
        with pytest.raises(UserError, match=f"pid {holder.pid}.*its lock is {lock}; if no such run exists"):
            with output_lock(out):
                pass
        old = time.time() - 3600
        os.utime(lock, (old, old))  # written an hour before that process started: its pid was reused
        with output_lock(out):
            assert json.loads(lock.read_text())["pid"] == os.getpid()  # the record of the run that took it
    finally:
        holder.kill()
        holder.wait()


def test_taking_over_a_killed_runs_lock_removes_its_temp_files(tmp_path):
    from policy.util.io import output_lock, run_folder

    dead = subprocess.Popen(["true"])
    dead.wait()
    out = tmp_path / "x.h5"
    (tmp_path / "x.h5.lock").write_text(str(dead.pid))
    left, other = tmp_path / ".x.h5.ab12.tmp", tmp_path / ".y.h5.cd34.tmp"
    left.write_text("half"), other.write_text("another output's")
    with output_lock(out):
        assert not left.exists() and other.exists()
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.lock").write_text(str(dead.pid))
    (run / ".resume.pt.ef56.tmp").write_text("half")
    with run_folder(run, resume=False, force=True):
        assert not list(run.glob(".*.tmp"))


def test_a_signal_while_the_handlers_are_put_in_place_is_an_interrupt(monkeypatch, capsys):
    """SIGINT landing between installing the SIGINT and the SIGTERM handler (seen under load in the
    signal table) ends in exit 130 and one line, not a traceback."""

    @contextmanager
    def signalled_on_entry():
        raise KeyboardInterrupt
        yield

    monkeypatch.setattr(cli_main, "signals_as_ctrl_c", signalled_on_entry)
    assert main(["stats", "missing.h5"]) == 130
    assert capsys.readouterr().err == "st2orl: interrupted\n"


def test_the_sensor_flags_are_their_configs_and_their_inverse():
    """The sensor flags are generated from DetectorConfig and LaserConfig (a flag not given leaves the
    config's default), and `sensor_flags` gives back the flags of a run."""
    from policy.cli.args import sensor_config, sensor_flags
    from policy.perception.centres import DetectorConfig
    from policy.perception.laser import LaserConfig

    args = build_parser().parse_args(["evaluate", "--perception", "laser"])
    assert sensor_config(args).laser == LaserConfig() and sensor_config(args).detector == DetectorConfig()
    for perception, flags in (
        ("laser", []),
        ("laser", ["--laser-range", "none", "--no-laser-noise"]),
        ("laser", ["--laser-beams", "720", "--laser-body", "disc"]),
        ("tracker", ["--miss-prob", "0.1", "--max-range", "3.5"]),
    ):
        args = build_parser().parse_args(["evaluate", "--perception", perception, *flags])
        assert sensor_flags(sensor_config(args).to_dict()) == ["--perception", perception, *flags]
    args = build_parser().parse_args(["evaluate", "--perception", "laser", "--laser-range", "none"])
    assert sensor_config(args).laser.range_max is None
