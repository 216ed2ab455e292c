"""--backend ray: the same files and episodes as the local pool, failures named, Ctrl-C within a second."""

import json
import os
import signal
import sys
import threading
import time

import h5py
import numpy as np
import pytest

from policy.cli.main import main
from policy.crowd.config import CrowdConfig
from policy.data.collect import collect
from policy.util.executor import Executor
from policy.util.interrupt import CtrlC

ray = pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'st2orl[ray]'")


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    """One Ray for the module (its start-up takes seconds); the pools join it and leave it running."""
    os.environ.setdefault("RAY_worker_niceness", "0")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield
    ray.shutdown()


def _arrays(path) -> dict:
    with h5py.File(path) as f:
        out = {}
        f.visititems(lambda k, v: out.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset) else None)
        return out


def test_collect_on_ray_writes_the_local_pools_file(tmp_path):
    cfg = CrowdConfig(scenario="complex")
    collect(cfg, 1200, tmp_path / "local.h5", workers=2, progress=False)
    collect(cfg, 1200, tmp_path / "ray.h5", workers=2, progress=False, executor=Executor("ray"))
    a, b = _arrays(tmp_path / "local.h5"), _arrays(tmp_path / "ray.h5")
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("policy", ["st2orl", "orca"])  # orca: RVO2's simulator travels as its arguments
def test_deploy_on_ray_runs_the_same_episodes(tmp_path, policy):
    argv = ["deploy", "--policy", policy, "--episodes", "3", "--workers", "2", "--time-limit", "12"]
    assert main([*argv, "--json", str(tmp_path / "l.json")]) == 0
    assert main([*argv, "--backend", "ray", "--json", str(tmp_path / "r.json")]) == 0
    local, remote = (json.loads((tmp_path / f).read_text()) for f in ("l.json", "r.json"))
    assert local["cases"] == remote["cases"]


def _boom(job):
    raise ZeroDivisionError(f"job {job}")


def _slow(job):
    time.sleep(job)
    return job


def _pid_after(job):
    time.sleep(job)
    return os.getpid()


def test_a_free_actor_takes_the_next_job_while_another_runs_a_long_one():
    """Jobs wait in the driver, not in an actor's queue: while one actor sleeps 3 s, the other runs all
    the short jobs but the one queued behind the long job (round-robin would have left it half)."""
    ex = Executor("ray")
    with CtrlC() as ctrl_c:
        pool = ex.pool(2, lambda: _pid_after, "test worker", "advice")
        try:
            pids = list(pool.in_order([3.0] + [0.01] * 12, ctrl_c))
        finally:
            pool.close()
    assert pids.count(pids[0]) <= 2  # the long job and at most the one its actor held next


def test_a_run_that_asks_for_a_gpu_waits_for_one(tmp_path):
    """The sweep's `--axis device=cuda` runs declare a GPU: on this CPU-only Ray one stays unscheduled
    (and can be cancelled), while the same command without it runs."""
    argv = [sys.executable, "-c", "print('ran')"]
    ex = Executor("ray")
    cpu = ex.remote_command(argv, tmp_path / "cpu.out", {}, 1)
    gpu = ex.remote_command(argv, tmp_path / "gpu.out", {}, 1, gpus=1)
    assert cpu.wait() == 0 and "ran" in (tmp_path / "cpu.out").read_text()
    time.sleep(1.0)
    assert gpu.poll() is None
    gpu.send_signal(signal.SIGINT)
    assert gpu.wait() == 130 and not (tmp_path / "gpu.out").exists()


def test_a_failing_job_shows_its_error_and_ctrl_c_stops_within_a_second():
    ex = Executor("ray")
    with CtrlC() as ctrl_c:
        pool = ex.pool(1, lambda: _boom, "test worker", "advice")
        try:
            pool.submit(0, 7)
            with pytest.raises(RuntimeError, match="a test worker failed:(.|\n)*ZeroDivisionError: job 7"):
                pool.get(0, ctrl_c)
        finally:
            pool.close()
        pool = ex.pool(2, lambda: _slow, "test worker", "advice")
        try:
            results = pool.in_order([0.1, 60.0], ctrl_c)
            assert next(results) == 0.1
            threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT)).start()
            t0 = time.monotonic()
            with pytest.raises(KeyboardInterrupt):
                next(results)
            assert time.monotonic() - t0 < 2.0
        finally:
            pool.close()


