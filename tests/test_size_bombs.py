"""Size bombs: small files that declare huge sizes, and flags that ask for them. Each is refused in one
line before anything of that size is allocated: an HDF5 dataset whose arrays declare more rows than the
file stores, a checkpoint whose network kwargs ask for a huge network or whose zip records declare more
than the file holds, and `--humans` past st2orl's bound on a crowd."""

import os
import struct
import tracemalloc
import zipfile

import h5py
import numpy as np
import pytest
import torch

from policy.agents.make import SHIPPED_DIR
from policy.cli.main import main
from policy.crowd.config import CrowdConfig
from policy.data.dataset import SCHEMA_VERSION, _keys

SMALL_MIB = 20  # what the refusal itself may allocate (tracemalloc sees numpy's and h5py's buffers)


def _declaring(path, rows: int, layout: str = "chunked"):
    """An st2orl dataset of a few KiB whose every array declares `rows` rows. `layout`: chunked and
    gzip'd as `collect` writes (nothing stored), the same with its first chunk written, or contiguous
    (HDF5 allocates it at the first write: never)."""
    cfg = CrowdConfig()
    with h5py.File(path, "w") as f:
        f.attrs.update(
            schema_version=SCHEMA_VERSION, env_config=cfg.to_json(), scenario="simple", noise_std=0.0, seed=0
        )
        for key, (row, dtype) in _keys(cfg.human_num).items():
            kw = {}
            if layout != "contiguous":
                kw = dict(chunks=(1024, *row), maxshape=(None, *row), compression="gzip", shuffle=True)
            ds = f.create_dataset(key, shape=(rows, *row), dtype=dtype, **kw)
            if layout == "first chunk written":
                ds[:1024] = np.zeros((1024, *row), dtype)
    assert os.path.getsize(path) < 1 << 20
    return path


def _scaleoffset(path):
    """A whole small dataset of 300 rows whose rewards use a filter st2orl never writes."""
    from policy.data.collect import collect

    collect(CrowdConfig(), 300, path, workers=1, progress=False)
    with h5py.File(path, "r+") as f:
        data = f["rewards"][()]
        del f["rewards"]
        f.create_dataset("rewards", data=data, scaleoffset=3)
    return path


DATASETS = {
    "3e6 rows, chunked, empty": (lambda p: _declaring(p, 3_000_000), "declares 3000000 rows"),
    "1e10 rows, chunked, empty": (lambda p: _declaring(p, 10**10), "declares 10000000000 rows"),
    "3e6 rows, first chunk written": (lambda p: _declaring(p, 3_000_000, "first chunk written"), "declares"),
    "3e6 rows, contiguous, never written": (lambda p: _declaring(p, 3_000_000, "contiguous"), "declares"),
    "a filter st2orl never writes": (_scaleoffset, "HDF5 filter st2orl does not write"),
}


@pytest.mark.parametrize("case", DATASETS)
@pytest.mark.parametrize("command", ["stats", "train"])
def test_a_dataset_declaring_more_than_it_holds_is_one_line_before_allocating(case, command, tmp_path, capsys):
    make, message = DATASETS[case]
    path = make(tmp_path / "bomb.h5")
    argv = {"stats": ["stats", str(path)], "train": ["train", "--dataset", str(path), "--out", str(tmp_path / "r")]}
    tracemalloc.start()
    try:
        assert main(argv[command]) == 2
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and message in err[0], err
    assert peak < SMALL_MIB << 20, f"{peak >> 20} MiB allocated before the refusal"


def _rss_growth_mib(run) -> int:
    """How far this process's peak RSS rose above its RSS while `run()` ran (Linux: the peak is reset
    first through /proc/self/clear_refs), in MiB."""

    def status(field: str) -> int:
        line = next(ln for ln in open("/proc/self/status") if ln.startswith(field))
        return int(line.split()[1]) >> 10

    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # resets VmHWM, the peak RSS, to the RSS now
    except OSError:
        pytest.skip("cannot reset the peak RSS here")
    before = status("VmRSS:")
    run()
    return status("VmHWM:") - before


def test_a_dataset_bomb_keeps_the_rss_small(tmp_path, capsys):
    """The issue's cases: 3e6 rows were refused only after 2.8 GB of RSS, 1e10 rows gave a MemoryError
    traceback. Now both are refused in one line and the peak RSS hardly moves."""
    for rows in (3_000_000, 10**10):
        path = _declaring(tmp_path / f"rows{rows}.h5", rows)
        grew = _rss_growth_mib(lambda: main(["stats", str(path)]))  # noqa: B023 - run at once
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "declares" in err[0], err
        assert grew < 50, f"{rows} rows: the peak RSS grew {grew} MiB"


