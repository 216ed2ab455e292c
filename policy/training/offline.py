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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from policy.agents.checkpoint import save_checkpoint
from policy.agents.features import ObsSpec, dataset_robot_history, mirrored, norm_stats, robot_part, select
from policy.agents.learned import LearnedPolicy
from policy.algos.bc import BC, BCConfig
from policy.algos.iql import IQL, IQLConfig, lerp_params
from policy.crowd.config import SEED_CAPACITY, CrowdConfig
from policy.crowd.state import HUMAN_RADIUS_COL, to_goal_frame
from policy.crowd.world import CrowdWorld
from policy.data.dataset import OfflineDataset, dataset_header, load_dataset
from policy.nets import MLPConfig, ST2Config, encoder_config, keep_freed_memory
from policy.perception.sensor import SensorConfig
from policy.runner.rollout import evaluate
from policy.training.run import Run
from policy.util.errors import SettingError, UserError, check_count, check_counts
from policy.util.settings import setting
from policy.util.threads import DEFAULT_THREADS, check_threads, usable_cores, use_threads

ALGOS = ("st2orl", "iql", "bc")
AUGMENTS = ("none", "mirror")
RESUME_VERSION = 3  # 3: the Run's state (counters, log, a cut-short validation); 2: one Adam, the threads


@dataclass
class TrainConfig:
    algo: str = "st2orl"
    updates: int = setting(20_000, "gradient updates (batch 128)")
    seed: int = setting(0, "network initialisation and sampling")
    eval_every: int = setting(2_500, "updates between validation runs")
    eval_cases: int = setting(  # a standard error of about 1 point
        500, "validation cases 0..N-1 (seeds 0..N-1, never a test case or a training episode) behind each selection"
    )
    save_every_s: float = 120.0
    threads: int = setting(DEFAULT_THREADS, flag="--threads")  # part of the run: it changes the last bits
    actor_ema: float = setting(
        0.0, "> 0: validate and ship an exponential moving average of the actor's weights with this decay (e.g. 0.999)"
    )
    also_true: bool = setting(
        False,
        "with --perceived: learn from the true stacks too (every transition twice: as the sensor showed it and as "
        "it was)",
    )
    augment: str = setting(
        "none",
        "mirror: each batch row mirrored about the robot->goal axis with probability 1/2 (the crowd moves "
        "mirror-equivariantly and the reward reads distances only: a mirrored transition is one of the same world)",
        choices=AUGMENTS,
    )
    obs: ObsSpec = field(default_factory=lambda: ObsSpec(frames=3))  # iql reads frames=1
    learner: dict = field(default_factory=dict)  # overrides of the algorithm's config (IQLConfig's or BCConfig's)

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise UserError(f"--algo: unknown {self.algo!r}; choose one of {', '.join(ALGOS)}")
        if not isinstance(self.obs, ObsSpec):
            raise TypeError(
                f"TrainConfig.obs: an ObsSpec, got {type(self.obs).__name__} (ObsSpec.from_dict reads a dict)"
            )
        c = TrainConfig
        check_counts(self, updates=1, eval_every=1, seed=0)
        check_threads(self.threads)
        if not 0 <= self.actor_ema < 1:
            raise SettingError(c, "actor_ema", f"a decay in [0, 1), got {self.actor_ema}")
        (BCConfig if self.algo == "bc" else IQLConfig)(**self.learner)  # its checks, before any file is made
        if self.augment not in AUGMENTS:
            raise SettingError(c, "augment", f"unknown {self.augment!r}; choose one of {', '.join(AUGMENTS)}")
        if self.also_true and not self.obs.mask_unseen:
            raise SettingError(c, "also_true", "mixes the true stacks into perceived training; add --perceived")
        check_count("eval_cases", self.eval_cases, 1, SEED_CAPACITY["val"], config=c)


def make_learner(cfg: TrainConfig, env: CrowdConfig):
    """ST2-ORL = IQL + ST2 encoders; IQL = IQL + the flattened current frame; BC = BC + ST2.
    On perceived stacks (`mask_unseen`) the ST2 encoders ignore the rows not seen."""
    spec = cfg.obs
    encoder = MLPConfig(n_humans=env.human_num, robot_dim=0) if cfg.algo == "iql" else ST2Config(frames=spec.frames)
    encoder = encoder_config(cfg.learner.get("encoder", encoder))  # a learner override replaces it whole
    if spec.mask_unseen and isinstance(encoder, ST2Config):
        encoder = replace(encoder, mask_col=HUMAN_RADIUS_COL)
    learner = (BCConfig if cfg.algo == "bc" else IQLConfig)(**{**cfg.learner, "encoder": encoder})
    return BC(learner) if cfg.algo == "bc" else IQL(learner, env)


