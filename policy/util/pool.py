"""The one worker pool: forked processes that run jobs and hand results back by key.

Collection (`policy.data.collect`) and the PyBullet runs (`turtlebot_sim.workers`) both use it.
Unlike multiprocessing.Pool:
- a dead or stuck worker is detected instead of waited on forever;
- workers die with their parent, `kill -9` included (Linux's PR_SET_PDEATHSIG), so no orphan ever
  writes a user's output after the command has stopped;
- jobs go out through a queue whose feeder thread writes the pipe, so the parent never blocks on a
  full pipe, however many jobs are queued, and Ctrl-C, SIGTERM or SIGHUP, taken by `CtrlC`, act within a second;
- closing kills the workers at once.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import queue
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator

from policy.util.errors import UserError
from policy.util.interrupt import CtrlC

STALL_S = 600.0  # no job finished in this long: a worker is stuck
_PR_SET_PDEATHSIG = 1


def die_with(parent: int) -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux); elsewhere a no-op."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6").prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except OSError:
            pass
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def _work(parent: int, make: Callable[[], Callable], tasks, results) -> None:
    die_with(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it stops us
    signal.signal(signal.SIGHUP, signal.SIG_IGN)  # so is a hangup, which reaches the whole group too
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's CtrlC, inherited by the fork
    run = make()
    while True:
        key, job = tasks.get()
        try:
            results.put((key, True, run(job)))
        except UserError as e:  # a user's mistake met in a worker (a full disk, say): the parent's one line
            results.put((key, False, UserError(str(e))))
        except Exception:  # a bug: hand the traceback to the parent, which shows it
            results.put((key, False, traceback.format_exc()))


AHEAD = 2  # the jobs a remote worker holds at once: one running, one queued so that it never waits


class JobPool:
    """What every pool shares: submit / get / close (each pool's own), in_order, and `with`."""

    def submit(self, key, job) -> None:
        raise NotImplementedError

    def get(self, key, ctrl_c: CtrlC):
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def in_order(self, jobs: Iterable, ctrl_c: CtrlC) -> Iterator:
        """Every job's result, in job order. All jobs are submitted at once (neither pool blocks on a
        submit), and the workers start while the caller goes on."""
        keys = []
        for key, job in enumerate(jobs):
            self.submit(key, job)
            keys.append(key)
        return (self.get(key, ctrl_c) for key in keys)


class Pool(JobPool):
    """`n` forked workers, each running `make()(job)` for the jobs it is given.

    `make` runs in the worker after the fork (it builds what the worker keeps between jobs);
    `what` names the workers in messages and `advice` says what the user can do when one dies.
    """

    def __init__(self, n: int, make: Callable[[], Callable], what: str, advice: str):
        ctx = mp.get_context("fork")
        self.what, self.advice, self.n = what, advice, n
        self.tasks, self.results, self.done = ctx.Queue(), ctx.Queue(), {}
        self.procs = [
            ctx.Process(target=_work, args=(os.getpid(), make, self.tasks, self.results), daemon=True) for _ in range(n)
        ]
        for p in self.procs:
            p.start()

    def submit(self, key, job) -> None:
        self.tasks.put((key, job))  # the task queue's feeder thread writes it: this never blocks

    def get(self, key, ctrl_c: CtrlC):
        """The result of job `key`, once it is done; results of other jobs are kept for later."""
        last = time.monotonic()
        while key not in self.done:
            ctrl_c.check()
            try:
                k, ok, value = self.results.get(timeout=0.2)  # how soon a signal is seen
            except queue.Empty:
                dead = [p for p in self.procs if not p.is_alive()]
                if dead:
                    raise UserError(
                        f"a {self.what} died (exit code {dead[0].exitcode}; out of memory?); {self.advice}"
                    ) from None
                if time.monotonic() - last > STALL_S:
                    raise UserError(f"no {self.what} finished a job in {STALL_S:.0f} s; {self.advice}") from None
                continue
            if not ok:
                if isinstance(value, UserError):
                    raise value
                raise RuntimeError(f"a {self.what} failed:\n{value}")
            self.done[k], last = value, time.monotonic()
        return self.done.pop(key)

    def close(self) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.join(timeout=2)
        for q in (self.tasks, self.results):  # exit without flushing what no worker will read
            q.cancel_join_thread()
