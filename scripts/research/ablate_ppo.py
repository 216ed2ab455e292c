"""A DS-RNN/PPO ablation run, selected on validation cases like any training run:

    python scripts/research/ablate_ppo.py OUT SCENARIO ENV_STEPS [FIELD=VALUE ...]

FIELD is a PPOConfig field (reward=dsrnn, lr=1e-4, ...). docs/learning_notes.md §6 lists the runs.
"""

import sys
from dataclasses import fields

import torch

from policy.algos.ppo import PPOConfig
from policy.crowd.config import CrowdConfig
from policy.training.ppo import train_ppo


def main():
    out, scenario, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
    types = {f.name: f.type for f in fields(PPOConfig)}
    changes = {}
    for arg in sys.argv[4:]:
        key, value = arg.split("=", 1)
        changes[key] = {"float": float, "int": int}.get(types[key], str)(value)
    torch.set_num_threads(1)
    train_ppo(PPOConfig(env_steps=steps, **changes), CrowdConfig(scenario=scenario), out, force=True, progress=False)


if __name__ == "__main__":
    main()