class Batches:
    """The datasets as normalised tensors in the policy's frame, sampled uniformly over all their
    transitions. Several datasets (crowds of different sizes, `--dataset A.h5 B.h5`) share one
    normalisation; a batch holds one crowd size, so each batch comes from one dataset, drawn in
    proportion to its size."""

    def __init__(
        self, datasets: list[OfflineDataset], env: CrowdConfig, spec: ObsSpec, device: str, augment: str = "none"
    ):
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a, np.float32)).to(device)  # noqa: E731
        stacks = []
        for ds in datasets:
            info = ds.infos
            hist, hist2 = dataset_robot_history(
                info["robot_state"], info["step"], info["episode_id"], ds.actions, env.dt
            )
            stacks.append((select(ds.observations, hist, spec), select(ds.next_observations, hist2, spec)))
        rows = stacks[0][0] if len(stacks) == 1 else np.concatenate([x.reshape(-1, x.shape[-1]) for x, _ in stacks])
        self.mean, self.scale = norm_stats(rows, spec)
        del rows
        self.parts = []
        for ds in datasets:
            x, x2 = stacks.pop(0)  # each raw stack freed once normalised: two crowds' stacks are GiBs
            self.parts.append(
                {
                    "x": t((x - self.mean) * self.scale),
                    "x2": t((x2 - self.mean) * self.scale),
                    "a": t(to_goal_frame(ds.actions, ds.infos["robot_state"])),  # the observation's frame
                    "rew": t(ds.rewards),
                    "done": t(ds.terminals),
                }
            )
        sizes = np.array([len(ds) for ds in datasets], np.float64)
        self.n, self.p, self.device = int(sizes.sum()), sizes / sizes.sum(), device
        self.augment, self._mean, self._scale = augment, t(self.mean), t(self.scale)

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict:
        # one dataset: no draw, so that its runs stay those of the single-dataset trainer
        part = self.parts[0 if len(self.parts) == 1 else int(rng.choice(len(self.parts), p=self.p))]
        idx = torch.from_numpy(rng.integers(0, len(part["rew"]), batch_size)).to(self.device)
        x, x2, a = part["x"][idx], part["x2"][idx], part["a"][idx]
        if self.augment == "mirror":
            # Half the rows mirrored (not both copies): the batch costs what it did, and its expectation is
            # the mirror-symmetric dataset. The crowd's motion is mirror-equivariant and the reward reads
            # distances only, so a mirrored transition is one of the same world (docs/deviations.md).
            flip = torch.from_numpy(rng.random(batch_size) < 0.5).to(self.device)
            x = torch.where(flip[:, None, None, None], mirrored(x, self._mean, self._scale), x)
            x2 = torch.where(flip[:, None, None, None], mirrored(x2, self._mean, self._scale), x2)
            a = torch.where(flip[:, None], a * torch.tensor([1.0, -1.0], device=self.device), a)
        return {
            "x": x,
            "robot": robot_part(x),
            "a": a,
            "rew": part["rew"][idx],
            "done": part["done"][idx],
            "x2": x2,
            "robot2": robot_part(x2),
        }


def validate(
    actor, batches: Batches, spec: ObsSpec, env: CrowdConfig, cases: int, device: str, stop=None, sensor=None
) -> dict:
    """Success on validation cases, seen through `sensor` (None: the truth), as the policy will act."""
    policy = LearnedPolicy(actor, spec, batches.mean, batches.scale, device=device)
    world = lambda: CrowdWorld(env, sensor=sensor)  # noqa: E731
    m = evaluate(policy, env, cases, phase="val", progress=False, stop=stop, world=world)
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
    dataset: str | Path | list[str | Path],
    out: str,
    resume: bool = False,
    force: bool = False,
    device: str = "cpu",
    progress: bool = True,
) -> Path:
    """`dataset`: one path, or several of one scenario among different crowd sizes; validation runs
    among the first one's crowd."""
    if device == "cuda" and not torch.cuda.is_available():
        raise UserError("--device cuda: no CUDA device here; use --device cpu")
    if resume and not (Path(out) / "resume.pt").is_file():
        raise UserError(f"--resume: no checkpoint in {out} (resume.pt missing); start without --resume")
    paths = [dataset] if isinstance(dataset, (str, Path)) else list(dataset)
    # before anything is created: a bad dataset leaves nothing behind
    stacks = ("both" if cfg.also_true else "perceived") if cfg.obs.mask_unseen else "true"
    check_mixable(paths, [dataset_header(p, observations=stacks) for p in paths], cfg.algo)  # before GiBs load
    datasets = [load_dataset(p, observations=stacks) for p in paths]
    digests = [d.sha256 for d in datasets]  # of the bytes loaded
    # What a resumed run must share; --updates may grow, so a flattening curve can be extended.
    identity = {
        # a field at its default that older runs lack is left out, so that they still resume
        "train": {k: v for k, v in asdict(cfg).items() if k != "updates" and not (k == "augment" and v == "none")},
        "dataset_sha256": digests[0] if len(paths) == 1 else digests,
    }
    run = Run(
        out,
        resume=resume,
        force=force,
        version=RESUME_VERSION,
        key="learner",
        identity=identity,
        counters={"update": 0},
        budget=("update", cfg.updates, "--updates"),
        save_every_s=cfg.save_every_s,
        map_location=device,
        configs=(TrainConfig, ObsSpec, BCConfig if cfg.algo == "bc" else IQLConfig),
    )
    with run:
        return _train(cfg, datasets, paths, digests, run, device, progress)