def test_a_sweep_on_ray_trains_the_runs_a_local_sweep_does(tmp_path):
    collect(CrowdConfig(), 400, tmp_path / "simple.h5", progress=False)
    argv = ["sweep", "--algo", "bc", "--scenarios", "simple", "--seeds", "0", "--data", str(tmp_path)]
    argv += ["--axis", "updates=30", "--axis", "eval-every=30", "--axis", "eval-cases=2", "--episodes", "2"]
    assert main([*argv, "--out", str(tmp_path / "local")]) == 0
    assert main([*argv, "--out", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    run = "bc_updates30_evalevery30_evalcases2_simple_s0"
    local, remote = (json.loads((tmp_path / w / run / "test.json").read_text()) for w in ("local", "ray"))
    assert local["cases"] == remote["cases"]
    logs = [
        [{k: v for k, v in json.loads(x).items() if k != "wall_s"} for x in (tmp_path / w / run / "log.jsonl").open()]
        for w in ("local", "ray")
    ]
    assert logs[0] == logs[1] and len(logs[0]) == 1  # the same losses: the same training


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_a_ray_deploy_in_the_commands_way(sig, tmp_path):
    """Ray's own SIGINT / SIGTERM handlers (a C++ stack dump, exit 1) are put back to the command's:
    exit 130, one "interrupted" line, within 2 s, and no Ray process of the command left."""
    import subprocess

    argv = [sys.executable, "-m", "policy", "deploy", "--policy", "orca", "--episodes", "20", "--workers", "2"]
    err = tmp_path / "err"
    with err.open("w") as log:
        p = subprocess.Popen([*argv, "--backend", "ray"], stdout=subprocess.DEVNULL, stderr=log, start_new_session=True)
        try:
            deadline = time.monotonic() + 120
            while "1/20" not in err.read_text() and p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
            t0 = time.monotonic()
            os.killpg(p.pid, sig) if sig == signal.SIGINT else p.send_signal(sig)
            code = p.wait(timeout=30)
            took = time.monotonic() - t0
        finally:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
    text = err.read_text()
    assert code == 130 and text.count("interrupted") == 1 and "SIGTERM received" not in text, text[-500:]
    assert took < 3.0, f"took {took:.1f} s"  # the table's 2 s, plus Ray's own shutdown (its raylet, its GCS)
    time.sleep(1.0)
    left = subprocess.run(["pgrep", "-s", str(p.pid)], capture_output=True, text=True).stdout.split()
    assert not left, f"Ray processes outlived the command: {left}"


def test_a_signal_reaches_a_ray_sweeps_trainings(tmp_path):
    """Ray's worker blocks SIGINT, and its children inherited the mask: the sweep's trainings never saw
    the signal and trained on. Now each saves its resume file and stops; the sweep exits 130 in 2 s."""
    import subprocess

    import torch

    collect(CrowdConfig(), 400, tmp_path / "simple.h5", progress=False)
    argv = [sys.executable, "-m", "policy", "sweep", "--algo", "bc", "--scenarios", "simple", "--seeds", "0", "1"]
    argv += ["--axis", "updates=1000000", "--axis", "eval-every=20", "--axis", "eval-cases=2"]
    argv += ["--data", str(tmp_path), "--out", str(tmp_path / "out"), "--backend", "ray"]
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=(tmp_path / "err").open("w"), start_new_session=True)
    runs = [tmp_path / "out" / f"bc_updates1000000_evalevery20_evalcases2_simple_s{s}" for s in (0, 1)]
    try:
        deadline = time.monotonic() + 120
        while not all((r / "log.jsonl").exists() for r in runs) and time.monotonic() < deadline:
            time.sleep(0.1)
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        code = p.wait(timeout=30)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    # about 2 s idle, plus Ray's shutdown; the bound leaves room for a loaded machine (it failed at 3 s
    # beside the suite's other worker and a benchmark), and a sweep that ignores the signal never exits
    assert code == 130 and took < 10.0, ((tmp_path / "err").read_text()[-300:], took)
    time.sleep(1.0)
    left = subprocess.run(["pgrep", "-s", str(p.pid)], capture_output=True, text=True).stdout.split()
    assert not left, f"Ray processes outlived the sweep: {left}"  # its agents did, for a minute
    for r in runs:
        assert "state" in torch.load(r / "resume.pt", weights_only=True) and not (r / "run.lock").exists()
        out = (r.parent / f"{r.name}.out").read_text()  # stopped between updates or inside a validation
        assert "interrupted; saved " in out and "continue with --resume" in out, out[-300:]
