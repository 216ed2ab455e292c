"""Training speed (python scripts/bench/bench_train.py [--threads 1] [--part NAME], NAME one of the parts below or all).

Profile: torch.profiler's top operators over 20 ST2-ORL updates (where the time goes).

Roofline: the ST2-ORL update's GEMM FLOPs against this thread's fp32 GEMM peak, and the updates/s that
its GEMMs alone allow (the ceiling of any speed-up that keeps the paper's networks in fp32).

Shared: ST2-ORL updates/s at the thread rule's default and at a thread per core, idle and beside a
CPU-bound process (the rule's target: >= 0.8x the idle rate with the other core busy).

Offline: for each of st2orl, iql and bc on both scenarios, updates/s of the real learner
(`policy.training.offline.make_learner`) at batch 128 on random batches of the dataset's shapes, and, in the
same run, the same IQL update with every ST2 encoder replaced by a naive eager ST2 on
nn.MultiheadAttention (scripts/bench/bench_nets.py's NaiveST2), with the ratio; then the batch-1 acting latency.

Online (cadrl, lstm_rl, sarl): value updates/s (batch 100), the lookahead's latency per lock-step
step for 10 worlds (81 actions each, one batched forward) against the same lookahead as a loop over
rows and actions (one batch-1 forward each, as CrowdNav's predict), and RL episodes/s with the
query_env lookahead at epsilon 0.3, updates excluded.

PPO (dsrnn): the 16 lock-step worlds' steps/s alone, then real rollouts and updates: collection
steps/s (worlds + batched DS-RNN forward + sampling), seconds per update (5 epochs x 2 minibatches
of 30-step sequences), and the minutes a 1 M-step run takes, at our sizes and the authors'.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np
import torch
from bench_nets import NaiveST2, broadcast_attend  # a sibling, as above

from policy.agents.features import ObsSpec
from policy.algos.iql import expectile_loss
from policy.crowd.config import CrowdConfig
from policy.nets import (
    keep_freed_memory,
    st2,
)
from policy.training.offline import TrainConfig, make_learner


def batch(h: int, frames: int, n: int = 128) -> dict:
    x = torch.randn(n, frames, h, 13)
    return {
        "x": x,
        "robot": x[:, -1, 0, :6],
        "a": torch.randn(n, 2),
        "rew": torch.randn(n),
        "done": torch.zeros(n),
        "x2": x.clone(),
        "robot2": x[:, -1, 0, :6].clone(),
    }


class PreviousIQL:
    """The IQL update as it was before the fast path (main at fa3d399), on the same networks: three
    Adams stepped one tensor at a time, three backward passes, a Polyak loop per tensor, and the
    attention broadcast over all (query, key) pairs with autograd's backward."""

    def __init__(self, learner):
        self.cfg, self.gamma, self.actor, self.q, self.q_target, self.v = (
            learner.cfg,
            learner.gamma,
            learner.actor,
            learner.q,
            learner.q_target,
            learner.v,
        )
        self.opts = [
            torch.optim.Adam(n.parameters(), lr=learner.cfg.lr, foreach=False) for n in (self.v, self.q, self.actor)
        ]

    def update(self, b: dict) -> None:
        st2.attend = broadcast_attend  # interleaved timing: each update picks its attention
        try:
            self._update(b)
        finally:
            st2.attend = ATTEND

    def _update(self, b: dict) -> None:
        cfg, (v_opt, q_opt, actor_opt) = self.cfg, self.opts
        x, r, a = b["x"], b["robot"], b["a"]
        with torch.no_grad():
            q_t = torch.min(*self.q_target(x, r, a))
            target = b["rew"] + (1.0 - b["done"]) * self.gamma * self.v(b["x2"], b["robot2"])
        adv = q_t - self.v(x, r)
        v_opt.zero_grad(set_to_none=True)
        expectile_loss(adv, cfg.tau).backward()
        v_opt.step()
        q1, q2 = self.q(x, r, a)
        q_opt.zero_grad(set_to_none=True)
        (0.5 * ((q1 - target).square().mean() + (q2 - target).square().mean())).backward()
        q_opt.step()
        with torch.no_grad():
            for p, pt in zip(self.q.parameters(), self.q_target.parameters()):
                pt.lerp_(p, cfg.polyak)
        weight = torch.exp(cfg.beta * adv.detach()).clamp(max=cfg.exp_clip)
        actor_opt.zero_grad(set_to_none=True)
        (-(weight * self.actor.log_prob(x, r, a)).mean()).backward()
        actor_opt.step()


