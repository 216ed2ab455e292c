"""How much of the crowd a perception-trained dataset's sensor hid from the policy, by distance: the share
of true humans (the current frame) with no perceived row seen within `--gate` of them, and of transitions
whose nearest human within 2 m has none, though the ORCA + noise behaviour acted on it; the median distance
from a seen human within 2 m to its nearest perceived row and between their velocities (the view's errors); the share of
perceived rows within 2 m of the robot with no human within `--gate` (ghosts: stale or false tracks).
The perceived rows are the tracker's slots, not the humans' indices, so a human is matched by position.

    python scripts/research/unseen_rows.py data/simple_laser.h5 [data/complex_laser.h5 ...] [--rows 200000]
"""

from __future__ import annotations

import argparse

import h5py
import numpy as np

from policy.crowd.state import DIST_COL, HUMAN_PX, HUMAN_PY, HUMAN_RADIUS_COL, HUMAN_VX, HUMAN_VY

BINS = (0.0, 1.0, 2.0, 3.5, np.inf)  # m: the LDS-01 reaches 3.5


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--rows", type=int, default=200_000, help="the first N transitions of each file")
    ap.add_argument("--gate", type=float, default=0.6, help="m: a perceived row this close sees the human")
    args = ap.parse_args()
    bins = " | ".join(f"{lo:g}–{hi:g} m" for lo, hi in zip(BINS, BINS[1:]))
    errors = "error within 2 m | velocity error within 2 m | ghosts within 2 m"
    print(f"| dataset | {bins} | nearest within 2 m | {errors} |")
    print("|---" * (len(BINS) + 4) + "|")
    for path in args.datasets:
        with h5py.File(path) as f:
            true = f["observations"][: args.rows, -1]  # (N, H, 13) joint rows of the current frame
            perceived = f["perceived/observations"][: args.rows, -1]
        real, shown = true[..., HUMAN_RADIUS_COL] > 0, perceived[..., HUMAN_RADIUS_COL] > 0
        gap = np.hypot(*(true[:, :, None, c] - perceived[:, None, :, c] for c in (HUMAN_PX, HUMAN_PY)))  # (N, H, slots)
        to_rows = np.where(shown[:, None, :], gap, np.inf)
        nearest_row, match = to_rows.min(axis=2), to_rows.argmin(axis=2)  # (N, H) each
        seen = nearest_row < args.gate
        dist = true[..., DIST_COL]
        cells = []
        for lo, hi in zip(BINS, BINS[1:]):
            rows = real & (dist >= lo) & (dist < hi)
            cells.append(f"{1 - seen[rows].mean():.3f} of {rows.sum():,}")
        n = np.arange(len(dist))
        near = np.where(real, dist, np.inf).argmin(axis=1)
        hidden = (~seen[n, near] & (dist[n, near] < 2.0)).mean()
        near_seen = real & seen & (dist < 2.0)
        error = np.median(nearest_row[near_seen])
        vel = [np.take_along_axis(perceived[..., c], match, axis=1) - true[..., c] for c in (HUMAN_VX, HUMAN_VY)]
        vel_error = np.median(np.hypot(*vel)[near_seen])
        nearest_human = np.where(real[:, :, None], gap, np.inf).min(axis=1)  # (N, slots)
        close = shown & (np.hypot(perceived[..., HUMAN_PX], perceived[..., HUMAN_PY]) < 2.0)
        ghosts = (nearest_human[close] >= args.gate).mean()
        tail = f"{hidden:.3f} | {error:.3f} m | {vel_error:.3f} m/s | {ghosts:.3f} of {close.sum():,}"
        print(f"| {path} | " + " | ".join(cells) + f" | {tail} |")


if __name__ == "__main__":
    main()
