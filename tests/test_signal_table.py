"""The signal table: every long command stopped by SIGINT (a terminal's Ctrl-C, to the process group),
SIGTERM (to the command), SIGHUP (a closed terminal or a dropped ssh, to the process group) or kill -9
(of the command), with 1 and 2 workers where it has workers, at the start (its handlers installed, its
work not begun) and in the middle of its work.

SIGINT, SIGTERM and SIGHUP: exit 130 within 2 s (at the start, once the import in flight ends:
stopping inside an import would leave a module half-imported), no traceback, no process of the command
left, no temp file, no lock, the previous output untouched, and a training's resume file whole. SIGHUP
also: exactly one "interrupted" line. kill -9: no worker outlives the command, and the previous output
is untouched. A command started under `nohup` (SIGHUP ignored) keeps running through a hangup.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from policy.crowd.config import CrowdConfig
from policy.data.collect import collect

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
ROOT = Path(__file__).resolve().parents[1]
LIMIT_S = 2.0
START_LIMIT_S = 10.0  # the start-up imports (torch, PyBullet, SciPy) take 2-8 s on 2 cores, by load


def _stat(pid: int) -> list[str] | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] != "Z"


def _descendants(pid: int) -> list[int]:
    kids = {int(e): _stat(int(e)) for e in os.listdir("/proc") if e.isdigit()}
    out, frontier = [], [pid]
    while frontier:
        parent = frontier.pop()
        children = [c for c, st in kids.items() if st is not None and int(st[1]) == parent]
        out += children
        frontier += children
    return out


def _handles_sigterm(pid: int) -> bool:
    """The command's main() has begun: it catches SIGTERM (Python alone does not)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = int(next(ln.split()[1] for ln in text.splitlines() if ln.startswith("SigCgt:")), 16)
    return bool(caught & (1 << (signal.SIGTERM - 1)))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("signals") / "tiny.h5"
    collect(CrowdConfig(), 1200, path, progress=False)
    return path


def _exists(pattern: str):
    return lambda d: any(d.glob(pattern))


def _bar(d) -> bool:
    """Its progress bar over the 2D cases is on stderr: its imports are done and its work has begun."""
    return "orca simple" in (d.parent / "stderr").read_text(errors="replace")


# name: (argv after `st2orl`, the previous output it must leave untouched or None, its mid-run mark, workers)
COMMANDS = {
    "collect": (
        "collect --transitions 40000 --out {d}/out.h5 --force --workers {w}",
        "out.h5",
        _exists("out.h5.parts/part-*.npz"),
        (1, 2),
    ),
    "collect-dense": (  # 400 humans: one world's spawn takes seconds, so the stop is taken between humans
        "collect --scenario complex --humans 400 --transitions 5000 --out {d}/out.h5 --force --workers {w}",
        "out.h5",
        lambda d: "collect complex" in (d.parent / "stderr").read_text(errors="replace"),
        (1,),
    ),
    "deploy": (
        "deploy --policy orca --episodes 40 --workers {w} --video {d}/out.mp4 --width 160 --height 120",
        "out.mp4",
        _exists(".out.*.tmp.mp4"),
        (1, 2),
    ),
    "sim2sim": (
        "sim2sim --policy orca --episodes 60 --workers {w} --json {d}/out.json",
        "out.json",
        _bar,
        (1, 2),
    ),
    "evaluate": ("evaluate --policy orca --episodes 1000 --json {d}/out.json", "out.json", _bar, (1,)),
    "train-bc": (
        "train --algo bc --dataset {tiny} --out {d}/run --updates 1000000 --eval-every 20 --eval-cases 2",
        None,
        _exists("run/log.jsonl"),
        (1,),
    ),
    "train-sarl": (
        "train --algo sarl --scenario simple --out {d}/run --il-episodes 10 --episodes 1000000 --eval-every 10 "
        "--eval-cases 20 --train-batches 30",  # middle: inside a chunk's episodes, its updates or a validation
        None,
        _exists("run/log.jsonl"),
        (1,),
    ),
    "train-dsrnn": (
        "train --algo dsrnn --scenario simple --out {d}/run --env-steps 100000000 --eval-every 480",
        None,
        _exists("run/log.jsonl"),
        (1,),
    ),
}
CASES = [
    pytest.param(name, w, sig, point, id=f"{name}-w{w}-{sig.name}-{point}")
    for name, (_, _, _, workers) in COMMANDS.items()
    for w in workers
    for sig, points in (
        (signal.SIGINT, ("start", "middle") if w == 1 else ("middle",)),
        (signal.SIGTERM, ("start", "middle") if w == 1 else ("middle",)),
        (signal.SIGHUP, ("middle",)),
        (signal.SIGKILL, ("middle",)),
    )
    for point in points
]


