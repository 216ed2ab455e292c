"""Checkpoints: one `.pt` file of plain dicts and tensors, loaded with `weights_only=True`.

A checkpoint holds what acting needs and what a reader needs to trust it:

    schema_version, algo, network {"class", "kwargs", "state_dict"}, obs_spec (ObsSpec dict plus
    frames/H/13 and the feature version), norm {"mean", "scale"}, env_config (CrowdConfig dict),
    train_transitions (for Efficiency), dataset {"attrs", "sha256"} when trained offline,
    value_rl (the trainer's config) when trained online, package_version, command, threads

Optimiser state and RNG states live in the trainer's separate resume file. Loading rebuilds the
acting network from `policy.nets` by class name; no trainer is imported and no code is run.
"""

from __future__ import annotations

import shlex
import sys
import zipfile
from pathlib import Path

import numpy as np
import torch

from policy import __version__, nets
from policy.agents.features import ObsSpec
from policy.agents.learned import LearnedPolicy, RecurrentPolicy
from policy.agents.lookahead import ValuePolicy
from policy.agents.methods import ACTOR, METHODS, RECURRENT, VALUE, sensor_name
from policy.crowd.config import CrowdConfig
from policy.crowd.state import FRAMES, JOINT_DIM
from policy.util.errors import UserError, first_line, load_failure
from policy.util.io import torch_save

SCHEMA_VERSION = 1
REQUIRED = ("algo", "obs_spec", "norm", "env_config", "train_transitions")
FEATURE_VERSION = 1  # bump when policy.crowd.state or policy.agents.features change what a row means
MATCHING_FIELDS = ("scenario", "dt", "radius", "v_pref")  # what a policy cannot act without
# A checkpoint's network is rebuilt from its kwargs before its weights are loaded into it: a kwarg
# asking for a huge layer would allocate it first. So each kwarg is bounded (the shipped networks'
# largest is 256), the network is then built on PyTorch's meta device (shapes, no memory) and its
# size bounded, and its shapes must be those of the weights the file holds, all before the real build.
NET_INT_MAX = 4096  # a width, depth or count
NET_LIST_MAX = 64  # entries of a kwarg list (layer widths)
NET_ELEMENTS_MAX = 1 << 26  # 64 M numbers (256 MiB of float32); the shipped networks hold at most 0.37 M


def command_line() -> str:
    """This run's command as a user types it (`python -m policy` is the `st2orl` entry point)."""
    prog = Path(sys.argv[0]).name
    head = "st2orl" if prog in ("__main__.py", "st2orl") else prog
    return shlex.join([head, *sys.argv[1:]])


def save_checkpoint(
    path,
    *,
    algo: str,
    actor: torch.nn.Module,
    cfg: CrowdConfig,
    train_transitions: int | None,
    spec: ObsSpec | None = None,
    mean: np.ndarray | None = None,
    scale: np.ndarray | None = None,
    dataset: dict | None = None,
    extra: dict | None = None,
) -> Path:
    """`spec`, `mean` and `scale` describe an actor's inputs; a value network reads raw joint rows
    (spec None: obs_spec keeps only the shape, norm is None)."""
    ckpt = {
        "schema_version": SCHEMA_VERSION,
        "algo": algo,
        "network": {
            **nets.spec(actor),
            "state_dict": {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()},
        },
        "obs_spec": {
            **(spec.to_dict() if spec else {}),
            "stack": FRAMES if spec else 1,
            "human_num": cfg.human_num,
            "joint_dim": JOINT_DIM,
            "feature_version": FEATURE_VERSION,
        },
        "norm": None
        if spec is None
        else {"mean": torch.as_tensor(mean).clone(), "scale": torch.as_tensor(scale).clone()},
        "env_config": cfg.to_dict(),
        "train_transitions": None if train_transitions is None else int(train_transitions),
        "dataset": dataset,
        "package_version": __version__,
        "command": command_line(),
        "threads": torch.get_num_threads(),  # the trainer's: results depend on it in the last bits
        **(extra or {}),
    }
    return torch_save(ckpt, path)


