"""Algorithm 1: ORCA (safety space 0.2) + N(0, 0.1) exploration noise, collected to HDF5.

With a `sensor` the file also holds what that sensor would have shown along the same episodes
(`perceived/...`): the behaviour still acts on the truth, as the paper's does, so the true part of
the file is the same as without one, and the perceived stacks are the sensor's replay of it
(`policy.perception.sensor.perceive`).

Deterministic and resumable:
- episode e draws everything from `default_rng([seed, e])`, so the content does not depend on the
  number of workers or on scheduling; episodes are assembled in order;
- completed episodes go to `OUT.parts/part-XXXXXXX.npz` files, each written atomically, so a
  `kill -9` at any moment loses at most the episodes in flight; `--resume` continues after the last
  complete part;
- transitions stream into a temp HDF5 file beside OUT as parts complete (a resume rebuilds it
  from the parts), which is renamed onto OUT when the capacity is reached.
"""

from __future__ import annotations

import json
import os
import shutil
from collections import deque
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from policy import __version__
from policy.agents.orca import NoisyPolicy, OrcaPolicy
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.state import CrowdState, joint_state
from policy.crowd.world import CrowdWorld
from policy.data.dataset import EVENT_CODES, SCHEMA_VERSION, DatasetWriter
from policy.perception.sensor import SensorConfig, perceive
from policy.runner.rollout import run_episodes
from policy.util.errors import UserError
from policy.util.executor import LOCAL, Executor
from policy.util.interrupt import CtrlC
from policy.util.io import atomic_write, check_output, output_lock
from policy.util.progress import progress_bar

NOISE_STD, SAFETY_SPACE = 0.1, 0.2  # the paper's Algorithm 1 and "Creating Datasets"
EPISODES_PER_PART = 200
BATCH = 8  # episodes in lock-step per task
IN_FLIGHT_PER_WORKER = 8  # tasks handed out ahead per worker


def episode_seeds(seed: int, episode: int) -> tuple[int, np.random.Generator]:
    """The world seed (always in the train range) and the noise generator of episode `episode`."""
    rng = np.random.default_rng([seed, episode])
    return case_seed("train", int(rng.integers(0, 2**31 - 1))), rng


_worker_cache: dict = {}


def collect_episodes(
    cfg: CrowdConfig,
    seed: int,
    episodes: list[int],
    noise_std: float = NOISE_STD,
    safety_space: float = SAFETY_SPACE,
    sensor: SensorConfig | None = None,
) -> list[dict]:
    """Episodes `episodes` in lock-step, each as arrays: T+1 joint-state frames and T transitions.

    Every episode draws from its own `episode_seeds`, so its content does not depend on which
    episodes share its batch or its worker.
    """
    key = (cfg, safety_space)  # the sensor replays the recorded episodes: the worlds are the truth's
    if key not in _worker_cache:  # worlds and one ORCA robot per process, reused across batches
        _worker_cache.clear()
        _worker_cache[key] = [], OrcaPolicy(cfg, safety_space)
    worlds, orca = _worker_cache[key]
    worlds += [CrowdWorld(cfg) for _ in range(len(episodes) - len(worlds))]
    world_seeds, rngs = zip(*(episode_seeds(seed, e) for e in episodes))
    eps = run_episodes(worlds[: len(episodes)], NoisyPolicy(orca, noise_std, rngs), world_seeds, episodes, record=True)
    return [_arrays(ep, cfg, sensor) for ep in eps]


def _arrays(ep, cfg: CrowdConfig, sensor: SensorConfig | None) -> dict:
    robot, humans = np.asarray(ep.robot_states), np.asarray(ep.human_states)
    events = np.zeros(ep.steps, np.int8)
    events[-1] = EVENT_CODES[ep.event]
    perceived = {}
    if sensor is not None:
        rows, seen = perceive(sensor, ep.seed, robot, humans, cfg.radius, cfg.dt)
        perceived["perceived_frames"] = joint_state(CrowdState(robot, rows, seen)).astype(np.float32)
    return {
        **perceived,
        "frames": joint_state(CrowdState(robot, humans)).astype(np.float32),
        "actions": np.asarray(ep.actions, np.float32),
        "rewards": np.asarray(ep.rewards, np.float32),
        "events": events,
        "robot_state": robot[:-1].astype(np.float32),
        "d_min": np.asarray(ep.d_min, np.float32),
    }


