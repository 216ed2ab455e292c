"""The worker pool on Ray (`--backend ray`): the same interface and results as `policy.util.pool.Pool`.

`n` Ray actors, one CPU each, each building `make()` once and running its jobs on it. Jobs are the same
seeded cases as the local pool's, and results are taken by key (in job order by the callers), so a
file written from them is the same whatever the backend or the number of workers. An actor that dies
is restarted once and its job run again: jobs only compute, the caller writes every output (the deploy
video excepted, which the commands keep on the local pool). Ctrl-C or SIGTERM (`CtrlC`) cancels the
jobs within a second and kills the actors.

`address` None starts a Ray on this machine for the run (and stops it after); otherwise it joins a
running cluster (`ray start --head` there, then `--ray-address HOST:6379`, or "auto").
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections import deque
from collections.abc import Callable

import ray
from ray.exceptions import RayActorError, RayTaskError

from policy.util.errors import UserError
from policy.util.interrupt import SIGNALS, CtrlC
from policy.util.pool import AHEAD, STALL_S, JobPool, die_with


def init_ray(**kwargs) -> None:
    """`ray.init`, leaving this command's signal handlers in place: Ray puts its own on SIGINT and
    SIGTERM (a C++ stack dump, then an exit 1 without the command's clean-up or its one line)."""
    handlers = {s: signal.getsignal(s) for s in SIGNALS}
    ray.init(include_dashboard=False, log_to_driver=False, logging_level="ERROR", **kwargs)
    for s, handler in handlers.items():
        if handler is not None:  # None: set outside Python, nothing to put back
            signal.signal(s, handler)


def shutdown() -> None:
    """Disconnect from Ray; the Ray this command started stops with its processes."""
    if ray.is_initialized():
        ray.shutdown()


@ray.remote(num_cpus=1, max_restarts=1, max_task_retries=1)
class _Worker:
    def __init__(self, make: Callable[[], Callable]):
        self.run = make()

    def do(self, job):
        return self.run(job)


class RayPool(JobPool):
    def __init__(
        self,
        n: int,
        make: Callable[[], Callable],
        what: str,
        advice: str,
        address: str | None = None,
        ahead: int = AHEAD,
    ):
        self.what, self.advice, self.n, self.ahead = what, advice, n, ahead
        self.started = not ray.is_initialized()
        if self.started:
            # Ray starts its workers at nice 15; here they are the job itself, so they run as the
            # local pool's workers do (a cluster keeps its own setting).
            os.environ.setdefault("RAY_worker_niceness", "0")
            try:
                init_ray(
                    address=address,
                    num_cpus=n if address is None else None,
                    configure_logging=False,
                )
            except (ConnectionError, ValueError, RuntimeError) as e:
                raise UserError(f"--ray-address {address}: cannot reach a Ray cluster ({str(e)[:100]})") from None
        self.actors = [_Worker.remote(make) for _ in range(n)]
        self.running: dict = {}  # ObjectRef -> (key, actor index)
        self.load = [0] * n  # jobs held by each actor
        self.pending: deque = deque()  # (key, job) not yet handed to an actor
        self.done: dict = {}

    def submit(self, key, job) -> None:
        self.pending.append((key, job))
        self._dispatch()

    def _dispatch(self) -> None:
        """Each actor holds at most `ahead` jobs (one running, the others queued so that it never waits
        on this process), the rest wait here and go to whichever actor frees first, as the local pool's
        shared queue does. Handing all 500 ladder cases out at once, round-robin, would leave an actor idle
        at the end while another works through its long episodes; a caller whose jobs are short and
        that bounds its own window (collect) asks for a deeper `ahead`, so that the actors keep going
        while it writes."""
        while self.pending:
            i = min(range(self.n), key=self.load.__getitem__)
            if self.load[i] >= self.ahead:
                return
            key, job = self.pending.popleft()
            self.running[self.actors[i].do.remote(job)] = (key, i)
            self.load[i] += 1

    def get(self, key, ctrl_c: CtrlC):
        """The result of job `key`, once it is done; results of other jobs are kept for later."""
        last = time.monotonic()
        while key not in self.done:
            ctrl_c.check()
            ready, _ = ray.wait(list(self.running), num_returns=1, timeout=0.2)  # the first to finish
            if not ready:
                if time.monotonic() - last > STALL_S:
                    raise UserError(f"no {self.what} finished a job in {STALL_S:.0f} s; {self.advice}") from None
                continue
            for ref in ready:
                key_i, i = self.running.pop(ref)
                self.load[i] -= 1
                try:
                    self.done[key_i] = ray.get(ref)
                except RayActorError:
                    raise UserError(f"a {self.what} died twice (out of memory?); {self.advice}") from None
                except RayTaskError as e:
                    if isinstance(e.cause, UserError):  # a user's mistake met in a worker: one line
                        raise UserError(str(e.cause)) from None
                    raise RuntimeError(f"a {self.what} failed:\n{e}") from None
            self._dispatch()
            last = time.monotonic()
        return self.done.pop(key)

    def close(self) -> None:
        for ref in self.running:  # the queued jobs first, so that none is retried on the way out
            ray.cancel(ref)
        for actor in self.actors:
            ray.kill(actor, no_restart=True)
        self.running, self.actors, self.pending = {}, [], deque()
        if self.started:
            shutdown()


@ray.remote
class _Command:
    """A command on a Ray worker, its output appended to `log` (a shared folder on a cluster). It dies
    with its actor (killed, or its driver gone), and is polled and interrupted by the driver: a task
    blocked in `wait` cannot be, for `ray.cancel` raises between bytecodes, never inside a wait."""

    def __init__(self, argv: list[str], log: str, env: dict):
        parent = os.getpid()

        def child():
            die_with(parent)
            signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)  # Ray's worker blocks SIGINT; a child inherits it

        with open(log, "a") as out:
            self.proc = subprocess.Popen(
                argv, stdout=out, stderr=subprocess.STDOUT, env={**os.environ, **env}, preexec_fn=child
            )

    def poll(self) -> int | None:
        return self.proc.poll()

    def interrupt(self) -> None:
        if self.proc.poll() is None:  # SIGINT: a training saves and stops as under Ctrl-C
            self.proc.send_signal(signal.SIGINT)


