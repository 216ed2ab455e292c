"""Algorithm 1: ORCA (safety space 0.2) + N(0, 0.1) exploration noise, collected to HDF5.

Deterministic and resumable:
- episode e draws everything from `default_rng([seed, e])`, so the content does not depend on the
  number of workers or on scheduling; episodes are assembled in order;
- completed episodes go to `OUT.parts/part-XXXXXXX.npz` files, each written atomically, so a
  `kill -9` at any moment loses at most the episodes in flight; `--resume` continues after the last
  complete part;
- the final file is assembled from the parts into a temp file and renamed onto OUT.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from tqdm import tqdm

from policy import __version__
from policy.agents import NoisyPolicy, OrcaPolicy
from policy.crowd.config import CrowdConfig, case_seed
from policy.crowd.state import CrowdState, joint_state
from policy.crowd.world import CrowdWorld
from policy.data.dataset import EVENT_CODES, SCHEMA_VERSION, write_hdf5
from policy.evaluate import run_episode
from policy.io import atomic_write

NOISE_STD, SAFETY_SPACE = 0.1, 0.2  # the paper's Algorithm 1 and "Creating Datasets"
EPISODES_PER_PART = 200


def episode_seeds(seed: int, episode: int) -> tuple[int, np.random.Generator]:
    """The world seed (always in the train range) and the noise generator of episode `episode`."""
    rng = np.random.default_rng([seed, episode])
    return case_seed("train", int(rng.integers(0, 2**31 - 1))), rng


_worker_cache: dict = {}


def collect_episode(cfg: CrowdConfig, seed: int, episode: int, noise_std: float = NOISE_STD,
                    safety_space: float = SAFETY_SPACE) -> dict:
    """One episode's arrays: T+1 joint-state frames and T transitions."""
    key = (cfg, safety_space)
    if key not in _worker_cache:  # one world and one ORCA robot per process
        _worker_cache.clear()
        _worker_cache[key] = CrowdWorld(cfg), OrcaPolicy(cfg, safety_space)
    world, orca = _worker_cache[key]
    world_seed, rng = episode_seeds(seed, episode)
    ep = run_episode(world, NoisyPolicy(orca, noise_std, rng), case=episode, seed=world_seed, record=True)
    robot, humans = np.asarray(ep.robot_states), np.asarray(ep.human_states)
    events = np.zeros(ep.steps, np.int8)
    events[-1] = EVENT_CODES[ep.event]
    return {
        "frames": joint_state(CrowdState(robot, humans)).astype(np.float32),
        "actions": np.asarray(ep.actions, np.float32),
        "rewards": np.asarray(ep.rewards, np.float32),
        "events": events,
        "robot_state": robot[:-1].astype(np.float32),
        "d_min": np.asarray(ep.d_min, np.float32),
    }


def _collect_star(args):
    return collect_episode(*args)


# --- parts on disk -------------------------------------------------------------------------
def parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def _write_part(folder: Path, first: int, episodes: list[dict]):
    arrays = {k: np.concatenate([e[k] for e in episodes]) for k in episodes[0]}
    arrays["lengths"] = np.array([len(e["rewards"]) for e in episodes], np.int64)
    atomic_write(folder / f"part-{first:07d}.npz", lambda tmp: np.savez(open(tmp, "wb"), **arrays))


def _read_parts(folder: Path) -> list[tuple[int, Path]]:
    """(first episode, path) of the complete parts, in episode order."""
    return sorted((int(p.stem.split("-")[1]), p) for p in folder.glob("part-*.npz"))


def _load_part(path: Path) -> list[dict]:
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    lengths = data.pop("lengths")
    out, t, f = [], 0, 0
    for n in lengths:
        ep = {k: v[t:t + n] for k, v in data.items() if k != "frames"}
        ep["frames"] = data["frames"][f:f + n + 1]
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