class PreviousBC:
    """BC as it was: Adam one tensor at a time, broadcast attention."""

    def __init__(self, learner):
        self.actor = learner.actor
        self.opt = torch.optim.Adam(self.actor.parameters(), lr=learner.cfg.lr, foreach=False)

    def update(self, b: dict) -> None:
        st2.attend = broadcast_attend
        try:
            loss = -self.actor.log_prob(b["x"], b["robot"], b["a"]).mean()
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
        finally:
            st2.attend = ATTEND


ATTEND = st2.attend


def rates(learners: list, b: dict, seconds: float, rounds: int = 5) -> list[float]:
    """updates/s of each learner, interleaved in `rounds` so that all see the same load."""
    for learner in learners:
        for _ in range(3):
            learner.update(b)
    counts, spent = [0] * len(learners), [0.0] * len(learners)
    for _ in range(rounds):
        for i, learner in enumerate(learners):
            t0 = time.perf_counter()
            while time.perf_counter() - t0 < seconds / rounds:
                learner.update(b)
                counts[i] += 1
            spent[i] += time.perf_counter() - t0
    return [c / t for c, t in zip(counts, spent)]


def naive(learner):
    """The same learner with each network's ST2 encoder swapped for the naive one."""
    for net in (learner.actor, learner.v, learner.q.q1, learner.q.q2, learner.q_target.q1, learner.q_target.q2):
        net.encoder = NaiveST2()
    return learner


def per_action_loop(net, state, nxt, actions, cfg, gamma_bar):
    """The lookahead row by row and action by action, one batch-1 forward each."""
    from policy.agents.lookahead import lookahead, q_values
    from policy.crowd.state import CrowdState

    best = []
    for i in range(len(state.robot)):
        row = CrowdState(state.robot[i : i + 1], state.humans[i : i + 1])
        q = [
            q_values(net, *lookahead(row, nxt[i : i + 1], actions[k : k + 1], cfg)[:3], gamma_bar).item()
            for k in range(len(actions))
        ]
        best.append(int(np.argmax(q)))
    return best


def online(seconds: float):
    from policy.agents.lookahead import ValuePolicy, action_set, constant_velocity, lookahead, q_values
    from policy.algos.value_rl import ValueRL, ValueRLConfig
    from policy.crowd.config import CrowdConfig, case_seed
    from policy.crowd.world import CrowdWorld
    from policy.runner.rollout import batch_states, run_episodes

    print(
        f"{'algo':<8} {'scenario':<8} {'updates/s':>9} {'lookahead ms':>12} {'per-action loop ms':>18} "
        f"{'ratio':>6} {'RL ep/s':>8}"
    )
    for scenario in ("simple", "complex"):
        cfg = CrowdConfig(scenario=scenario)
        worlds = [CrowdWorld(cfg) for _ in range(10)]
        for w, i in zip(worlds, range(10)):
            w.reset(case_seed("val", i))
            for _ in range(8):
                w.step((0.0, 0.8))
        state = batch_states([w.state() for w in worlds])
        nxt = constant_velocity(state.humans, cfg.dt)
        actions = action_set(cfg.v_pref)
        for algo in ("cadrl", "lstm_rl", "sarl"):
            trainer = ValueRL(ValueRLConfig(algo=algo, capacity=10_000), cfg)
            trainer.memory.push(np.random.default_rng(0).normal(size=(10_000, cfg.human_num, 13)), np.zeros(10_000))
            rng = np.random.default_rng(0)
            n, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < seconds:
                trainer.update(torch.from_numpy(rng.integers(0, 10_000, 100)))
                n += 1
            updates = n / (time.perf_counter() - t0)
            net, gb = trainer.net.eval(), 0.9**0.25
            with torch.inference_mode():
                reps, t0 = 0, time.perf_counter()
                while time.perf_counter() - t0 < seconds / 2:
                    fast = q_values(net, *lookahead(state, nxt, actions, cfg)[:3], gb).argmax(1).tolist()
                    reps += 1
                batched = (time.perf_counter() - t0) / reps
                t0 = time.perf_counter()
                slow = per_action_loop(net, state, nxt, actions, cfg, gb)
                loop = time.perf_counter() - t0
            assert fast == slow, "batched and per-action lookahead disagree"
            policy = ValuePolicy(net, cfg, "query_env", epsilon=0.3, rng=np.random.default_rng(0))
            done, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < seconds:
                run_episodes(worlds, policy, [case_seed("train", done + i) for i in range(10)])
                done += 10
            eps = done / (time.perf_counter() - t0)
            print(
                f"{algo:<8} {scenario:<8} {updates:>9.0f} {batched * 1e3:>12.2f} {loop * 1e3:>18.1f} "
                f"{loop / batched:>5.0f}x {eps:>8.1f}",
                flush=True,
            )


