"""`st2orl train --algo cadrl|lstm_rl|sarl`: ORCA imitation, then epsilon-greedy RL in the 2D world
(`policy.algos.value_rl` holds the memory and the updates), in one `Run`."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from policy.agents.checkpoint import save_checkpoint
from policy.agents.orca import OrcaPolicy
from policy.algos.value_rl import ValueRL, ValueRLConfig
from policy.crowd.config import CrowdConfig, train_seed
from policy.crowd.reward import COLLISION, SUCCESS
from policy.crowd.world import CrowdWorld
from policy.runner.rollout import evaluate, run_episodes
from policy.training.run import Run, online_run
from policy.util.progress import progress_bar

RESUME_VERSION = 1  # its state may lack "pending" (a cut-short validation): the Run reads that as none


def train_value(
    cfg: ValueRLConfig, env: CrowdConfig, out, resume: bool = False, force: bool = False, progress: bool = True
) -> Path:
    """Imitation then RL in `out`: log.jsonl, policy.pt (best validation success), resume.pt."""
    # What a resumed run must share; --episodes may grow, so a rising curve can be extended.
    run = online_run(
        out,
        cfg,
        env,
        key="value_rl",
        budget=("rl_episodes", "episode", "--episodes"),
        counters={"il_done": False, "episode": 0, "transitions": 0},
        version=RESUME_VERSION,
        resume=resume,
        force=force,
    )
    with run:
        return _train(cfg, env, run, progress)


def _train(cfg: ValueRLConfig, env: CrowdConfig, run: Run, progress: bool) -> Path:
    policy_file, s = run.out / "policy.pt", run.state
    algo = ValueRL(cfg, env)
    rng = np.random.default_rng(cfg.seed)
    if run.saved:
        if s["il_done"]:
            algo.set_lr(cfg.rl_lr)
        algo.load_state_dict(run.saved["value_rl"])
        rng.bit_generator.state = run.saved["rng"]

    def keep() -> None:
        save_checkpoint(
            policy_file,
            algo=cfg.algo,
            actor=algo.net,
            cfg=env,
            train_transitions=s["transitions"],
            extra={"value_rl": asdict(cfg), "episode": s["episode"], "val_success": s["best"]},
        )

    run.start(
        parts=lambda: {"value_rl": algo.state_dict(), "rng": rng.bit_generator.state},
        # about 20 s: a bar
        measure=lambda stop: evaluate(
            algo.policy(cfg.lookahead), env, cfg.eval_cases, phase="val", progress=progress, stop=stop
        ),
        keep=keep,
        tail=lambda: {"memory": algo.memory.size},
    )

    def seeds(first: int, n: int) -> list[int]:
        """Training episodes first..first+n-1: demonstrations first, then RL; never a val or test case."""
        return [train_seed(cfg.seed, first + i) for i in range(n)]

    if not s["il_done"]:
        _imitate(algo, cfg, env, run, seeds, rng, progress)
        algo.target.load_state_dict(algo.net.state_dict())
        algo.set_lr(cfg.rl_lr)
        s["il_done"] = True
        run.validate({"phase": "il", "episode": s["episode"], "transitions": s["transitions"]})
    _reinforce(algo, cfg, env, run, seeds, rng, progress)
    return policy_file


def _imitate(algo: ValueRL, cfg: ValueRLConfig, env: CrowdConfig, run: Run, seeds, rng, progress: bool) -> None:
    """Demonstrations and the value fit, never saved half-way: a signal here stops at once and the
    run starts again from the beginning."""
    demo = OrcaPolicy(env, cfg.il_safety_space)
    worlds = [CrowdWorld(env) for _ in range(demo.lockstep)]
    s, hit = run.state, lambda: run.ctrl_c.hit
    try:
        for first in progress_bar(
            range(0, cfg.il_episodes, len(worlds)), desc=f"{cfg.algo} demos", disable=not progress, leave=False
        ):
            n = min(len(worlds), cfg.il_episodes - first)
            eps = run_episodes(worlds[:n], demo, seeds(first, n), record=True, stop=hit)
            s["transitions"] += sum(ep.steps for ep in eps)
            algo.store(eps, imitation=True)
        size, bs = algo.memory.size, cfg.batch_size
        for _ in progress_bar(range(cfg.il_epochs), desc=f"{cfg.algo} imitation", disable=not progress, leave=False):
            run.ctrl_c.check()
            perm = torch.from_numpy(rng.permutation(size))
            losses = []
            for i in range(0, size, bs):  # an epoch of 3,000 demonstrations is 1,500 updates (30 s): check each
                run.ctrl_c.check()
                losses.append(algo.update(perm[i : i + bs]))
    except KeyboardInterrupt:
        raise KeyboardInterrupt(
            "stopped during imitation, before the first checkpoint: run the same command again"
        ) from None
    s["log"].append(
        {
            "phase": "il_fit",
            "epochs": cfg.il_epochs,
            "memory": size,
            "loss": float(np.mean(losses)),
            "transitions": s["transitions"],
        }
    )


def _reinforce(algo: ValueRL, cfg: ValueRLConfig, env: CrowdConfig, run: Run, seeds, rng, progress: bool) -> None:
    """Chunks of `lockstep` episodes, each followed by its `train_batches` updates per episode. A signal is
    taken between two steps of the episodes (the chunk is then replayed whole) or between two updates
    (the state counts those still due), so a stop never waits for a whole chunk (1,000 updates: 20 s)."""
    worlds = [CrowdWorld(env) for _ in range(cfg.lockstep)]
    s, hit = run.state, lambda: run.ctrl_c.hit
    for key, empty in (("updates_due", 0), ("recent", []), ("losses", [])):  # since the last log row
        s.setdefault(key, empty)  # a resume file of an earlier version: saved between chunks, after a log row
    recent, losses = s["recent"], s["losses"]
    with run.progress(cfg.rl_episodes, s["episode"], f"train {cfg.algo} {env.scenario}", "ep", progress) as bar:
        while s["episode"] < cfg.rl_episodes or s["updates_due"]:
            if not s["updates_due"]:
                run.check_stop(f"RL episode {s['episode']}")
                ep0 = s["episode"]
                # A chunk never crosses a target copy or a validation point.
                n = min(
                    cfg.lockstep,
                    cfg.rl_episodes - ep0,
                    cfg.target_update - ep0 % cfg.target_update,
                    cfg.eval_every - ep0 % cfg.eval_every,
                )
                policy = algo.policy(cfg.lookahead, cfg.epsilon(ep0), rng)
                before = rng.bit_generator.state
                try:
                    eps = run_episodes(worlds[:n], policy, seeds(cfg.il_episodes + ep0, n), record=True, stop=hit)
                except KeyboardInterrupt:
                    rng.bit_generator.state = before  # its exploration draws undone: --resume replays the chunk
                    run.check_stop(f"RL episode {ep0}")
                    raise
                s["transitions"] += sum(ep.steps for ep in eps)
                algo.store(eps, imitation=False)
                recent += [e.event for e in eps]
                s["episode"], s["chunk"], s["updates_due"] = ep0 + n, n, cfg.train_batches * n
                bar.update(n)
            while s["updates_due"]:
                run.check_stop(f"RL episode {s['episode']}, {s['updates_due']} updates due")
                losses.append(algo.update(torch.from_numpy(rng.integers(0, algo.memory.size, cfg.batch_size))))
                s["updates_due"] -= 1
            n = s["chunk"]
            ep0 = s["episode"] - n
            if s["episode"] % cfg.target_update == 0:
                algo.target.load_state_dict(algo.net.state_dict())
            if s["episode"] % 100 < n:
                run.log(
                    {
                        "phase": "rl",
                        "episode": s["episode"],
                        "transitions": s["transitions"],
                        "epsilon": round(cfg.epsilon(ep0), 4),
                        "loss": float(np.mean(losses)),
                        "train_success": recent.count(SUCCESS) / len(recent),
                        "train_collision": recent.count(COLLISION) / len(recent),
                    }
                )
                recent.clear()
                losses.clear()
            if s["episode"] % cfg.eval_every == 0 or s["episode"] == cfg.rl_episodes:
                row = run.validate({"phase": "rl", "episode": s["episode"], "transitions": s["transitions"]})
                bar.set_postfix_str(f"val success {row['val_success']:.0%}")
            else:
                run.autosave()
