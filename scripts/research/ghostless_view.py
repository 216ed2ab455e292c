"""A test of the laser's ghosts: a copy of a perception-trained dataset whose perceived rows with no true human
within `--gate` in the same frame (stale or false tracks, which the ORCA + noise behaviour never reacted to) are
marked not seen, as a row the tracker does not hold is (human radius 0). Nothing else changes.

    python scripts/research/ghostless_view.py data/simple_laser.h5 data/simple_laser_ghostless.h5 [--gate 0.6]

Then train on the copy with the shipped recipe; validation still runs through the laser, ghosts and all.
"""

from __future__ import annotations

import argparse
import shutil

import h5py
import numpy as np

from policy.crowd.state import HUMAN_RADIUS_COL, RADIUS_SUM_COL

PX, PY = 6, 7  # joint-row columns (policy.crowd.state.joint_state)
CHUNK = 20_000  # transitions per read


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("out")
    ap.add_argument("--gate", type=float, default=0.6, help="m: a perceived row this close to a human is real")
    args = ap.parse_args()
    shutil.copyfile(args.dataset, args.out)
    with h5py.File(args.out, "r+") as f:
        for true_key, key in (
            ("observations", "perceived/observations"),
            ("next_observations", "perceived/next_observations"),
        ):
            rows, dropped, shown = f[key], 0, 0
            for start in range(0, len(rows), CHUNK):
                x, t = rows[start : start + CHUNK], f[true_key][start : start + CHUNK]  # (n, frames, H, 13) each
                seen, real = x[..., HUMAN_RADIUS_COL] > 0, t[..., HUMAN_RADIUS_COL] > 0
                gap = np.hypot(*(x[..., :, None, c] - t[..., None, :, c] for c in (PX, PY)))  # (n, frames, rows, H)
                ghost = seen & ~(np.where(real[..., None, :], gap, np.inf) < args.gate).any(axis=-1)
                x[..., RADIUS_SUM_COL] -= np.where(ghost, x[..., HUMAN_RADIUS_COL], 0)  # r + r_n becomes r
                x[..., HUMAN_RADIUS_COL] = np.where(ghost, 0, x[..., HUMAN_RADIUS_COL])
                rows[start : start + CHUNK] = x
                dropped, shown = dropped + int(ghost.sum()), shown + int(seen.sum())
            print(
                f"{key}: {dropped:,} of {shown:,} seen rows ({dropped / shown:.2%}) had no human within {args.gate} m"
            )
        f.attrs["ghostless_view"] = f"gate {args.gate} m, of {args.dataset}"


if __name__ == "__main__":
    main()