def read_checkpoint(path) -> dict:
    """The checkpoint's dict, or a one-line UserError for anything that is not one of ours."""
    path = Path(path)
    if not path.is_file():
        if path.is_dir():
            inside = " (e.g. DIR/policy.pt, the run's best)" if (path / "policy.pt").is_file() else ""
            raise UserError(f"{path}: is a folder; give the checkpoint file{inside}")
        raise UserError(f"{path}: no such checkpoint")
    if not zipfile.is_zipfile(path):
        raise UserError(f"{path}: not a PyTorch checkpoint (corrupt or truncated?)")
    _check_records(path)
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for a damaged or foreign file
        raise UserError(f"{path}: cannot be read as a checkpoint: {load_failure(e)}") from None
    if not isinstance(ckpt, dict) or "schema_version" not in ckpt or "network" not in ckpt:
        raise UserError(
            f"{path}: not an st2orl policy checkpoint (a training resume file is DIR/resume.pt; give DIR/policy.pt)"
        )
    missing = [k for k in REQUIRED if k not in ckpt]
    if missing:
        raise UserError(f"{path}: checkpoint lacks {', '.join(missing)}; re-save it with `st2orl train`")
    if ckpt["schema_version"] != SCHEMA_VERSION:
        raise UserError(f"{path}: checkpoint schema {ckpt['schema_version']}, this st2orl reads {SCHEMA_VERSION}")
    if ckpt["obs_spec"].get("feature_version") != FEATURE_VERSION:
        raise UserError(
            f"{path}: made with feature version {ckpt['obs_spec'].get('feature_version')}, "
            f"this st2orl computes version {FEATURE_VERSION}; retrain it"
        )
    _check_network_size(path, ckpt["network"], METHODS.get(ckpt["algo"]))
    tensors = {**ckpt["network"].get("state_dict", {}), **{f"norm {k}": v for k, v in (ckpt["norm"] or {}).items()}}
    bad = [
        k for k, v in tensors.items() if torch.is_tensor(v) and v.is_floating_point() and not torch.isfinite(v).all()
    ]
    if bad:
        raise UserError(
            f"{path}: damaged checkpoint (NaN or infinite values in {bad[0]}"
            + (f" and {len(bad) - 1} more" if len(bad) > 1 else "")
            + "); retrain it"
        )
    return ckpt


def _check_records(path: Path) -> None:
    """torch.save stores its records uncompressed: records that declare more bytes than the file
    holds would only make torch.load allocate them (the zip's directory is read, nothing else)."""
    try:
        with zipfile.ZipFile(path) as z:
            declared = sum(i.file_size for i in z.infolist())
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise UserError(f"{path}: not a PyTorch checkpoint ({first_line(e, 100)})") from None
    size = path.stat().st_size
    if declared > size:
        raise UserError(
            f"{path}: its records declare {declared >> 20} MiB in a file of {size >> 20} MiB (torch stores them "
            "uncompressed); not a checkpoint torch wrote"
        )


def _oversized(value, name: str = "kwargs") -> str | None:
    """The first kwarg past NET_INT_MAX or NET_LIST_MAX, as `name=value`; None if all are within."""
    if isinstance(value, dict):
        return next((bad for k, v in value.items() if (bad := _oversized(v, str(k)))), None)
    if isinstance(value, (list, tuple)):
        if len(value) > NET_LIST_MAX:
            return f"{name} (a list of {len(value)})"
        return next((bad for v in value if (bad := _oversized(v, name))), None)
    if isinstance(value, int) and not isinstance(value, bool) and value > NET_INT_MAX:
        return f"{name}={value}"
    return None


def _check_network_size(path: Path, net: dict, method) -> None:
    """The network the kwargs describe, bounded and matched against the file's weights before it is
    built (see NET_INT_MAX). A class that is not `method`'s acting network is left for the callers
    (`load_policy`, the export), which name it before they build anything."""
    if not isinstance(net, dict):
        raise UserError(f"{path}: damaged checkpoint (its network is a {type(net).__name__}, not a dict); retrain it")
    kwargs, state = net.get("kwargs"), net.get("state_dict")
    bad = _oversized(kwargs)
    if bad:
        raise UserError(
            f"{path}: network {bad} is past st2orl's bound on a network ({NET_INT_MAX} for a width, depth or "
            f"count, {NET_LIST_MAX} layers); not a checkpoint st2orl wrote"
        )
    if method is None or net.get("class") != method.network or not isinstance(kwargs, dict):
        return
    if not isinstance(state, dict):
        raise UserError(f"{path}: damaged checkpoint (its network holds no state_dict); retrain it")
    try:
        with torch.device("meta"):  # shapes only: nothing is allocated
            meta = nets.build(net)
    except (TypeError, ValueError, KeyError, RuntimeError, AssertionError, ArithmeticError) as e:
        raise UserError(f"{path}: damaged checkpoint ({first_line(e)}); retrain it") from None
    elements = sum(t.numel() for t in (*meta.parameters(), *meta.buffers()))
    if elements > NET_ELEMENTS_MAX:
        raise UserError(
            f"{path}: its network kwargs build {elements:,} numbers, past st2orl's bound of {NET_ELEMENTS_MAX:,}; "
            "not a checkpoint st2orl wrote"
        )
    built = {k: tuple(v.shape) for k, v in meta.state_dict().items()}
    saved = {k: tuple(v.shape) if torch.is_tensor(v) else None for k, v in state.items()}
    if built != saved:
        key = next(k for k in sorted(set(built) | set(saved)) if built.get(k) != saved.get(k))
        raise UserError(
            f"{path}: damaged checkpoint (its network kwargs build {key} as {built.get(key)}, its weights hold "
            f"{saved.get(key)}); retrain it"
        )


