"""How much of the crowd a perception-trained dataset's sensor hid from the policy, by distance: the share
of true human rows (the current frame) whose perceived row is not seen (radius 0), and of transitions whose
nearest human within 2 m is unseen, though the ORCA + noise behaviour acted on it.

    python scripts/research/unseen_rows.py data/simple_laser.h5 [data/complex_laser.h5 ...] [--rows 200000]
"""

from __future__ import annotations

import argparse

import h5py
import numpy as np

BINS = (0.0, 1.0, 2.0, 3.5, np.inf)  # m: the LDS-01 reaches 3.5


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("datasets", nargs="+")
    ap.add_argument("--rows", type=int, default=200_000, help="the first N transitions of each file")
    args = ap.parse_args()
    print("| dataset | " + " | ".join(f"{lo:g}–{hi:g} m" for lo, hi in zip(BINS, BINS[1:])) + " | nearest within 2 m |")
    print("|---" * (len(BINS) + 1) + "|")
    for path in args.datasets:
        with h5py.File(path) as f:
            true = f["observations"][: args.rows, -1]  # (N, H, 13) joint rows of the current frame
            seen = f["perceived/observations"][: args.rows, -1, :, 10] > 0  # radius 0: a row not seen
        dist, real = true[..., 11], true[..., 10] > 0
        cells = []
        for lo, hi in zip(BINS, BINS[1:]):
            rows = real & (dist >= lo) & (dist < hi)
            cells.append(f"{1 - seen[rows].mean():.3f} of {rows.sum():,}")
        n = np.arange(len(dist))
        near = np.where(real, dist, np.inf).argmin(axis=1)
        hidden = (~seen[n, near] & (dist[n, near] < 2.0)).mean()
        print(f"| {path} | " + " | ".join(cells) + f" | {hidden:.3f} |")


if __name__ == "__main__":
    main()
