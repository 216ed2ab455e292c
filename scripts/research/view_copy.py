"""A copy of a perception-trained dataset with its perceived rows edited: the shared part of the research scripts
that test what in the laser's view costs its models (`noisy_view.py`, `ghostless_view.py`)."""

from __future__ import annotations

import shutil
from collections.abc import Callable

import h5py

PAIRS = (("observations", "perceived/observations"), ("next_observations", "perceived/next_observations"))
CHUNK = 20_000  # transitions per read


def edit_perceived(src: str, out: str, edit: Callable, note: str, chunk: int = CHUNK) -> dict:
    """Copy `src` to `out`, then call edit(perceived, true) on each `chunk` of both stacks, (n, frames, H, 13)
    each; it edits `perceived` in place and returns a count (or an array of them). Returns {perceived key: their
    sum}. `note` goes into the copy's `edited_view` attribute."""
    shutil.copyfile(src, out)
    counts = {}
    with h5py.File(out, "r+") as f:
        for true_key, key in PAIRS:
            rows, counts[key] = f[key], 0
            for start in range(0, len(rows), chunk):
                x = rows[start : start + chunk]
                counts[key] += edit(x, f[true_key][start : start + chunk])
                rows[start : start + chunk] = x
        f.attrs["edited_view"] = f"{note}, of {src}"
    return counts