class RemoteCommand:
    """`subprocess.Popen`'s poll / returncode / send_signal / wait for a command run on a Ray actor
    with `cpus` CPUs and `gpus` GPUs (the sweep's runs on Ray)."""

    def __init__(self, argv: list[str], log, env: dict, cpus: int, address: str | None = None, gpus: int = 0):
        if not ray.is_initialized():
            os.environ.setdefault("RAY_worker_niceness", "0")
            init_ray(address=address)
        self.actor = _Command.options(num_cpus=cpus, num_gpus=gpus).remote(argv, str(log), env)
        self.asked = self.actor.poll.remote()  # answered once the actor is placed and its command started
        self.started, self.returncode = False, None

    def poll(self) -> int | None:
        if self.returncode is None and ray.wait([self.asked], timeout=0)[0]:
            self.started = True
            try:
                self.returncode = ray.get(self.asked)
            except RayActorError:  # its node or its process died
                self.returncode = -signal.SIGKILL
            if self.returncode is None:
                self.asked = self.actor.poll.remote()
            else:
                ray.kill(self.actor)  # its CPUs back to the cluster
        return self.returncode

    def send_signal(self, _sig) -> None:
        if self.poll() is not None:
            return
        if self.started:
            self.actor.interrupt.remote()
        else:  # still waiting for its CPUs or GPU: nothing ran, nothing to save
            ray.kill(self.actor)
            self.returncode = 130

    def wait(self) -> int:
        while self.poll() is None:
            time.sleep(0.1)
        return self.returncode