def ppo(seconds: float):
    """DS-RNN + PPO: collection steps/s (the world alone beside it), update time, minutes per 1 M
    steps, at our sizes and the authors' (edge RNN 256, output 256)."""
    from policy.algos.ppo import PPO, PPOConfig
    from policy.crowd.config import CrowdConfig

    print(
        f"{'dsrnn sizes':<16} {'scenario':<8} {'world steps/s':>13} {'collect steps/s':>15} "
        f"{'update s':>8} {'min per 1M':>10}"
    )
    for scenario in ("simple", "complex"):
        cfg = CrowdConfig(scenario=scenario)
        for label, net in (("ours (128/128)", {}), ("authors' (256)", dict(edge_rnn=256, output=256))):
            algo = PPO(PPOConfig(net=net), cfg)
            steps, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < seconds / 2:  # the worlds alone, the same lock-step loop
                algo.envs.step(np.tile([0.0, 0.5], (algo.cfg.n_envs, 1)))
                steps += algo.cfg.n_envs
            world = steps / (time.perf_counter() - t0)
            collect = update = 0.0
            rollouts = 0
            while collect + update < seconds:
                t0 = time.perf_counter()
                buf = algo.rollout()
                t1 = time.perf_counter()
                algo.update(buf)
                collect, update, rollouts = collect + t1 - t0, update + time.perf_counter() - t1, rollouts + 1
            per_rollout = algo.cfg.n_envs * algo.cfg.n_steps
            print(
                f"{label:<16} {scenario:<8} {world:>13.0f} {rollouts * per_rollout / collect:>15.0f} "
                f"{update / rollouts:>8.3f} {(collect + update) / rollouts / per_rollout * 1e6 / 60:>10.1f}",
                flush=True,
            )


BUSY = """
import torch
torch.set_num_threads(1)
a = torch.randn(384, 384)
while True:
    a = torch.tanh(a @ a / 20)
"""


def shared(seconds: float) -> None:
    """ST2-ORL updates/s (simple shapes) at the thread rule's default (policy.util.threads) and at torch's
    own default (a thread per core), on an idle machine and with a CPU-bound process on another core."""
    import os
    import subprocess

    from policy.util.threads import usable_cores, use_threads

    default = use_threads(None)
    cfg = TrainConfig(algo="st2orl")
    torch.manual_seed(0)
    learner, b = make_learner(cfg, CrowdConfig(human_num=6)), batch(6, 3)
    print(
        f"shared machine: ST2-ORL simple updates/s, {usable_cores()} cores; a busy process = a 1-thread "
        "torch matmul loop"
    )
    rows = {}
    for busy in (False, True):
        p = subprocess.Popen([sys.executable, "-c", BUSY], env={**os.environ, "OMP_NUM_THREADS": "1"}) if busy else None
        try:
            time.sleep(1.0 if busy else 0)
            for threads in (default, usable_cores()):
                torch.set_num_threads(threads)
                rows[busy, threads] = rates([learner], b, seconds)[0]
        finally:
            if p:
                p.kill()
                p.wait()
    torch.set_num_threads(default)
    idle = rows[False, default]
    for (busy, threads), r in rows.items():
        label = "default" if threads == default else "a thread per core (torch's own default)"
        print(
            f"  {'busy' if busy else 'idle'} machine, {threads} thread(s) [{label}]: {r:.1f} updates/s "
            f"({r / idle:.2f}x the idle default)",
            flush=True,
        )


def warm_st2orl(humans: int):
    """An ST2-ORL learner at `humans` humans and a random batch of its shapes, 5 updates in."""
    torch.manual_seed(0)
    learner, b = make_learner(TrainConfig(algo="st2orl"), CrowdConfig(human_num=humans)), batch(humans, 3)
    for _ in range(5):
        learner.update(b)
    return learner, b


def profile(updates: int = 20) -> None:
    """Where an ST2-ORL update's time goes (simple's shapes): torch.profiler's top operators."""
    from torch.profiler import profile as torch_profile

    learner, b = warm_st2orl(6)
    with torch_profile() as prof:
        for _ in range(updates):
            learner.update(b)
    print(f"ST2-ORL update, simple shapes, {updates} updates under the profiler (ms are totals over them)")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=20))


