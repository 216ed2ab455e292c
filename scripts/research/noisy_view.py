"""Noise injection, a test of why the stand-in's data trains better laser policies than the laser's own: a copy
of a perception-trained dataset whose perceived rows get Gaussian noise of the stand-in's size on their
positions and velocities (rows not seen, and the true stacks, untouched).

    python scripts/research/noisy_view.py data/simple_laser.h5 data/simple_laser_noisy.h5 [--pos 0.05] [--vel 0.2]

Then train on the copy with the shipped recipe; validation runs through the copy's sensor (the laser), as for
the original. Each row of each frame of `perceived/observations` and `perceived/next_observations` draws its own
noise: the frames of one stack are not a filtered track, as the stand-in's are.
"""

from __future__ import annotations

import argparse

import numpy as np
from view_copy import edit_perceived

from policy.crowd.state import DIST_COL, HUMAN_PX, HUMAN_PY, HUMAN_RADIUS_COL, HUMAN_VX, HUMAN_VY


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("out")
    ap.add_argument("--pos", type=float, default=0.05, help="m (the stand-in's median centre error 5.7 cm)")
    ap.add_argument("--vel", type=float, default=0.2, help="m/s (the stand-in's median velocity error 0.24 m/s)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)

    def add_noise(x: np.ndarray, _true: np.ndarray) -> int:
        seen = x[..., HUMAN_RADIUS_COL] > 0
        for cols, sigma in (((HUMAN_PX, HUMAN_PY), args.pos), ((HUMAN_VX, HUMAN_VY), args.vel)):
            for c in cols:
                x[..., c] += np.where(seen, rng.normal(0.0, sigma, seen.shape), 0.0).astype(x.dtype)
        x[..., DIST_COL] = np.where(seen, np.hypot(x[..., HUMAN_PX], x[..., HUMAN_PY]), x[..., DIST_COL])
        return int(seen.sum())

    note = f"noisy: pos {args.pos} m, vel {args.vel} m/s, seed {args.seed}"
    edit_perceived(args.dataset, args.out, add_noise, note, chunk=50_000)  # the draws follow the chunks
    print(f"{args.out}: perceived rows with N(0, {args.pos} m) positions and N(0, {args.vel} m/s) velocities")


if __name__ == "__main__":
    main()
