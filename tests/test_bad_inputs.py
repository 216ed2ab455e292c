"""Every flag of every subcommand, given bad values of its kind: exit 2, one line on stderr, no
traceback, and no file created. The cases are generated from the parser itself, so a new flag
is covered the day it is added."""

import argparse
from pathlib import Path

import pytest

from policy.cli.deploy import harness_parser
from policy.cli.flags import count, metres
from policy.cli.main import build_parser, main
from policy.cli.train import family_parser
from policy.crowd.config import CrowdConfig
from policy.data.collect import collect

# Enough for each command to run if the flag under test were accepted (all fast).
BASE = {
    "evaluate": ["--episodes", "1"],
    "render": ["--out", "{tmp}/r.png"],
    "collect": ["--out", "{tmp}/c.h5", "--transitions", "100", "--workers", "1"],
    "train": ["--dataset", "{ds}", "--out", "{tmp}/run", "--updates", "1"],
    "train --algo cadrl": ["--out", "{tmp}/run", "--il-episodes", "1", "--episodes", "0"],
    "train --algo dsrnn": ["--out", "{tmp}/run", "--env-steps", "480"],  # one rollout
    "stats": ["{ds}"],
    "export-minari": ["{ds}", "--root", "{tmp}/minari"],
    "deploy": ["--episodes", "1"],
    "sim2sim": ["--episodes", "1"],
    "export": ["--policy", "iql", "--out", "{tmp}/p.onnx", "--unicycle"],
    "plot": ["{log}", "--out", "{tmp}/c.png"],
    "replay": ["{bag}", "--policy", "orca"],
    "sweep": "--scenarios simple --seeds 0 --axis updates=1 --episodes 1 --data {dsdir} --out {tmp}/s".split(),
}
OUTPUTS = {
    "out": {
        "render": ".png",
        "collect": ".h5",
        "train": "",
        "train --algo cadrl": "",
        "train --algo dsrnn": "",
        "export": ".onnx",
        "sweep": "",
        "plot": ".png",
        "replay": "",
    },
    "json": ".json",
    "video": ".mp4",
    "bag": "",  # deploy --bag: a rosbag2 folder
}
INPUT_FILES = {"file", "dataset", "urdf", "policy"}
NOT_GENERATED = {"root", "help"}  # --root is a folder Minari creates; help exits 0


def _bad_values(action: argparse.Action, command: str) -> list[str]:
    dest = action.dest
    if dest in NOT_GENERATED or action.nargs == 0:
        return []
    if dest in OUTPUTS:
        suffix = OUTPUTS[dest] if isinstance(OUTPUTS[dest], str) else OUTPUTS[dest][command]
        return [f"/no/such/folder/x{suffix}"] + (["{tmp}/x.txt"] if suffix else [])
    if dest in INPUT_FILES:
        return ["{tmp}/missing.pt" if dest == "policy" else "{tmp}/missing.h5", "{tmp}", "{junk}"]
    if action.choices:
        return ["bogus"]
    if action.type is count or getattr(action.type, "__name__", None) == "count":  # int, or int | None
        return ["abc", "2.5", "-1"]
    if action.type is int:
        return ["abc", "-1"]
    if action.type in (float, metres) or getattr(action.type, "__name__", None) == "float":  # or float | None
        return ["abc", "nan", "-1"]
    if dest == "id":
        return ["noslash", "bad id/x-v0", "../../x-v0"]
    if dest == "ray_address":  # without --backend ray (and a Ray that cannot be reached is not waited for here)
        return ["nohost:1"]
    if dest == "axis":
        return ["noequals", "nosuchflag=1", "updates=abc"]
    if dest in ("odom", "goal", "people", "cmd_vel", "topic", "robot"):  # replay's ROS topic names
        return ["noslash"]
    if dest == "data":  # sweep's folder of SCENARIO.h5
        return ["{tmp}/missing"]
    raise AssertionError(f"st2orl {command} --{dest}: no bad values known for this kind of flag; add them here")


