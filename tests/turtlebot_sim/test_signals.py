"""Stopping a deploy: SIGINT and SIGTERM act within 2 s with 1 or 2 workers, leave no process and no
temp file behind, and never publish a half video."""

import os
import signal
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(__file__)))


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(entry))
            except (OSError, ValueError, IndexError):
                pass
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_deploy_stops_within_2_s_and_leaves_nothing(sig, workers, tmp_path):
    video = tmp_path / "v.mp4"
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "policy",
            "deploy",
            "--policy",
            "orca",
            "--episodes",
            "40",
            "--workers",
            str(workers),
            "--video",
            str(video),
            "--width",
            "160",
            "--height",
            "120",
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not any(tmp_path.glob(".v.*.tmp.mp4")) and time.monotonic() < deadline:  # recording case 0
        time.sleep(0.02)
    workers_seen = _children(p.pid)
    p.send_signal(sig)
    t0 = time.monotonic()
    code = p.wait(timeout=30)
    assert time.monotonic() - t0 < 2.0
    assert code == 130, p.stderr.read()
    time.sleep(0.2)
    assert not [w for w in workers_seen if _alive(w)]
    assert sorted(x.name for x in tmp_path.iterdir()) == []  # no temp file, and no half video published
