"""`st2orl train`: an offline learner on an HDF5 dataset, selected on validation cases, resumable.

DIR gets `log.jsonl` (losses, and validation success every `eval_every` updates), `policy.pt` (the
acting checkpoint with the best validation success so far; test cases are never looked at), and
`resume.pt` (weights, optimiser and RNG states, the update count), written atomically every
`save_every_s` seconds and at the end. `--resume` continues from it and reaches the same weights as
an uninterrupted run.
"""

from __future__ import annotations

import copy
import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from policy.algos.iql import lerp_params
from policy.checkpoint import file_digest, save_checkpoint
from policy.crowd.config import SEED_CAPACITY, CrowdConfig
from policy.crowd.state import to_goal_frame
from policy.data.dataset import OfflineDataset, load_dataset
from policy.errors import UserError
from policy.features import ObsSpec, dataset_robot_history, norm_stats, robot_part, select
from policy.interrupt import CtrlC
from policy.io import run_folder
from policy.nets import keep_freed_memory
from policy.run_state import Autosave, load_resume, save_run, validation_row
from policy.threads import DEFAULT_THREADS, check_threads, usable_cores, use_threads

ALGOS = ("st2orl", "iql", "bc")
RESUME_VERSION = 2  # 2: one Adam over pi, V and Q (was three), the torch thread count in the run


@dataclass
class TrainConfig:
    algo: str = "st2orl"
    updates: int = 20_000
    seed: int = 0
    eval_every: int = 2_500
    eval_cases: int = 500  # validation cases 0..N-1 (seeds 0-499): a standard error of about 1 point
    save_every_s: float = 120.0
    threads: int = DEFAULT_THREADS  # part of the run: the count changes the numbers in the last bits
    actor_ema: float = 0.0  # > 0: validate and ship an exponential moving average of the actor
    obs: dict = field(default_factory=lambda: ObsSpec(frames=3).to_dict())  # iql reads frames=1
    learner: dict = field(default_factory=dict)  # overrides of the algorithm's config

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise UserError(f"--algo: unknown {self.algo!r}; choose one of {', '.join(ALGOS)}")
        if self.updates < 1:
            raise UserError(f"--updates: must be >= 1, got {self.updates}")
        if self.eval_every < 1:
            raise UserError(f"--eval-every: must be >= 1, got {self.eval_every}")
        if self.seed < 0:
            raise UserError(f"--seed: must be >= 0, got {self.seed}")
        check_threads(self.threads)
        if not 0 <= self.actor_ema < 1:
            raise UserError(f"--actor-ema: a decay in [0, 1), got {self.actor_ema}")
        from policy.algos.bc import BCConfig
        from policy.algos.iql import IQLConfig

        (BCConfig if self.algo == "bc" else IQLConfig)(**self.learner)  # its checks, before any file is made
        if not 1 <= self.eval_cases <= SEED_CAPACITY["val"]:
            raise UserError(f"--eval-cases: 1..{SEED_CAPACITY['val']} validation cases, got {self.eval_cases}")


def _flag(field: str) -> str:
    """The flag that sets a TrainConfig field (obs and learner hold several: --frames, --beta, ...)."""
    return {
        "obs": "--frames/--robot-velocity/--raw-history",
        "learner": "--beta/--tau/--gamma/--exp-clip/--actor-lr-decay",
        "save_every_s": "save_every_s",
    }.get(field, "--" + field.replace("_", "-"))


def make_learner(cfg: TrainConfig, human_num: int):
    """ST2-ORL = IQL + ST2 encoders; IQL = IQL + the flattened current frame; BC = BC + ST2."""
    spec = ObsSpec(**cfg.obs)
    if cfg.algo == "iql":
        encoder = {"kind": "mlp", "n_humans": human_num, "robot_dim": 0}
    else:
        encoder = {"kind": "st2", "frames": spec.frames}
    if cfg.algo == "bc":
        from policy.algos.bc import BC, BCConfig

        return BC(BCConfig(**{"encoder": encoder, **cfg.learner}))
    from policy.algos.iql import IQL, IQLConfig

    return IQL(IQLConfig(**{"encoder": encoder, **cfg.learner}))


