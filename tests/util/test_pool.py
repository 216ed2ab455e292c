"""The one worker pool: results in job order, failures surfaced, no blocking on a full pipe, and
workers that die with their parent (kill -9 included)."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from policy.util.errors import UserError
from policy.util.executor import Executor
from policy.util.interrupt import CtrlC
from policy.util.pool import Pool


def _square(job):
    return job * job


def _fail_on_3(job):
    if job == 3:
        raise ValueError("job 3 is bad")
    return job


def _die(job):
    os._exit(7)


def test_results_come_back_in_job_order():
    with Pool(2, lambda: _square, "test worker", "retry") as pool, CtrlC() as ctrl_c:
        assert list(pool.in_order(range(20), ctrl_c)) == [i * i for i in range(20)]


def test_a_failing_job_shows_its_traceback():
    with Pool(2, lambda: _fail_on_3, "test worker", "retry") as pool, CtrlC() as ctrl_c:
        with pytest.raises(RuntimeError, match="job 3 is bad"):
            list(pool.in_order(range(6), ctrl_c))


def test_a_dead_worker_is_one_line():
    with Pool(1, lambda: _die, "test worker", "run it again") as pool, CtrlC() as ctrl_c:
        with pytest.raises(UserError, match=r"a test worker died \(exit code 7.*run it again"):
            list(pool.in_order([1], ctrl_c))


def test_many_queued_jobs_never_block_the_parent():
    big = [bytes(4096)] * 2000  # 8 MB of jobs: far past a pipe's 64 KB
    with Pool(2, lambda: len, "test worker", "retry") as pool, CtrlC() as ctrl_c:
        t0 = time.monotonic()
        results = pool.in_order(big, ctrl_c)
        assert time.monotonic() - t0 < 2.0
        assert next(results) == 4096


CHILD = textwrap.dedent("""
    import os, sys, time
    from policy.util.pool import Pool

    def sleep_forever():
        def run(job):
            time.sleep(600)
        return run

    pool = Pool(2, sleep_forever, "test worker", "retry")
    print(" ".join(str(p.pid) for p in pool.procs), flush=True)
    time.sleep(600)
""")


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"  # a zombie has died
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_workers_die_with_a_killed_parent():
    parent = subprocess.Popen(
        [sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True, cwd=os.path.dirname(os.path.dirname(__file__))
    )
    workers = [int(x) for x in parent.stdout.readline().split()]
    assert len(workers) == 2 and all(_alive(w) for w in workers)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 5
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers)


def test_executor_checks():
    with pytest.raises(UserError, match="unknown 'dask'"):
        Executor("dask")
    with pytest.raises(UserError, match="add --backend ray"):
        Executor("local", "auto")
