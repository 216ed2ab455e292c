"""How many CPU threads torch may use: one rule for every command that runs torch.

One thread per process unless asked. On a 2-core machine with a second job running, torch's
default of a thread per core ran training 5-20x slower than one thread (the threads wait on each
other); one process per core is also how the trainings here are run side by side. `--threads N`
asks for more, up to the cores this process may use. The count changes results in the last bits
(reductions split differently), so a trainer records it and a resume must repeat it.
"""

from __future__ import annotations

import os

from policy.util.errors import UserError

DEFAULT_THREADS = 1


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity), not the machine's count."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def check_threads(n: int) -> int:
    cores = usable_cores()
    if not 1 <= n <= cores:
        raise UserError(f"--threads: 1..{cores} (the cores this process may use), got {n}")
    return n


def use_threads(n: int | None = None) -> int:
    """Set torch's intra-op threads by the rule and return the count."""
    import torch  # heavy: only the commands that run torch pay for it

    n = check_threads(DEFAULT_THREADS if n is None else n)
    torch.set_num_threads(n)
    return n