def _edited_checkpoint(tmp_path, encoder=None, **kwargs):
    ckpt = torch.load(SHIPPED_DIR / "bc_simple.pt", weights_only=True)
    ckpt["network"]["kwargs"].update(kwargs)
    ckpt["network"]["kwargs"]["encoder"].update(encoder or {})
    path = tmp_path / "edited.pt"
    torch.save(ckpt, path)
    return path


def _records_declaring_2_gib(tmp_path):
    """The shipped checkpoint, its zip directory edited so that one record declares 2 GiB."""
    path = tmp_path / "records.pt"
    data = bytearray((SHIPPED_DIR / "bc_simple.pt").read_bytes())
    at = data.index(b"PK\x01\x02")  # the first central directory entry; its uncompressed size at +24
    data[at + 24 : at + 28] = struct.pack("<I", 0x7FFFFFFF)
    path.write_bytes(bytes(data))
    assert sum(i.file_size for i in zipfile.ZipFile(path).infolist()) > 1 << 31
    return path


CHECKPOINTS = {
    "a kwarg of 1e9": (lambda t: _edited_checkpoint(t, hidden=10**9), "network hidden=1000000000 is past"),
    "4096 wide and 60 deep (1e9 numbers)": (
        lambda t: _edited_checkpoint(t, hidden=4096, n_hidden=60),
        "numbers, past st2orl's bound of 67,108,864",
    ),
    "a width the weights do not have": (
        lambda t: _edited_checkpoint(t, hidden=300),
        "damaged checkpoint (its network kwargs build",
    ),
    "an encoder of 0 heads": (
        lambda t: _edited_checkpoint(t, encoder={"heads": 0}),
        "damaged checkpoint (heads must be >= 1 and divide d = 32, got 0)",
    ),
    "zip records declaring 2 GiB": (_records_declaring_2_gib, "its records declare"),
}


@pytest.mark.parametrize("case", CHECKPOINTS)
def test_a_checkpoint_asking_for_a_huge_network_is_one_line_before_building(case, tmp_path, capsys):
    make, message = CHECKPOINTS[case]
    path = make(tmp_path)
    assert main(["evaluate", "--policy", str(path), "--episodes", "1", "--json", str(tmp_path / "m.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and message in err[0], err
    assert not (tmp_path / "m.json").exists()


def test_a_checkpoint_bomb_keeps_the_rss_small(tmp_path, capsys):
    """The issue's case: a 390 KB checkpoint whose kwargs ask for ~1e9 numbers allocated 3.8 GB before
    it was refused; now the peak RSS hardly moves."""
    path = _edited_checkpoint(tmp_path, hidden=4096, n_hidden=60)
    grew = _rss_growth_mib(lambda: main(["evaluate", "--episodes", "1", "--policy", str(path)]))
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "past st2orl's bound" in err[0], err
    assert grew < 100, f"the peak RSS grew {grew} MiB"


@pytest.mark.parametrize("command", ["evaluate", "collect", "deploy"])
def test_humans_past_the_bound_is_one_line_naming_it(command, tmp_path, capsys):
    argv = {"collect": ["collect", "--out", str(tmp_path / "c.h5")]}.get(command, [command])
    assert main([*argv, "--humans", "100000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--humans: at most 1000 (placing N humans costs" in err[0], err
    assert "got 100000" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_humans_at_the_bound_is_accepted():
    from policy.crowd.config import CrowdConfig

    assert CrowdConfig(human_num=1000).human_num == 1000


def test_a_dataset_past_this_machines_memory_is_one_line(tmp_path, monkeypatch, capsys):
    """A whole, honest dataset that this machine has no room for: one line, not an out-of-memory kill
    (the machine's free memory is what is replaced here, by 1 MiB)."""
    from policy.data import dataset
    from policy.data.collect import collect

    path = tmp_path / "whole.h5"
    collect(CrowdConfig(), 2000, path, workers=1, progress=False)
    monkeypatch.setattr(dataset, "_available_memory", lambda: 1 << 20)
    assert main(["stats", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "loading it needs" in err[0] and "this machine has 1.0 MiB free" in err[0], err
