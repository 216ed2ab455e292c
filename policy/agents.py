"""Robot policies behind one batched interface (`policy.base.Policy`), so every world and every command
runs any of them: ORCA, the noisy behaviour policy, and `make_policy`, which picks a shipped or saved
one. Reaction methods (ORCA) and value lookaheads read the state, offline-learned actors the stack.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from policy.base import Policy
from policy.crowd.config import CrowdConfig
from policy.crowd.orca import RobotORCA
from policy.crowd.state import CrowdState
from policy.errors import UserError
from policy.methods import SENSOR_SUFFIX, SHIPPED


class OrcaPolicy(Policy):
    """CrowdNav's ORCA robot with a safety space (the paper uses 0.2, as in its dataset)."""

    name = "orca"
    uses_obs = False
    lockstep = 16  # RVO2 answers row by row; a few worlds at a time keep them in cache (500: 25% slower)

    def __init__(self, cfg: CrowdConfig, safety_space: float = 0.2):
        self.cfg, self.safety_space = cfg, safety_space
        # RVO2 gets every agent's position and velocity on each call, so one simulator serves all rows.
        self._orca = RobotORCA(cfg, np.full(cfg.human_num, cfg.radius), safety_space)

    def act(self, state: CrowdState, obs=None) -> np.ndarray:
        out = np.empty((len(state.robot), 2))
        for i, (r, h) in enumerate(zip(state.robot.tolist(), state.humans.tolist())):
            out[i] = self._orca.act(r[0:2], r[2:4], r[5:7], [q[0:2] for q in h], [q[2:4] for q in h])
        return out


class NoisyPolicy(Policy):
    """Algorithm 1's behaviour policy: the wrapped action plus N(0, std) on each component.

    Each row (episode) draws from its own generator, so an episode's noise does not depend on
    which other episodes share its batch. The world clips the norm to v_pref, so the executed
    (stored) action is the clipped one.
    """

    def __init__(self, policy: Policy, std: float, rngs: list[np.random.Generator]):
        if not (np.isfinite(std) and std >= 0):
            raise UserError(f"noise std: must be >= 0, got {std!r}")
        self.policy, self.std, self.rngs = policy, std, list(rngs)
        self.name, self.uses_obs = f"{policy.name}+noise", policy.uses_obs
        self.train_transitions, self.lockstep = policy.train_transitions, policy.lockstep

    def reset(self, n: int) -> None:
        if n != len(self.rngs):
            raise ValueError(f"NoisyPolicy has {len(self.rngs)} generators, reset asked for {n} episodes")
        self.policy.reset(n)

    def keep(self, mask: np.ndarray) -> None:
        self.rngs = [g for g, k in zip(self.rngs, mask) if k]
        self.policy.keep(mask)

    def act(self, state: CrowdState, obs) -> np.ndarray:
        a = self.policy.act(state, obs)
        return a + np.array([g.normal(0.0, self.std, 2) for g in self.rngs])


SHIPPED_DIR = Path(__file__).with_name("checkpoints")


def policy_scenario(spec: str) -> str | None:
    """The scenario a checkpoint path was trained on (None for ORCA and shipped names), so that
    `--scenario` can default to it."""
    if spec == "orca" or spec in SHIPPED or not Path(spec).is_file():
        return None  # make_policy names the problem
    if Path(spec).suffix == ".onnx":
        from policy.onnx_policy import onnx_scenario  # onnxruntime: an optional extra

        return onnx_scenario(Path(spec))
    from policy.checkpoint import read_checkpoint  # torch: ORCA's users (collect) never load it

    return read_checkpoint(spec)["env_config"]["scenario"]


def make_policy(
    spec: str, cfg: CrowdConfig, safety_space: float = 0.2, device: str = "cpu", lookahead: str = "cv"
) -> Policy:
    """`orca`, a shipped name (policy/checkpoints/NAME_SCENARIO.pt) or a checkpoint path, checked
    against the world it will act in. `lookahead` is how a value network (CADRL, LSTM-RL, SARL)
    predicts the humans."""
    if spec == "orca":
        return OrcaPolicy(cfg, safety_space)
    if Path(spec).suffix == ".onnx":
        from policy.onnx_policy import load_onnx_policy  # onnxruntime: an optional extra

        return load_onnx_policy(Path(spec), cfg, lookahead)
    from policy.checkpoint import load_policy  # torch: ORCA's users (collect) never load it

    return load_policy(checkpoint_path(spec, cfg.scenario), cfg, device, lookahead)


def checkpoint_path(spec: str, scenario: str) -> Path:
    """The checkpoint file of a shipped name (for `scenario`) or of a path."""
    if spec in SHIPPED:
        path = SHIPPED_DIR / f"{spec}_{scenario}.pt"
        if not path.is_file():
            algo = spec.removesuffix(SENSOR_SUFFIX)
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