class Batches:
    """The dataset as normalised tensors in the policy's frame, sampled uniformly."""

    def __init__(self, ds: OfflineDataset, env: CrowdConfig, spec: ObsSpec, device: str):
        info = ds.infos
        hist, hist2 = dataset_robot_history(info["robot_state"], info["step"], info["episode_id"], ds.actions, env.dt)
        x, x2 = select(ds.observations, hist, spec), select(ds.next_observations, hist2, spec)
        self.mean, self.scale = norm_stats(x, spec)
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a, np.float32)).to(device)  # noqa: E731
        self.x, self.x2 = t((x - self.mean) * self.scale), t((x2 - self.mean) * self.scale)
        self.a = t(to_goal_frame(ds.actions, info["robot_state"]))  # the observation's frame
        self.rew, self.done = t(ds.rewards), t(ds.terminals)
        self.n, self.device = len(ds), device

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict:
        idx = torch.from_numpy(rng.integers(0, self.n, batch_size)).to(self.device)
        x, x2 = self.x[idx], self.x2[idx]
        return {
            "x": x,
            "r": robot_part(x),
            "a": self.a[idx],
            "rew": self.rew[idx],
            "done": self.done[idx],
            "x2": x2,
            "r2": robot_part(x2),
        }


def validate(actor, batches: Batches, spec: ObsSpec, env: CrowdConfig, cases: int, device: str) -> dict:
    from policy.learned import LearnedPolicy
    from policy.rollout import evaluate

    policy = LearnedPolicy(actor, spec, batches.mean, batches.scale, device=device)
    m = evaluate(policy, env, cases, phase="val", progress=False)
    actor.train()
    return m


class ActorEMA:
    """An exponential moving average of the actor's weights (`--actor-ema DECAY`): the weights that are
    validated and shipped, while the learner trains its own."""

    def __init__(self, actor: torch.nn.Module, decay: float):
        self.actor, self.decay = copy.deepcopy(actor).requires_grad_(False), decay
        self._src, self._dst = list(actor.parameters()), list(self.actor.parameters())

    def update(self) -> None:
        lerp_params(self._dst, self._src, 1.0 - self.decay)


def train(
    cfg: TrainConfig,
    dataset: str,
    out: str,
    resume: bool = False,
    force: bool = False,
    device: str = "cpu",
    progress: bool = True,
) -> Path:
    if device == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: no CUDA device here; use --device cpu")
    if resume and not (Path(out) / "resume.pt").is_file():
        raise UserError(f"--resume: no checkpoint in {out} (resume.pt missing); start without --resume")
    ds = load_dataset(dataset)  # before anything is created: a bad dataset leaves nothing behind
    with run_folder(out, resume, force):
        return _train(cfg, ds, dataset, Path(out), resume, device, progress)


