"""A test of the laser's ghosts: a copy of a perception-trained dataset whose perceived rows with no true human
within `--gate` in the same frame (stale or false tracks, which the ORCA + noise behaviour never reacted to) are
marked not seen, as a row the tracker does not hold is (human radius 0). Nothing else changes.

    python scripts/research/ghostless_view.py data/simple_laser.h5 data/simple_laser_ghostless.h5 [--gate 0.6]

Then train on the copy with the shipped recipe; validation still runs through the laser, ghosts and all.
"""

from __future__ import annotations

import argparse

import numpy as np
from view_copy import edit_perceived

from policy.crowd.state import HUMAN_PX, HUMAN_PY, HUMAN_RADIUS_COL, RADIUS_SUM_COL


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("out")
    ap.add_argument("--gate", type=float, default=0.6, help="m: a perceived row this close to a human is real")
    args = ap.parse_args()

    def drop_ghosts(x: np.ndarray, true: np.ndarray) -> np.ndarray:
        seen, real = x[..., HUMAN_RADIUS_COL] > 0, true[..., HUMAN_RADIUS_COL] > 0
        # (n, frames, rows, H): each perceived row's distance to each true human of the same frame
        gap = np.hypot(*(x[..., :, None, c] - true[..., None, :, c] for c in (HUMAN_PX, HUMAN_PY)))
        ghost = seen & ~(np.where(real[..., None, :], gap, np.inf) < args.gate).any(axis=-1)
        x[..., RADIUS_SUM_COL] -= np.where(ghost, x[..., HUMAN_RADIUS_COL], 0)  # r + r_n becomes r
        x[..., HUMAN_RADIUS_COL] = np.where(ghost, 0, x[..., HUMAN_RADIUS_COL])
        return np.array([ghost.sum(), seen.sum()])  # summed over the chunks

    counts = edit_perceived(args.dataset, args.out, drop_ghosts, f"ghostless: gate {args.gate} m")
    for key, (n, seen) in counts.items():
        print(f"{key}: {n:,} of {seen:,} seen rows ({n / seen:.2%}) had no human within {args.gate} m")


if __name__ == "__main__":
    main()