# --- parts on disk -------------------------------------------------------------------------
def parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def _write_part(folder: Path, first: int, episodes: list[dict]):
    arrays = {k: np.concatenate([e[k] for e in episodes]) for k in episodes[0]}
    arrays["lengths"] = np.array([len(e["rewards"]) for e in episodes], np.int64)

    def write(tmp: Path):
        with open(tmp, "wb") as f:  # a file object: np.savez would append ".npz" to a path
            np.savez(f, **arrays)

    atomic_write(folder / f"part-{first:07d}.npz", write)


def _read_parts(folder: Path) -> list[tuple[int, Path]]:
    """(first episode, path) of the complete parts, in episode order."""
    return sorted((int(p.stem.split("-")[1]), p) for p in folder.glob("part-*.npz"))


def _load_part(path: Path) -> list[dict]:
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    lengths = data.pop("lengths")
    out, t, f = [], 0, 0
    for n in lengths:
        ep = {k: (v[f : f + n + 1] if k.endswith("frames") else v[t : t + n]) for k, v in data.items()}
        out.append(ep)
        t, f = t + n, f + n + 1
    return out


# --- assembly ------------------------------------------------------------------------------
def _stack_indices(n_steps: int, offset: int):
    """Frame rows of [s(t-2), s(t-1), s(t)] and of the next stack, with eq. 14's padding at t = 0, 1."""
    t = np.arange(n_steps)
    obs = np.stack([np.maximum(t - 2, 0), np.maximum(t - 1, 0), t], axis=1)
    nxt = np.stack([np.maximum(t - 1, 0), t, t + 1], axis=1)
    return obs + offset, nxt + offset


def assemble(episodes: list[dict], first: int, capacity: int) -> dict:
    """Episodes first, first+1, ... in the flat schema, cut after `capacity` transitions."""
    lengths = np.array([len(e["rewards"]) for e in episodes])
    frames = np.concatenate([e["frames"] for e in episodes])
    obs_idx, next_idx, ids, steps = [], [], [], []
    f = 0
    for i, n in enumerate(lengths):
        o, nx = _stack_indices(n, f)
        obs_idx.append(o)
        next_idx.append(nx)
        ids.append(np.full(n, first + i, np.int32))
        steps.append(np.arange(n, dtype=np.int32))
        f += n + 1
    cat = lambda k: np.concatenate([e[k] for e in episodes])[:capacity]  # noqa: E731
    events = cat("events")
    obs_idx, next_idx = np.concatenate(obs_idx)[:capacity], np.concatenate(next_idx)[:capacity]
    perceived = {}
    if "perceived_frames" in episodes[0]:
        rows = np.concatenate([e["perceived_frames"] for e in episodes])
        perceived = {"perceived/observations": rows[obs_idx], "perceived/next_observations": rows[next_idx]}
    return {
        **perceived,
        "observations": frames[obs_idx],
        "next_observations": frames[next_idx],
        "actions": cat("actions"),
        "rewards": cat("rewards"),
        "terminals": np.isin(events, [EVENT_CODES["success"], EVENT_CODES["collision"]]),
        "timeouts": events == EVENT_CODES["timeout"],
        "infos/episode_id": np.concatenate(ids)[:capacity],
        "infos/step": np.concatenate(steps)[:capacity],
        "infos/event": events,
        "infos/robot_state": cat("robot_state"),
        "infos/d_min": cat("d_min"),
    }


@dataclass(frozen=True)
class CollectJob:
    """One collection's settings, handed whole from `collect` down to the loop that fills the file."""

    cfg: CrowdConfig
    transitions: int
    seed: int
    noise_std: float
    safety_space: float
    sensor: SensorConfig | None
    workers: int
    progress: bool
    episodes_per_part: int
    batch: int
    executor: Executor

    def manifest(self) -> dict:
        """What the file's content depends on: a resume must match it."""
        return {
            "schema_version": SCHEMA_VERSION,
            "env_config": self.cfg.to_json(),
            "scenario": self.cfg.scenario,
            "transitions": self.transitions,
            "seed": self.seed,
            "noise_std": self.noise_std,
            "safety_space": self.safety_space,
            **({} if self.sensor is None else {"sensor": json.dumps(self.sensor.to_dict())}),
        }