def check_matches(ckpt: dict, cfg: CrowdConfig, path, reads_humans: int | None = None) -> None:
    """The world must be the one the policy was trained for. Time limit, visibility and the number of
    humans may differ, unless `reads_humans` says the network reads exactly that many."""
    trained = ckpt["env_config"]
    for name in MATCHING_FIELDS:
        if trained.get(name) != getattr(cfg, name):
            raise UserError(
                f"--policy {path}: trained with {name} {trained.get(name)!r}, but this run has "
                f"{getattr(cfg, name)!r}; pick the matching --scenario or checkpoint"
            )
    if reads_humans is not None and reads_humans != cfg.human_num:
        raise UserError(
            f"--policy {path}: reads exactly {reads_humans} humans, but this run shows it {cfg.human_num}; "
            f"give --humans {reads_humans}, or --nearest {reads_humans} among more "
            "(a set-based policy, such as st2orl or sarl, reads any number)"
        )


def mlp_humans(ckpt: dict) -> int | None:
    """The humans an MLP encoder reads (their rows side by side in one input); None for the set-based
    networks (ST2, the value networks, DS-RNN), whose weights are shared over the humans."""
    kwargs = ckpt["network"].get("kwargs")
    encoder = kwargs.get("encoder") if isinstance(kwargs, dict) else None
    return encoder.get("n_humans") if isinstance(encoder, dict) and encoder.get("kind") == "mlp" else None


def load_policy(path, cfg: CrowdConfig, device: str = "cpu", lookahead: str = "cv"):
    """The checkpoint's policy: an actor (offline methods), a value lookahead (CADRL, LSTM-RL, SARL)
    or a recurrent actor (DS-RNN)."""
    ckpt = read_checkpoint(path)
    net, method = ckpt["network"], METHODS.get(ckpt["algo"])
    if method is None or net.get("class") != method.network:
        want = f"{method.network} for {method.name}" if method else f"one of the methods {', '.join(METHODS)}"
        raise UserError(f"{path}: holds a {net.get('class')!r} for {ckpt['algo']!r}, not an acting network ({want})")
    try:
        actor = nets.build(net)
        actor.load_state_dict(net["state_dict"])
        if method.acting == ACTOR:
            spec = ObsSpec.from_dict(ckpt["obs_spec"])
            mean, scale = ckpt["norm"]["mean"].numpy(), ckpt["norm"]["scale"].numpy()
            if mean.shape != (JOINT_DIM,) or scale.shape != (JOINT_DIM,):
                raise ValueError(f"normalisation of shape {mean.shape}, expected ({JOINT_DIM},)")
        elif method.acting == VALUE:
            gamma = float(ckpt["value_rl"]["gamma"])
    except (TypeError, RuntimeError, KeyError, ValueError) as e:
        raise UserError(f"{path}: damaged checkpoint ({first_line(e)}); retrain it") from None
    check_matches(ckpt, cfg, path, mlp_humans(ckpt))  # a sound network, then: does it fit this world?
    if method.acting == RECURRENT:
        actor.human_num = cfg.human_num  # weights shared over the humans: only the hidden state counts them
        policy = RecurrentPolicy(actor, name=ckpt["algo"], train_transitions=ckpt["train_transitions"])
    elif method.acting == VALUE:
        policy = ValuePolicy(
            actor, cfg, lookahead, name=ckpt["algo"], train_transitions=ckpt["train_transitions"], gamma=gamma
        )
    else:
        policy = LearnedPolicy(
            actor,
            spec,
            mean,
            scale,
            name=sensor_name(ckpt["algo"], ckpt.get("sensor")),  # trained on what a sensor showed
            train_transitions=ckpt["train_transitions"],
            device=device,
        )
    policy.trained_humans = ckpt["env_config"].get("human_num")
    policy.trained_sensor = ckpt.get("sensor")
    return policy
