"""`make_policy`: the one way a command turns `--policy` (orca, a shipped name, a checkpoint or an
ONNX export) into a batched `Policy` (`policy.agents.base`), checked against the world it acts in."""

from __future__ import annotations

from pathlib import Path

from policy.agents.base import Policy
from policy.agents.methods import SHIPPED, base_method
from policy.agents.nearest import NearestHumans
from policy.agents.orca import OrcaPolicy
from policy.crowd.config import CrowdConfig
from policy.util.errors import UserError

SHIPPED_DIR = Path(__file__).resolve().parents[1] / "checkpoints"  # policy/checkpoints


def policy_scenario(spec: str) -> str | None:
    """The scenario a checkpoint path was trained on (None for ORCA and shipped names), so that
    `--scenario` can default to it."""
    if spec == "orca" or spec in SHIPPED or not Path(spec).is_file():
        return None  # make_policy names the problem
    if Path(spec).suffix == ".onnx":
        from policy.agents.onnx import onnx_scenario  # onnxruntime: an optional extra

        return onnx_scenario(Path(spec))
    from policy.agents.checkpoint import read_checkpoint  # torch: ORCA's users (collect) never load it

    return read_checkpoint(spec)["env_config"]["scenario"]


def make_policy(
    spec: str,
    cfg: CrowdConfig,
    safety_space: float = 0.2,
    device: str = "cpu",
    lookahead: str = "cv",
    nearest: int | None = None,
) -> Policy:
    """`orca`, a shipped name (policy/checkpoints/NAME_SCENARIO.pt) or a checkpoint path, checked
    against the world it will act in. `lookahead` is how a value network (CADRL, LSTM-RL, SARL)
    predicts the humans; `nearest` K shows it only the K humans nearest the robot."""
    if nearest is not None:
        if nearest < 1:
            raise UserError(f"--nearest: at least 1 human, got {nearest}")
        cfg = cfg.replace(human_num=min(cfg.human_num, nearest))  # the crowd it perceives, checked below
    if spec == "orca":
        policy = OrcaPolicy(cfg, safety_space)
    elif Path(spec).suffix == ".onnx":
        from policy.agents.onnx import load_onnx_policy  # onnxruntime: an optional extra

        policy = load_onnx_policy(Path(spec), cfg, lookahead)
    else:
        from policy.agents.checkpoint import load_policy  # torch: ORCA's users (collect) never load it

        policy = load_policy(checkpoint_path(spec, cfg.scenario), cfg, device, lookahead)
    return policy if nearest is None else NearestHumans(policy, nearest)


def checkpoint_path(spec: str, scenario: str) -> Path:
    """The checkpoint file of a shipped name (for `scenario`) or of a path."""
    if spec in SHIPPED:
        path = SHIPPED_DIR / f"{spec}_{scenario}.pt"
        if not path.is_file():
            algo = base_method(spec)
            raise UserError(
                f"--policy {spec}: no shipped checkpoint for scenario {scenario} ({path}); "
                f"train one with `st2orl train --algo {algo}{' --perceived' if algo != spec else ''}` "
                "and pass its path"
            )
        return path
    if Path(spec).suffix == ".pt" or Path(spec).exists():
        if not Path(spec).exists():
            raise UserError(f"--policy {spec}: no such checkpoint file")
        return Path(spec)  # read_checkpoint names a folder or a foreign file
    raise UserError(
        f"--policy: unknown {spec!r}; give orca, one of {', '.join(SHIPPED)}, "
        "a checkpoint path (.pt) or an exported policy (.onnx)"
    )