def roofline(updates: int = 20) -> None:
    """What the ST2-ORL target asks of this CPU: the update's GEMM FLOPs (torch's flop counter), this
    thread's fp32 GEMM peak (a 1024^3 matmul), the update's own GEMMs' time (the profiler's self time of
    mm/addmm), and the updates/s each bound allows if everything else took no time."""
    from torch.profiler import profile as torch_profile
    from torch.utils.flop_counter import FlopCounterMode

    big = torch.randn(1024, 1024)
    big @ big
    t0, n = time.perf_counter(), 0
    while time.perf_counter() - t0 < 2.0:
        big @ big
        n += 1
    peak = 2 * 1024**3 * n / (time.perf_counter() - t0)
    print(f"fp32 GEMM peak, one thread (1024^3 matmul): {peak / 1e9:.0f} GFLOP/s")
    for scenario, h in (("simple", 6), ("complex", 9)):
        learner, b = warm_st2orl(h)
        with FlopCounterMode(display=False) as counter:
            learner.update(b)
        flops = counter.get_total_flops()
        t0 = time.perf_counter()
        for _ in range(updates):
            learner.update(b)
        step = (time.perf_counter() - t0) / updates
        with torch_profile() as prof:
            for _ in range(updates):
                learner.update(b)
        gemm = sum(e.self_cpu_time_total for e in prof.key_averages() if e.key in ("aten::mm", "aten::addmm"))
        gemm = gemm / 1e6 / updates
        print(
            f"{scenario}: {flops / 1e9:.2f} GFLOP of GEMMs per update; update {1e3 * step:.1f} ms "
            f"({1 / step:.1f}/s), of which GEMMs {1e3 * gemm:.1f} ms ({flops / gemm / 1e9:.0f} GFLOP/s); "
            f"GEMMs alone allow {1 / gemm:.0f} updates/s, GEMMs at the peak {peak / flops:.0f}/s"
        )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument(
        "--part", choices=("offline", "shared", "profile", "roofline", "online", "ppo", "all"), default="all"
    )
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    keep_freed_memory()
    print(
        f"machine: {platform.processor() or platform.machine()}, torch {torch.__version__}, "
        f"{args.threads} thread(s), {args.seconds:g} s per row"
    )
    if args.part in ("ppo", "all"):
        ppo(args.seconds)
    if args.part in ("online", "all"):
        online(args.seconds)
    if args.part == "profile":
        return profile()
    if args.part == "roofline":
        return roofline()
    if args.part in ("shared", "all"):
        shared(args.seconds)
    if args.part in ("online", "ppo", "shared"):
        return
    print(
        "offline learners, batch 128, updates/s: this package, the previous update (fa3d399) on the same "
        "networks, and for st2orl a naive nn.MultiheadAttention ST2 under the previous update"
    )
    print(f"{'algo':<8} {'scenario':<8} {'now':>8} {'previous':>9} {'speed-up':>9}   (naive MHA, speed-up)")
    for scenario, h in (("simple", 6), ("complex", 9)):
        for algo, frames in (("st2orl", 3), ("iql", 1), ("bc", 3)):
            cfg = TrainConfig(algo=algo, obs=ObsSpec(frames=frames))
            torch.manual_seed(0)
            b = batch(h, frames)
            now = make_learner(cfg, CrowdConfig(human_num=h))
            previous = (PreviousBC if algo == "bc" else PreviousIQL)(make_learner(cfg, CrowdConfig(human_num=h)))
            learners = [now, previous] + (
                [PreviousIQL(naive(make_learner(cfg, CrowdConfig(human_num=h))))] if algo == "st2orl" else []
            )
            r = rates(learners, b, args.seconds)
            line = f"{algo:<8} {scenario:<8} {r[0]:>8.1f} {r[1]:>9.1f} {r[0] / r[1]:>8.2f}x"
            if algo == "st2orl":
                line += f"   ({r[2]:.1f}, {r[0] / r[2]:.2f}x)"
            print(line, flush=True)
    from policy.nets import GaussianPolicy

    for h in (6, 9):
        pi = GaussianPolicy(encoder={"kind": "st2"}).eval()
        x = torch.randn(1, 3, h, 13)
        with torch.inference_mode():
            for _ in range(50):
                pi.act(x, x[:, -1, 0, :6])
            t0 = time.perf_counter()
            for _ in range(500):
                pi.act(x, x[:, -1, 0, :6])
        print(f"ST2 policy act, batch 1, H={h}: {(time.perf_counter() - t0) / 500 * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