def _train(
    cfg: TrainConfig, ds: OfflineDataset, dataset: str, out: Path, resume: bool, device: str, progress: bool
) -> Path:
    resume_file, log_file, policy_file = out / "resume.pt", out / "log.jsonl", out / "policy.pt"
    env = CrowdConfig.from_dict(ds.env_config)
    keep_freed_memory()  # ST2 steps allocate MiB-sized buffers: 15-20% faster when glibc keeps them
    digest = file_digest(dataset)
    # What a resumed run must share; --updates may grow, so a flattening curve can be extended.
    run = {"train": {k: v for k, v in asdict(cfg).items() if k != "updates"}, "dataset_sha256": digest}
    torch.manual_seed(cfg.seed)
    learner = make_learner(cfg, env.human_num).to(device)  # before any optimiser state is loaded
    ema = ActorEMA(learner.actor, cfg.actor_ema) if cfg.actor_ema else None
    rng = np.random.default_rng(cfg.seed)
    update, best, log = 0, -1.0, []
    if resume:
        saved = load_resume(resume_file, RESUME_VERSION, "learner", device)
        theirs = saved.get("run", {})
        theirs = {**theirs, "train": {k: v for k, v in theirs.get("train", {}).items() if k != "updates"}}
        if theirs != run:
            if theirs.get("dataset_sha256") != digest:
                what = f"dataset (SHA-256 {str(theirs.get('dataset_sha256'))[:12]}..., this one {digest[:12]}...)"
            else:
                mine, old = run["train"], theirs["train"]
                what = (
                    "training config ("
                    + ", ".join(
                        f"{_flag(k)}: {old.get(k)!r} there, {mine.get(k)!r} now"
                        for k in sorted(mine.keys() | old.keys())
                        if mine.get(k) != old.get(k)
                    )
                    + ")"
                )
            raise UserError(
                f"--resume: {resume_file} was made with another {what}; pass the same flags and "
                "dataset (--updates may grow), or --force to start over"
            )
        learner.load_state_dict(saved["learner"])
        if ema:
            ema.actor.load_state_dict(saved["ema"])
        rng.bit_generator.state = saved["rng"]
        torch.set_rng_state(saved["torch_rng"])
        update, best = saved["update"], saved["best"]
        if update > cfg.updates:
            raise UserError(f"--resume: {resume_file} is at update {update}, past --updates {cfg.updates}")
        if log_file.exists():  # drop lines logged after the checkpoint: they will be logged again
            log = [r for r in map(json.loads, log_file.read_text().splitlines()) if r["update"] <= update]
    threads = use_threads(cfg.threads)
    if progress:
        print(
            f"train {cfg.algo}: {threads} torch thread(s) (--threads; at most {usable_cores()} here)", file=sys.stderr
        )
    spec = ObsSpec(**cfg.obs)
    batches = Batches(ds, env, spec, device)
    dataset_info = {
        "path": str(dataset),
        "sha256": digest,
        "attrs": {k: (v.item() if hasattr(v, "item") else v) for k, v in ds.attrs.items()},
    }
    del ds

    def save_resume():
        save_run(
            out,
            log,
            {
                "resume_version": RESUME_VERSION,
                "run": run,
                "env_config": env.to_dict(),
                "transitions": batches.n,
                "learner": learner.state_dict(),
                "rng": rng.bit_generator.state,
                "torch_rng": torch.get_rng_state(),
                "update": update,
                "best": best,
                **({"ema": ema.actor.state_dict()} if ema else {}),
            },
        )

    bar = tqdm(
        total=cfg.updates,
        initial=update,
        desc=f"train {cfg.algo} {env.scenario}",
        unit="upd",
        disable=not progress,
        smoothing=0.05,
    )
    t0, autosave = time.monotonic(), Autosave(save_resume, cfg.save_every_s)
    batch_size = learner.cfg.batch_size
    acting = ema.actor if ema else learner.actor
    try:
        with CtrlC() as ctrl_c:  # taken between updates: the saved state is always a whole update
            while update < cfg.updates:
                if ctrl_c.hit:
                    save_resume()
                    raise KeyboardInterrupt(f"saved at update {update}; continue with --resume")
                losses = learner.update(batches.sample(batch_size, rng))
                if ema:
                    ema.update()
                update += 1
                bar.update(1)
                validating = update % cfg.eval_every == 0 or update == cfg.updates
                if validating:
                    m = validate(acting, batches, spec, env, cfg.eval_cases, device)
                    log.append(
                        {"update": update, **losses, **validation_row(m), "wall_s": round(time.monotonic() - t0, 1)}
                    )
                    bar.set_postfix_str(f"val success {m['success_rate']:.0%}")
                    if m["success_rate"] > best:
                        best = m["success_rate"]
                        save_checkpoint(
                            policy_file,
                            algo=cfg.algo,
                            actor=acting,
                            spec=spec,
                            mean=batches.mean,
                            scale=batches.scale,
                            cfg=env,
                            train_transitions=batches.n,
                            dataset=dataset_info,
                            extra={"train": asdict(cfg), "update": update, "val_success": best},
                        )
                autosave(now=validating)
    finally:
        bar.close()
    save_resume()
    return policy_file
