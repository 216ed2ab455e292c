"""The process's limits are one line, exit 1: a standard output that fails (a pipe's reader gone, a full
disk) ends the printing, not the command, so its files are written; too little memory names `ulimit -v`."""

import json
import os
import resource
import subprocess
import sys

import pytest

ARGV = [sys.executable, "-m", "policy", "evaluate", "--episodes", "2"]


def _run(json_path, stdout):
    return subprocess.run(
        [*ARGV, "--json", str(json_path)], stdout=stdout, stderr=subprocess.PIPE, text=True, timeout=120
    )


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_stdout_still_writes_the_json(tmp_path):
    with open("/dev/full", "w") as full:
        done = _run(tmp_path / "m.json", full)
    assert done.returncode == 1
    assert done.stderr.splitlines()[-1] == (
        "st2orl: error: standard output failed (No space left on device); the command ran on and wrote its files"
    )
    assert "Traceback" not in done.stderr and json.loads((tmp_path / "m.json").read_text())["episodes"] == 2


def test_a_closed_pipe_still_writes_the_json(tmp_path):
    read, write = os.pipe()
    os.close(read)  # the reader left before the first line (`| true`)
    with os.fdopen(write, "w") as pipe:
        done = _run(tmp_path / "m.json", pipe)
    assert done.returncode == 1 and "standard output failed (Broken pipe)" in done.stderr
    assert "Traceback" not in done.stderr and (tmp_path / "m.json").is_file()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_stderr_still_writes_the_json(tmp_path):
    """Standard error gone (the progress bar's first write fails): the command runs on, exit 1 says it."""
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [*ARGV, "--json", str(tmp_path / "m.json")], stdout=subprocess.PIPE, stderr=full, timeout=120
        )
    assert done.returncode == 1 and json.loads((tmp_path / "m.json").read_text())["episodes"] == 2


@pytest.mark.parametrize("mib", [600, 700])  # the dynamic linker cannot map an extension (scipy's, torch's)
def test_a_memory_limit_is_one_line(tmp_path, mib):
    def limit():  # room for Python and numpy, not for torch and a policy
        resource.setrlimit(resource.RLIMIT_AS, (mib * 2**20, mib * 2**20))

    done = subprocess.run([*ARGV, "--policy", "st2orl"], preexec_fn=limit, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.splitlines()[-1].startswith(
        "st2orl evaluate: error: out of memory (the machine's, or `ulimit -v`)"
    )