def sensor_of(header: dict) -> SensorConfig | None:
    """A dataset's sensor as a config: files written before a sensor field existed compare equal."""
    sensor = header.get("sensor")
    return None if sensor is None else SensorConfig.from_dict(json.loads(sensor) if isinstance(sensor, str) else sensor)


def check_mixable(paths: list[str | Path], headers: list[dict], algo: str) -> None:
    """Several datasets train one policy only where they differ in nothing but the crowd's size.
    `headers`: their attributes (`dataset_header`)."""
    worlds = [json.loads(h["env_config"]) for h in headers]
    first = {k: v for k, v in worlds[0].items() if k != "human_num"}
    for path, world, header in zip(paths[1:], worlds[1:], headers[1:]):
        other = {k: v for k, v in world.items() if k != "human_num"}
        if other != first:
            diff = sorted(k for k in first.keys() | other.keys() if first.get(k) != other.get(k))
            raise UserError(
                f"--dataset {path}: its world differs from {paths[0]}'s in {', '.join(diff)}; "
                "datasets trained together may differ only in their number of humans"
            )
        if sensor_of(header) != sensor_of(headers[0]):
            raise UserError(f"--dataset {path}: collected with another sensor than {paths[0]}")
    sizes = {world["human_num"] for world in worlds}
    if algo == "iql" and len(sizes) > 1:  # its MLP reads a fixed number of rows
        raise UserError(
            f"--dataset: --algo iql reads a fixed number of humans, these datasets have {sorted(sizes)}; "
            "give one dataset, or use st2orl or bc"
        )


def _train(
    cfg: TrainConfig,
    datasets: list[OfflineDataset],
    paths: list[str | Path],
    digests: list[str],
    run: Run,
    device: str,
    progress: bool,
) -> Path:
    policy_file = run.out / "policy.pt"
    env = CrowdConfig.from_dict(datasets[0].env_config)
    keep_freed_memory()  # ST2 steps allocate MiB-sized buffers: 15-20% faster when glibc keeps them
    torch.manual_seed(cfg.seed)
    learner = make_learner(cfg, env).to(device)  # before any optimiser state is loaded
    ema = ActorEMA(learner.actor, cfg.actor_ema) if cfg.actor_ema else None
    rng = np.random.default_rng(cfg.seed)
    if run.saved:
        learner.load_state_dict(run.saved["learner"])
        if ema:
            ema.actor.load_state_dict(run.saved["ema"])
        rng.bit_generator.state = run.saved["rng"]
        torch.set_rng_state(run.saved["torch_rng"])
    threads = use_threads(cfg.threads)
    if progress:
        print(
            f"train {cfg.algo}: {threads} torch thread(s) (--threads; at most {usable_cores()} here)", file=sys.stderr
        )
    spec = cfg.obs
    sensor = SensorConfig.from_dict(datasets[0].attrs["sensor"]) if spec.mask_unseen else None
    batches = Batches(datasets, env, spec, device, cfg.augment)
    transitions = batches.n // (2 if cfg.also_true else 1)  # the Efficiency's count: both views are one transition
    dataset_info = [
        {
            "path": str(path),
            "sha256": digest,
            "attrs": {k: (v.item() if hasattr(v, "item") else v) for k, v in ds.attrs.items()},
        }
        for path, digest, ds in zip(paths, digests, datasets)
    ]
    dataset_info = dataset_info[0] if len(dataset_info) == 1 else dataset_info  # one: the checkpoints as before
    del datasets
    acting = ema.actor if ema else learner.actor
    s = run.state

    def parts() -> dict:
        return {
            "env_config": env.to_dict(),
            "transitions": batches.n,
            "learner": learner.state_dict(),
            "rng": rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            **({"ema": ema.actor.state_dict()} if ema else {}),
        }

    def keep() -> None:
        save_checkpoint(
            policy_file,
            algo=cfg.algo,
            actor=acting,
            spec=spec,
            mean=batches.mean,
            scale=batches.scale,
            cfg=env,
            train_transitions=transitions,
            dataset=dataset_info,
            extra={
                "train": asdict(cfg),
                "update": s["update"],
                "val_success": s["best"],
                **({"sensor": sensor.to_dict()} if sensor else {}),
            },
        )

    run.start(parts, lambda stop: validate(acting, batches, spec, env, cfg.eval_cases, device, stop, sensor), keep)
    batch_size = learner.cfg.batch_size
    with run.progress(cfg.updates, s["update"], f"train {cfg.algo} {env.scenario}", "upd", progress) as bar:
        while s["update"] < cfg.updates:  # a signal is taken between updates: the saved state is whole updates
            run.check_stop(f"update {s['update']}")
            losses = learner.update(batches.sample(batch_size, rng))
            if ema:
                ema.update()
            s["update"] += 1
            bar.update(1)
            if s["update"] % cfg.eval_every == 0 or s["update"] == cfg.updates:
                row = run.validate({"update": s["update"], **losses})
                bar.set_postfix_str(f"val success {row['val_success']:.0%}")
            else:
                run.autosave()
    return policy_file