@pytest.mark.parametrize("name, workers, sig, point", CASES)
def test_stopping_a_long_command(name, workers, sig, point, tiny, tmp_path):
    argv, previous, mark, _ = COMMANDS[name]
    d = tmp_path / "out"
    d.mkdir()
    before = None
    if previous:
        (d / previous).write_bytes(b"the previous output")
        before = (d / previous).read_bytes()
    cmd = [sys.executable, "-m", "policy", *argv.format(d=d, w=workers, tiny=tiny).split()]
    log = (tmp_path / "stderr").open("w")  # a file, not a pipe: progress bars would fill a pipe and block
    p = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=log,
        start_new_session=True,
        # a hangup's default, whatever this suite inherited (under nohup it would be ignored, on purpose)
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 120
        while not _handles_sigterm(p.pid) and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        if point == "middle":
            while not mark(d) and p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
        assert p.poll() is None, f"{name} ended before the signal: {(tmp_path / 'stderr').read_text()}"
        family = _descendants(p.pid)
        t0 = time.monotonic()
        if sig in (signal.SIGINT, signal.SIGHUP):
            os.killpg(p.pid, sig)  # a terminal's Ctrl-C, or its hangup, reaches the whole group
        else:
            p.send_signal(sig)
        code = p.wait(timeout=30)
        took = time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        log.close()
    err = (tmp_path / "stderr").read_text()
    deadline = time.monotonic() + LIMIT_S
    while any(_alive(q) for q in family) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not [q for q in family if _alive(q)], f"{name}: workers outlived it"
    if previous:
        assert (d / previous).read_bytes() == before, f"{name} touched the previous output"
    if sig == signal.SIGKILL:
        return
    assert code == 130 and "Traceback" not in err, err
    if sig == signal.SIGHUP:
        assert err.count("interrupted") == 1, err
    assert took < (START_LIMIT_S if point == "start" else LIMIT_S), f"{name} took {took:.1f} s to stop"
    temps = [q.name for q in d.rglob("*") if ".tmp" in q.name or q.name.endswith(".lock")]
    assert not temps, f"{name} left {temps}"
    resume = d / "run" / "resume.pt"
    if point == "middle" and name.startswith("train"):
        assert "continue with --resume" in err, err
        assert "state" in torch.load(resume, weights_only=True)


def test_a_hangup_under_nohup_is_ignored(tmp_path):
    """`nohup st2orl collect ...`: the hangup a closed terminal sends is ignored, as nohup promises; the
    command and its workers go on, and SIGTERM still stops it in the table's way."""
    d = tmp_path / "out"
    d.mkdir()
    argv = COMMANDS["collect"][0].format(d=d, w=2, tiny=None).split()
    argv[argv.index("--transitions") + 1] = "400000"  # still running 1.5 s after the hangup on a fast machine
    log = (tmp_path / "stderr").open("w")
    p = subprocess.Popen(
        [sys.executable, "-m", "policy", *argv],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=log,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN),  # what nohup does before exec
    )
    try:
        deadline = time.monotonic() + 120
        while not _exists("out.h5.parts/part-*.npz")(d) and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        family = _descendants(p.pid)
        os.killpg(p.pid, signal.SIGHUP)
        time.sleep(1.5)
        assert p.poll() is None, f"a hangup stopped a nohup command: {(tmp_path / 'stderr').read_text()}"
        assert family and all(_alive(q) for q in family), "a hangup stopped a nohup command's workers"
        p.send_signal(signal.SIGTERM)
        code = p.wait(timeout=30)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
        log.close()
    assert code == 130 and "Traceback" not in (tmp_path / "stderr").read_text()
    assert not [q.name for q in d.rglob("*") if ".tmp" in q.name or q.name.endswith(".lock")]
