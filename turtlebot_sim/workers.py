"""Deploy cases in worker processes, one PyBullet client per world in each, results in job order.

A case's outcome depends only on (policy, scenario, DeployConfig, phase, case): `BulletWorld.reset`
rebuilds the simulation and reseeds everything, and the policy acts on one case at a time (batch
1, one torch thread). So splitting cases across processes gives the same episodes, bit for bit, as
one process; tests/turtlebot_sim/test_workers.py checks it.

Workers are forked, so they inherit the policy the parent already built (no re-loading). Fork them
before the parent runs torch: a forked child of a process whose thread pools have started can hang.
"""
from __future__ import annotations

import multiprocessing as mp
import queue
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from typing import Callable, Iterable

from tqdm import tqdm

from policy.crowd.config import CrowdConfig
from policy.errors import UserError
from policy.interrupt import CtrlC
from policy.video import VideoRecorder
from turtlebot_sim.world import BulletWorld, DeployConfig

STALL_S = 600.0  # no case finished in this long: a worker is stuck


@dataclass(frozen=True)
class Job:
    """One case in one deployment; `video` is an MP4 path to record it to (None: no frames)."""

    deploy: DeployConfig
    phase: str
    case: int
    video: str | None = None
    h264: bool = False


class CaseRunner:
    """Runs jobs in this process: the policy, and one BulletWorld per DeployConfig it has met."""

    def __init__(self, policy, cfg: CrowdConfig):
        self.policy, self.cfg, self.worlds = policy, cfg, {}

    def run(self, job: Job):
        """(Episode, DeployStats, video frame count or None)."""
        from turtlebot_sim.episode import run_episode

        world = self.worlds.get(job.deploy)
        if world is None:
            world = self.worlds[job.deploy] = BulletWorld(self.cfg, job.deploy)
        if job.video is None:
            return (*run_episode(world, self.policy, job.case, job.phase), None)
        d = job.deploy
        with VideoRecorder(job.video, fps=d.frames_per_step / self.cfg.dt, size=(d.camera.width, d.camera.height),
                           h264=job.h264) as rec:
            ep, stats = run_episode(world, self.policy, job.case, job.phase, recorder=rec)
        return ep, stats, rec.frames

    def close(self) -> None:
        for world in self.worlds.values():
            world.close()
        self.worlds = {}


def _work(policy, cfg, tasks, results):
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: it kills us
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's CtrlC, inherited by the fork
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)  # batch-1 forwards; and what one worker computes
    runner = CaseRunner(policy, cfg)
    while True:
        key, job = tasks.get()
        try:
            results.put((key, True, runner.run(job)))
        except Exception:  # a bug: hand the traceback to the parent, which shows it
            results.put((key, False, traceback.format_exc()))


class CasePool:
    """Forked processes running `CaseRunner.run`; results come back by key in any order.

    As `policy.data.collect.Workers`: a dead or stuck worker is detected instead of waited on,
    and closing kills the processes at once, so Ctrl-C stops a run within a second.
    """

    def __init__(self, n: int, policy, cfg: CrowdConfig):
        ctx = mp.get_context("fork")
        self.tasks, self.results = ctx.SimpleQueue(), ctx.Queue()
        self.procs = [ctx.Process(target=_work, args=(policy, cfg, self.tasks, self.results), daemon=True)
                      for _ in range(n)]
        for p in self.procs:
            p.start()

    def __enter__(self) -> "CasePool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def submit(self, key, job: Job) -> None:
        self.tasks.put((key, job))

    def next_result(self, ctrl_c: CtrlC):
        """(key, result) of the next job to finish."""
        last = time.monotonic()
        while True:
            ctrl_c.check()
            try:
                key, ok, value = self.results.get(timeout=0.5)
            except queue.Empty:
                dead = [p for p in self.procs if not p.is_alive()]
                if dead:
                    raise UserError(f"a deploy worker died (exit code {dead[0].exitcode}; out of memory?); "
                                    "run the command again, with fewer --workers") from None
                if time.monotonic() - last > STALL_S:
                    raise UserError(f"no deploy worker finished a case in {STALL_S:.0f} s; "
                                    "run the command again") from None
                continue
            if not ok:
                raise RuntimeError(f"a deploy worker failed:\n{value}")
            return key, value

    def close(self) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.join(timeout=2)
        self.results.cancel_join_thread()


def run_jobs(jobs: Iterable[Job], policy, cfg: CrowdConfig, workers: int = 1, desc: str = "deploy",
             progress: bool = True, meanwhile: Callable[[], object] | None = None):
    """Every job's (Episode, DeployStats, frames), in job order, on `workers` processes.

    `meanwhile` is this process's own work while the workers run (the 2D rows); with workers it
    starts after they are forked, so the parent's torch runs only after the fork. Returns
    (results, what `meanwhile` returned).
    """
    jobs = list(jobs)
    out = [None] * len(jobs)
    bar = None
    pool = CasePool(min(workers, len(jobs)), policy, cfg) if workers > 1 and len(jobs) > 1 else None
    try:
        with CtrlC() as ctrl_c:
            if pool is not None:
                for i, job in enumerate(jobs):
                    pool.submit(i, job)
            side = meanwhile() if meanwhile is not None else None
            bar = tqdm(total=len(jobs), desc=desc, unit="ep", disable=not progress, leave=False)
            if pool is None:
                runner = CaseRunner(policy, cfg)
                try:
                    for i, job in enumerate(jobs):
                        ctrl_c.check()
                        out[i] = runner.run(job)
                        bar.update()
                        bar.set_postfix_str(out[i][0].event)
                finally:
                    runner.close()
            else:
                for _ in jobs:
                    i, value = pool.next_result(ctrl_c)
                    out[i] = value
                    bar.update()
                    bar.set_postfix_str(value[0].event)
    finally:
        if bar is not None:
            bar.close()
        if pool is not None:
            pool.close()
    return out, side