def assemble(episodes: list[dict], capacity: int) -> dict:
    """Concatenate episodes into the flat schema, cutting the last one at `capacity` transitions."""
    lengths = np.array([len(e["rewards"]) for e in episodes])
    frames = np.concatenate([e["frames"] for e in episodes])
    obs_idx, next_idx, ids, steps = [], [], [], []
    f = 0
    for i, n in enumerate(lengths):
        o, nx = _stack_indices(n, f)
        obs_idx.append(o)
        next_idx.append(nx)
        ids.append(np.full(n, i, np.int32))
        steps.append(np.arange(n, dtype=np.int32))
        f += n + 1
    cat = lambda k: np.concatenate([e[k] for e in episodes])[:capacity]  # noqa: E731
    events = cat("events")
    return {
        "observations": frames[np.concatenate(obs_idx)[:capacity]],
        "next_observations": frames[np.concatenate(next_idx)[:capacity]],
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


def _manifest(cfg: CrowdConfig, transitions: int, seed: int, noise_std: float, safety_space: float) -> dict:
    return {"schema_version": SCHEMA_VERSION, "env_config": cfg.to_json(), "scenario": cfg.scenario,
            "transitions": transitions, "seed": seed, "noise_std": noise_std, "safety_space": safety_space}


def collect(cfg: CrowdConfig, transitions: int, out, workers: int = 1, seed: int = 0,
            resume: bool = False, force: bool = False, noise_std: float = NOISE_STD,
            safety_space: float = SAFETY_SPACE, progress: bool = True,
            episodes_per_part: int = EPISODES_PER_PART) -> dict:
    """Collect `transitions` transitions to `out`; returns the file's attributes."""
    out = Path(out)
    if transitions < 1:
        raise ValueError(f"--transitions: must be >= 1, got {transitions}")
    if workers < 1:
        raise ValueError(f"--workers: must be >= 1, got {workers}")
    if out.suffix not in (".h5", ".hdf5"):
        raise ValueError(f"{out}: the dataset file must end in .h5 or .hdf5")
    if not out.parent.is_dir() or not os.access(out.parent, os.W_OK):
        raise ValueError(f"{out}: folder {out.parent} does not exist or is not writable")
    folder = parts_dir(out)
    manifest = _manifest(cfg, transitions, seed, noise_std, safety_space)
    if force:
        shutil.rmtree(folder, ignore_errors=True)
        out.unlink(missing_ok=True)
    elif out.exists() and not folder.exists():
        raise ValueError(f"{out} exists; pass --force to overwrite it" +
                         (" (--resume found nothing left to do)" if resume else ""))
    elif folder.exists() and not resume:
        raise ValueError(f"{folder} holds an interrupted collection; pass --resume to continue it "
                         "or --force to start over")
    if folder.exists():
        old = json.loads((folder / "manifest.json").read_text()) if (folder / "manifest.json").exists() else {}
        if old != manifest:
            diff = sorted(k for k in manifest if old.get(k) != manifest[k])
            raise ValueError(f"{folder} was collected with other settings ({', '.join(diff)}); "
                             "pass the same ones to --resume, or --force to start over")
    folder.mkdir(exist_ok=True)
    atomic_write(folder / "manifest.json", lambda tmp: tmp.write_text(json.dumps(manifest)))
    for stale in folder.glob(".*.tmp"):
        stale.unlink()  # a part whose write was interrupted

    # Resume after the last complete part.
    episodes_done, done_steps = 0, 0
    for first, path in _read_parts(folder):
        if first != episodes_done:
            raise ValueError(f"{path}: parts are not contiguous (expected episode {episodes_done}); "
                             "pass --force to start over")
        with np.load(path, allow_pickle=False) as z:
            lengths = z["lengths"]
        episodes_done += len(lengths)
        done_steps += int(lengths.sum())

    bar = tqdm(total=transitions, initial=min(done_steps, transitions), unit="tr", unit_scale=True,
               desc=f"collect {cfg.scenario}", disable=not progress, smoothing=0.05)
    pool = mp.get_context("fork").Pool(workers) if workers > 1 else None
    try:
        pending, next_ep = [], episodes_done
        while done_steps < transitions:
            batch = [(cfg, seed, e, noise_std, safety_space) for e in range(next_ep, next_ep + episodes_per_part)]
            results = pool.imap(_collect_star, batch, chunksize=4) if pool else map(_collect_star, batch)
            for ep in results:
                pending.append(ep)
                n = len(ep["rewards"])
                done_steps += n
                bar.update(min(n, max(0, transitions - bar.n)))
                if done_steps >= transitions:
                    break
            _write_part(folder, next_ep, pending)
            next_ep += len(pending)
            pending = []
    finally:
        if pool:
            pool.terminate()
        bar.close()

    episodes = [ep for _, path in _read_parts(folder) for ep in _load_part(path)]
    arrays = assemble(episodes, transitions)
    attrs = {**manifest, "package_version": __version__, "episodes": len(episodes),
             "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    t0 = time.perf_counter()
    atomic_write(out, lambda tmp: write_hdf5(tmp, arrays, attrs))
    attrs["write_s"] = time.perf_counter() - t0
    shutil.rmtree(folder)
    return attrs
