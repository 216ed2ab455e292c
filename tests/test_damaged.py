"""Loading trusts nothing: a checkpoint of any kind with a non-finite weight or normalisation is
refused at load with one line naming the file, and a non-finite action stops a rollout with one
line naming the policy and the case, before any metrics file is written."""

import numpy as np
import pytest
import torch

from policy.agents.base import Policy
from policy.agents.make import SHIPPED_DIR
from policy.cli.main import main
from policy.crowd.config import CrowdConfig
from policy.runner.rollout import evaluate
from policy.util.errors import UserError

# every kind of acting network; the value networks and DS-RNN read raw rows (no normalisation)
CASES = [(n, "weight") for n in ("st2orl", "iql", "bc", "cadrl", "lstm_rl", "sarl", "dsrnn")] + [
    (n, "norm") for n in ("st2orl", "iql", "bc")
]


def _damage(name: str, tmp_path, where: str):
    ckpt = torch.load(SHIPPED_DIR / f"{name}_simple.pt", weights_only=True)
    if where == "weight":
        key = sorted(ckpt["network"]["state_dict"])[-1]
        ckpt["network"]["state_dict"][key].view(-1)[0] = float("nan")
    else:
        ckpt["norm"]["scale"][6] = float("inf")
    path = tmp_path / f"{name}_{where}.pt"
    torch.save(ckpt, path)
    return path


@pytest.mark.parametrize("name, where", CASES)
def test_non_finite_checkpoint_is_one_line(name, where, tmp_path, capsys):
    path = _damage(name, tmp_path, where)
    out = tmp_path / "m.json"
    assert main(["evaluate", "--policy", str(path), "--episodes", "2", "--json", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "NaN or infinite" in err[0], err
    assert not out.exists()


class _Broken(Policy):
    name, uses_obs = "broken", False

    def act(self, state, obs):
        a = np.zeros((len(state.robot), 2))
        a[-1] = np.nan
        return a


def test_non_finite_action_names_the_policy_and_case():
    with pytest.raises(UserError, match=r"policy broken: non-finite action \[nan, nan\] in case 2 \(seed 1002\)"):
        evaluate(_Broken(), CrowdConfig(), 3, progress=False)


@pytest.fixture(params=["256k"])
def small_disk(tmp_path, request):
    """A small filesystem (a tmpfs; needs root, as CI and the dev machines run)."""
    import subprocess

    mnt = tmp_path / "disk"
    mnt.mkdir()
    if subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={request.param}", "tmpfs", str(mnt)], capture_output=True
    ).returncode:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_a_full_disk_while_saving_weights_is_one_line_and_keeps_the_old_file(small_disk):
    from policy.util.io import torch_save

    old = small_disk / "policy.pt"
    torch_save({"w": torch.zeros(10)}, old)
    before = old.read_bytes()
    with pytest.raises(UserError, match=r"policy.pt: could not be written .*the previous file is untouched"):
        torch_save({"w": torch.zeros(200_000)}, old)  # 800 KB: past the disk
    assert old.read_bytes() == before
    assert sorted(p.name for p in small_disk.iterdir()) == ["policy.pt"]  # no temp file left


def test_a_vanished_output_folder_is_one_line(tmp_path):
    from policy.util.io import write_json

    folder = tmp_path / "gone"
    folder.mkdir()
    folder.rmdir()
    with pytest.raises(UserError, match="could not be written"):
        write_json(folder / "m.json", {"a": 1})


@pytest.mark.parametrize("small_disk", ["20m"], indirect=True)
def test_a_full_disk_while_collecting_is_one_line_not_a_crash(small_disk, capsys):
    out = small_disk / "x.h5"
    assert main(["collect", "--transitions", "20000", "--out", str(out), "--workers", "1"]) == 2
    err = [x for x in capsys.readouterr().err.strip().splitlines() if not x.startswith("collect simple")]  # tqdm
    assert len(err) == 1 and "No space left on device" in err[0], err
    assert sorted(p.name for p in small_disk.iterdir()) == ["x.h5.parts"]  # no temp file, no lock; parts kept


@pytest.mark.parametrize("small_disk", ["64k"], indirect=True)
def test_a_full_disk_met_in_a_deploy_worker_is_the_parents_one_line(small_disk, capsys):
    """The worker that records the video finds the disk full: its UserError crosses the pool as one
    (it came back as a RuntimeError around the worker's traceback)."""
    (small_disk / "fill").write_bytes(b"\0" * 60_000)
    argv = ["deploy", "--episodes", "2", "--workers", "2", "--video", str(small_disk / "v.mp4"), "--width", "160"]
    assert main([*argv, "--height", "120", "--time-limit", "6"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith(f"st2orl deploy: error: {small_disk / 'v.mp4'}: ")


class _Payload:
    """What a hostile checkpoint carries: unpickling it would run code (here: create a file)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_a_pickle_payload_never_runs_and_is_one_plain_line(tmp_path, capsys):
    marker = tmp_path / "ran"
    ckpt = torch.load(SHIPPED_DIR / "st2orl_simple.pt", weights_only=True)
    torch.save({**ckpt, "extra": _Payload(marker)}, tmp_path / "p.pt")
    assert main(["evaluate", "--policy", str(tmp_path / "p.pt"), "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert not marker.exists() and "\x1b" not in err and len(err.splitlines()) == 1
    assert err.endswith("it holds Python objects beyond tensors and plain data (io.open), which are never unpickled")