def _cases():
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    parsers = {c: p for c, p in sub.choices.items() if p.delegate is None}
    parsers |= {c: harness_parser(c) for c in ("deploy", "sim2sim")}  # built when they run
    parsers |= {"train": family_parser("st2orl")}  # train's flags are its families'
    parsers |= {f"train --algo {a}": family_parser(a) for a in ("cadrl", "dsrnn")}
    for command, parser in parsers.items():
        for action in parser._actions:
            if command.startswith("train --algo") and action.dest == "algo":
                continue
            for value in _bad_values(action, command):
                flag = action.option_strings[0] if action.option_strings else None
                yield pytest.param(command, flag, value, id=f"{command} {flag or action.dest}={value}")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("ds") / "simple.h5"  # named as sweep's --data folder wants it
    collect(CrowdConfig(), 300, path, workers=1, progress=False)
    return path


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """A deploy's bag (one short case) for replay's flags."""
    path = tmp_path_factory.mktemp("bag") / "case0"
    assert main(["deploy", "--scenario", "simple", "--time-limit", "1", "--episodes", "1", "--bag", str(path)]) == 0
    return path


def _argv(command, flag, value, fill):
    base = [a.format(**fill) for a in BASE[command]]
    value = value.format(**fill)
    if flag is None:  # a positional: replace the base's
        return [command, value, *base[1:]]
    if flag in base:  # the base gives it: override in place
        i = base.index(flag)
        base = base[:i] + base[i + 2 :]
    return [*command.split(), *base, flag, value]


def _files(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*"))


@pytest.mark.parametrize("command, flag, value", list(_cases()))
def test_bad_value_is_one_line_and_leaves_nothing(command, flag, value, dataset, bag, tmp_path, monkeypatch, capsys):
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"\x00not a real file\xff" * 10)
    monkeypatch.chdir(tmp_path)
    before = _files(tmp_path)
    fill = {"tmp": str(tmp_path), "ds": str(dataset), "dsdir": str(dataset.parent), "junk": str(junk)}
    fill |= {
        "bag": str(bag),
        "log": str(Path(__file__).resolve().parents[1] / "policy/checkpoints/bc_simple.log.jsonl"),
    }
    argv = _argv(command, flag, value, fill)
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse's own errors
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2, f"{argv} was accepted (rc {rc})"
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert _files(tmp_path) == before, f"{argv} left files behind"


def _edited(src, dst, edit):
    import shutil

    import h5py

    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        edit(f)
    return dst


def _resize_all(f, n):
    for key in list(f.keys()) + [f"infos/{k}" for k in f["infos"].keys()]:
        if key != "infos":
            f[key].resize(n, axis=0)


HAND_EDITS = {
    "env_config is a list": (lambda f: f.attrs.__setitem__("env_config", "[1, 2]"), "not an object"),
    "env_config has a bad field": (lambda f: f.attrs.__setitem__("env_config", '{"dt": -1}'), "valid world config"),
    "env_config of another scenario": (
        lambda f: f.attrs.__setitem__("scenario", "complex"),
        "but the scenario attribute says 'complex'",
    ),
    "zero rows": (lambda f: _resize_all(f, 0), "no transitions"),
    "event code 7": (lambda f: f["infos/event"].__setitem__(-1, 7), "unknown code"),
    "reversed episode ids": (
        lambda f: f["infos/episode_id"].__setitem__(slice(None), f["infos/episode_id"][()][::-1]),
        "decreases",
    ),
    "steps out of order": (lambda f: f["infos/step"].__setitem__(3, 9), "infos/step"),
    "terminal flag off an end": (lambda f: f["terminals"].__setitem__(2, True), "disagree"),
}


@pytest.mark.parametrize("name", sorted(HAND_EDITS))
@pytest.mark.parametrize("command", ["stats", "train", "export-minari"])
def test_hand_edited_datasets_are_refused(name, command, dataset, tmp_path, capsys):
    edit, needle = HAND_EDITS[name]
    path = _edited(dataset, tmp_path / "e.h5", edit)
    argv = {
        "stats": ["stats", str(path)],
        "export-minari": ["export-minari", str(path), "--root", str(tmp_path / "m")],
        "train": ["train", "--dataset", str(path), "--out", str(tmp_path / "run"), "--updates", "1"],
    }[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.h5"]
