"""Speed of the ST2 encoder on one CPU thread (python scripts/bench/bench_nets.py, ~20 s).

1. attention only, fwd+bwd at batch 128: policy.nets.attend (batch-last, a loop over the keys with a
   hand-written backward) against the same layout broadcast over all (query, key) pairs at once with
   autograd's backward (the previous implementation), and against bmm-softmax-bmm on the same Q/K/V in
   the usual (B*T*heads, H, dk) layout;
2. whole encoder, fwd+bwd at batch 128: this package's ST2Encoder against a naive eager ST2
   built on nn.MultiheadAttention (same sizes) and against the textbook-layout reference
   (policy/nets/reference.py: same maths and weights, F.scaled_dot_product_attention),
   before and after policy.nets.keep_freed_memory();
3. batch-1 forward latency of GaussianPolicy(ST2).act in inference mode (target <= 0.5 ms).
--sweep: encoder step time over d x heads x d_ff (used to pick the defaults; +40 s);
Times are the best of 5 interleaved rounds: the CPU is shared with other jobs.
"""

from __future__ import annotations

import argparse
import math
import time

import torch
from torch import nn

from policy.nets import GaussianPolicy, ST2Encoder, attend, keep_freed_memory
from policy.nets.reference import forward_std


class NaiveBlock(nn.Module):
    def __init__(self, d: int, heads: int, d_ff: int):
        super().__init__()
        self.mha = nn.MultiheadAttention(d, heads, batch_first=True)
        self.norm, self.ff1, self.ff2 = nn.LayerNorm(d), nn.Linear(d, d_ff), nn.Linear(d_ff, d)

    def forward(self, f):
        f = self.mha(f, f, f, need_weights=False)[0] + f
        return self.ff2(torch.relu(self.ff1(self.norm(f)))) + f


class NaiveST2(nn.Module):
    """Batch-first eager ST2: (B*T, H, d) spatial, then (B*H, T, d) temporal."""

    def __init__(self, n_features=13, d=32, heads=4, d_ff=64):
        super().__init__()
        self.embed = nn.Linear(n_features, d)
        self.spatial, self.temporal = NaiveBlock(d, heads, d_ff), NaiveBlock(d, heads, d_ff)

    def forward(self, x, r):
        b, t, h, _ = x.shape
        f = torch.relu(self.embed(x))
        f = self.spatial(f.reshape(b * t, h, -1)).view(b, t, h, -1)
        f = self.temporal(f.transpose(1, 2).reshape(b * h, t, -1)).view(b, h, t, -1)
        return torch.cat([f.mean(dim=(1, 2)), r], 1)


def timeit(*fns, reps: int = 5, n: int = 10) -> list[float]:
    """Best over reps of the mean ms per call, the fns interleaved so that all see the same load."""
    for fn in fns:
        for _ in range(3):
            fn()
    best = [float("inf")] * len(fns)
    for _ in range(reps):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            best[i] = min(best[i], (time.perf_counter() - t0) / n * 1e3)
    return best


def step_fn(model, x, r):
    def step():
        model(x, r).sum().backward()

    return step


def broadcast_attend(q, k, v, seq_dim):
    """All (query, key) pairs in one 6-d broadcast, autograd's backward: the previous `attend`."""
    i, j = seq_dim, seq_dim + 1
    w = torch.softmax((q.unsqueeze(j) * k.unsqueeze(i)).sum(1) / math.sqrt(q.shape[1]), dim=seq_dim)
    return (w.unsqueeze(1) * v.unsqueeze(i)).sum(j), w


def bench_attention(b: int, h: int, heads: int = 4, dk: int = 8) -> None:
    fast = [torch.randn(heads, dk, 3, h, b, requires_grad=True) for _ in range(3)]
    std = [torch.randn(b * 3 * heads, h, dk, requires_grad=True) for _ in range(3)]

    def fast_step():
        attend(*fast, 3)[0].sum().backward()

    def broadcast_step():
        broadcast_attend(*fast, 3)[0].sum().backward()

    def bmm_step():
        q, k, v = std
        w = torch.softmax(q @ k.transpose(1, 2) / math.sqrt(dk), -1)
        (w @ v).sum().backward()

    t_fast, t_broad, t_bmm = timeit(fast_step, broadcast_step, bmm_step)
    print(
        f"spatial attention H={h}: per-key {t_fast:.2f}  broadcast {t_broad:.2f} ({t_broad / t_fast:.1f}x)  "
        f"bmm {t_bmm:.2f} ({t_bmm / t_fast:.1f}x)"
    )


def bench_encoders(b: int, humans: list[int], tag: str) -> None:
    for h in humans:
        x, r = torch.randn(b, 3, h, 13), torch.randn(b, 6)
        fast, naive = ST2Encoder(), NaiveST2()
        t_fast, t_naive, t_ref = timeit(
            step_fn(fast, x, r), step_fn(naive, x, r), lambda: forward_std(fast, x, r).sum().backward()
        )
        print(
            f"encoder H={h} [{tag}]: fast {t_fast:.2f}  naive-MHA {t_naive:.2f} ({t_naive / t_fast:.1f}x)  "
            f"SDPA-reference {t_ref:.2f} ({t_ref / t_fast:.1f}x)"
        )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--humans", type=int, nargs="+", default=[6, 9])
    ap.add_argument("--sweep", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    b = args.batch
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, batch {b}, fwd+bwd ms per call")
    for h in args.humans:
        bench_attention(b, h)
    bench_encoders(b, args.humans, "default malloc")
    keep_freed_memory()
    bench_encoders(b, args.humans, "keep_freed_memory")
    if args.sweep:
        x, r = torch.randn(b, 3, 9, 13), torch.randn(b, 6)
        cfgs = [(d, hd, ff) for d in (16, 32, 64) for hd in (1, 2, 4, 8) for ff in (d, 2 * d, 4 * d) if d // hd >= 4]
        times = timeit(*[step_fn(ST2Encoder(d=d, heads=hd, d_ff=ff), x, r) for d, hd, ff in cfgs], reps=3, n=5)
        for (d, hd, ff), t in zip(cfgs, times):
            print(f"sweep H=9 d={d} heads={hd} d_ff={ff}: {t:.2f}")
    pi = GaussianPolicy()
    for h in args.humans:
        x1, r1 = torch.randn(1, 3, h, 13), torch.randn(1, 6)
        with torch.inference_mode():
            (t_act,) = timeit(lambda: pi.act(x1, r1), n=200)
        print(f"GaussianPolicy(ST2).act batch 1, H={h}: {t_act:.3f} ms (target <= 0.5)")


if __name__ == "__main__":
    main()
