"""ST2-ORL's whole IQL update under torch.compile against eager, one thread (python scripts/bench/bench_compile.py).

The losses of one update (twin target Q, V on s', V, twin Q, the actor) in one function, one backward,
one fused Adam, as policy.algos.iql does; compiled with Inductor or not (`--eager`). Prints the time of
the first two updates (the compile) and updates/s over the next 5 s. This is the experiment behind
the note in docs/performance.md ("Training updates") that compiling the update was not kept.
"""

from __future__ import annotations

import argparse
import time

import torch
from bench_train import batch  # a sibling: scripts/bench is on the path of its scripts

from policy.algos.iql import expectile_loss
from policy.crowd.config import CrowdConfig
from policy.nets import keep_freed_memory
from policy.training.offline import TrainConfig, make_learner


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--humans", type=int, default=6)
    ap.add_argument("--eager", action="store_true", help="the same function without torch.compile")
    args = ap.parse_args()
    torch.set_num_threads(1)
    keep_freed_memory()
    torch.manual_seed(0)
    learner, b = make_learner(TrainConfig(algo="st2orl"), CrowdConfig(human_num=args.humans)), batch(args.humans, 3)
    c = learner.cfg

    def losses(x, r, a, rew, done, x2, r2):
        with torch.no_grad():
            q_t = torch.min(*learner.q_target(x, r, a))
            target = rew + (1.0 - done) * learner.gamma * learner.v(x2, r2)
        adv = q_t - learner.v(x, r)
        q1, q2 = learner.q(x, r, a)
        weight = torch.exp(c.beta * adv.detach()).clamp(max=c.exp_clip)
        return (
            expectile_loss(adv, c.tau)
            + 0.5 * ((q1 - target).square().mean() + (q2 - target).square().mean())
            - (weight * learner.actor.log_prob(x, r, a)).mean()
        )

    f = losses if args.eager else torch.compile(losses)
    opt = learner.opt

    def step():
        loss = f(b["x"], b["robot"], b["a"], b["rew"], b["done"], b["x2"], b["robot2"])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    t0 = time.perf_counter()
    step()
    step()
    print(f"{'eager' if args.eager else 'compiled'}: first two updates {time.perf_counter() - t0:.1f} s", flush=True)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < 5:
        step()
        n += 1
    print(f"{'eager' if args.eager else 'compiled'}: {n / (time.perf_counter() - t0):.1f} updates/s")


if __name__ == "__main__":
    main()
