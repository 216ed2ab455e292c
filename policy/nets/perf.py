"""CPU speed helper for training (opt-in; nothing here runs at import)."""

from __future__ import annotations

import ctypes
import sys

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc mallopt parameters


def keep_freed_memory(mmap_threshold: int = 32 << 20, trim_threshold: int = 256 << 20) -> bool:
    """Make glibc serve blocks below `mmap_threshold` from the heap and keep freed memory.

    Each ST2 step allocates and frees a few MiB-sized attention intermediates; by default
    glibc mmaps and unmaps them, so every step page-faults them in again (~1300 faults per
    step at batch 128). Keeping them mapped makes a training step 15-20% faster on one
    CPU thread (scripts/bench/bench_nets.py). Returns False where glibc is not available.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    return bool(libc.mallopt(_M_MMAP_THRESHOLD, mmap_threshold)) and bool(
        libc.mallopt(_M_TRIM_THRESHOLD, trim_threshold)
    )