def collect(
    cfg: CrowdConfig,
    transitions: int,
    out,
    workers: int = 1,
    seed: int = 0,
    resume: bool = False,
    force: bool = False,
    noise_std: float = NOISE_STD,
    safety_space: float = SAFETY_SPACE,
    progress: bool = True,
    episodes_per_part: int = EPISODES_PER_PART,
    batch: int = BATCH,
    executor: Executor = LOCAL,
    sensor: SensorConfig | None = None,
) -> dict:
    """Collect `transitions` transitions to `out`; returns the file's attributes. A `sensor` other
    than the truth adds its perceived stacks.

    The file depends on `seed` and the settings only, never on `workers`, `batch` or `executor`. Every check
    comes before the first file is touched; while it runs, `OUT.lock` refuses a second collection."""
    out = Path(out)
    if transitions < 1:
        raise UserError(f"--transitions: must be >= 1, got {transitions}")
    if workers < 1:
        raise UserError(f"--workers: must be >= 1, got {workers}")
    if seed < 0:
        raise UserError(f"--seed: must be >= 0, got {seed}")
    check_output(out, (".h5", ".hdf5"))
    if sensor is not None and sensor.perception == "truth":
        sensor = None  # the true stacks are the file's own
    with output_lock(out, "collection"):
        workers = usable_workers(workers, transitions, batch, executor)
        job = CollectJob(
            cfg=cfg,
            transitions=transitions,
            seed=seed,
            noise_std=noise_std,
            safety_space=safety_space,
            sensor=sensor,
            workers=workers,
            progress=progress,
            episodes_per_part=episodes_per_part,
            batch=batch,
            executor=executor,
        )
        return _collect_locked(job, out, resume, force)


