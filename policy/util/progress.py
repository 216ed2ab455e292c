"""The one way a long loop makes its progress bar."""

from __future__ import annotations

from tqdm import tqdm

from policy.util.interrupt import uninterrupted


def progress_bar(*args, **kwargs) -> tqdm:
    """`tqdm(...)`, made whole: a Ctrl-C inside its constructor would leave a half-made bar whose
    finalizer prints a traceback ("'tqdm' object has no attribute 'pos'"), so the signal waits."""
    with uninterrupted():
        return tqdm(*args, **kwargs)
