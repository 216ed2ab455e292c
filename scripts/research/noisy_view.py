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
import shutil

import h5py
import numpy as np

from policy.crowd.state import DIST_COL, HUMAN_RADIUS_COL, RADIUS_SUM_COL

PX, PY, VX, VY = 6, 7, 8, 9  # joint-row columns (policy.crowd.state.joint_state)
CHUNK = 50_000  # transitions per read


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("out")
    ap.add_argument("--pos", type=float, default=0.05, help="m (the stand-in's median centre error 5.7 cm)")
    ap.add_argument("--vel", type=float, default=0.2, help="m/s (the stand-in's median velocity error 0.24 m/s)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    shutil.copyfile(args.dataset, args.out)
    rng = np.random.default_rng(args.seed)
    with h5py.File(args.out, "r+") as f:
        for key in ("perceived/observations", "perceived/next_observations"):
            rows = f[key]
            for start in range(0, len(rows), CHUNK):
                x = rows[start : start + CHUNK]
                seen = x[..., HUMAN_RADIUS_COL] > 0
                for cols, sigma in (((PX, PY), args.pos), ((VX, VY), args.vel)):
                    for c in cols:
                        x[..., c] += np.where(seen, rng.normal(0.0, sigma, seen.shape), 0.0).astype(x.dtype)
                x[..., DIST_COL] = np.where(seen, np.hypot(x[..., PX], x[..., PY]), x[..., DIST_COL])
                assert np.all(x[..., RADIUS_SUM_COL] >= x[..., HUMAN_RADIUS_COL])  # radii untouched
                rows[start : start + CHUNK] = x
        f.attrs["noisy_view"] = f"pos {args.pos} m, vel {args.vel} m/s, seed {args.seed}, of {args.dataset}"
    print(f"{args.out}: perceived rows with N(0, {args.pos} m) positions and N(0, {args.vel} m/s) velocities")


if __name__ == "__main__":
    main()