def usable_workers(workers: int, transitions: int, batch: int, executor: Executor = LOCAL) -> int:
    """No more workers than the job has batches (an episode is 30+ steps), nor than this machine's
    CPUs unless they run on a Ray cluster."""
    cpus = workers if executor.address is not None else os.cpu_count() or 1
    return max(1, min(workers, cpus, -(-transitions // (batch * 30))))


def _collect_locked(job: CollectJob, out: Path, resume: bool, force: bool) -> dict:
    folder = parts_dir(out)
    manifest = job.manifest()
    if force:
        shutil.rmtree(folder, ignore_errors=True)  # OUT itself is replaced only when the new one is whole
    elif out.exists() and not folder.exists():
        raise UserError(
            f"{out} exists; pass --force to overwrite it" + (" (--resume found nothing left to do)" if resume else "")
        )
    elif folder.exists() and not resume:
        raise UserError(
            f"{folder} holds an interrupted collection; pass --resume to continue it or --force to start over"
        )
    if folder.exists():
        old = json.loads((folder / "manifest.json").read_text()) if (folder / "manifest.json").exists() else {}
        if old != manifest:
            diff = sorted(k for k in manifest if old.get(k) != manifest[k])
            raise UserError(
                f"{folder} was collected with other settings ({', '.join(diff)}); "
                "pass the same ones to --resume, or --force to start over"
            )
    fresh = not folder.exists()
    folder.mkdir(exist_ok=True)
    for stale in [*folder.glob(".*.tmp"), *out.parent.glob(f".{out.name}.*.tmp")]:
        stale.unlink()  # files whose writing a kill interrupted
    attrs = {
        **manifest,
        "package_version": __version__,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    try:
        atomic_write(folder / "manifest.json", lambda tmp: tmp.write_text(json.dumps(manifest)))
        atomic_write(out, lambda tmp: _collect_into(tmp, folder, job, attrs))
    except BaseException:
        if fresh and not _read_parts(folder):  # nothing worth resuming: leave nothing behind
            shutil.rmtree(folder, ignore_errors=True)
        raise
    shutil.rmtree(folder)
    return attrs


def _collect_batch(args: tuple) -> list[dict]:
    return collect_episodes(*args)


def _collect_into(path: Path, folder: Path, job: CollectJob, attrs: dict):
    writer = DatasetWriter(path, job.cfg.human_num, perceived=job.sensor is not None)
    try:
        _fill(writer, folder, job, attrs)
    except BaseException:
        writer.abort()  # before the temp file is removed: h5py must not flush into a full disk at exit
        raise


def _fill(writer: DatasetWriter, folder: Path, job: CollectJob, attrs: dict):
    cfg, transitions, workers, batch = job.cfg, job.transitions, job.workers, job.batch
    episodes_done = 0

    def publish(first: int, episodes: list[dict], between=None):
        nonlocal episodes_done
        episodes_done = first + len(episodes)  # a part on disk already: kept even if the append is cut short
        writer.append(assemble(episodes, first, transitions - writer.n), between)

    for first, part in _read_parts(folder):  # resume: what the parts already hold
        if first != episodes_done:
            raise UserError(
                f"{part}: parts are not contiguous (expected episode {episodes_done}); pass --force to start over"
            )
        try:
            episodes = _load_part(part)
        except Exception as e:  # a part is written atomically: this one was damaged afterwards
            raise UserError(
                f"{part}: damaged ({type(e).__name__}: {str(e)[:80]}); delete it and the parts after "
                "it to collect those episodes again with --resume, or pass --force to start over"
            ) from None
        publish(first, episodes)

    bar = progress_bar(
        total=transitions,
        initial=min(writer.n, transitions),
        unit="tr",
        unit_scale=True,
        desc=f"collect {cfg.scenario}",
        disable=not job.progress,
        smoothing=0.05,
    )
    pool = None
    # Batches of episodes are handed out a window ahead, so workers keep going while this process
    # writes; results are taken in episode order, so the file does not depend on scheduling.
    inflight, next_ep = deque(), episodes_done

    def submit():
        nonlocal next_ep
        args = (cfg, job.seed, list(range(next_ep, next_ep + batch)), job.noise_std, job.safety_space, job.sensor)
        if pool:
            pool.submit(next_ep, args)
        inflight.append((next_ep, args))
        next_ep += batch

    steps, pending = writer.n, []
    try:
        with CtrlC() as ctrl_c:  # before the fork: a signal there is only recorded, never raised in a fork hook
            if workers > 1 or job.executor.parallel:
                pool = job.executor.pool(
                    workers,
                    lambda: _collect_batch,
                    "collection worker",
                    "completed episodes are kept: run the same command with --resume",
                    ahead=IN_FLIGHT_PER_WORKER,
                )  # the window below bounds it
            while steps < transitions:
                ctrl_c.check()
                while len(inflight) < (IN_FLIGHT_PER_WORKER * workers if pool else 1):
                    submit()
                key, args = inflight.popleft()
                for ep in pool.get(key, ctrl_c) if pool else collect_episodes(*args):
                    pending.append(ep)
                    n = len(ep["rewards"])
                    bar.update(min(n, transitions - steps))
                    steps += n
                    if len(pending) == job.episodes_per_part or steps >= transitions:
                        _write_part(folder, episodes_done, pending)
                        written, pending = pending, []
                        publish(episodes_done, written, ctrl_c.check)
                    if steps >= transitions:
                        break
    except KeyboardInterrupt:
        if pending:  # whole episodes: keep them too
            _write_part(folder, episodes_done, pending)
            episodes_done += len(pending)
        if not episodes_done:
            raise KeyboardInterrupt("no episode was complete yet; nothing was kept") from None
        raise KeyboardInterrupt(
            f"{episodes_done:,} complete episodes ({plural(min(steps, transitions), 'transition')}) "
            f"are kept in {folder}; run the same command with --resume"
        ) from None
    finally:
        if pool:
            pool.close()
        bar.close()
    attrs["episodes"] = episodes_done
    writer.close(attrs)


def plural(n: int, noun: str) -> str:
    """'1 episode', '2,000 episodes'."""
    return f"{n:,} {noun}" + ("" if n == 1 else "s")
