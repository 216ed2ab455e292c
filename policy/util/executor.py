"""Where case-parallel work runs: `--backend local` (this machine's forked `policy.util.pool.Pool`, the
default, nothing to install) or `--backend ray` (`policy.util.ray_pool.RayPool`). Both take the same jobs
and give the same results in the same order."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from policy.util.errors import UserError
from policy.util.pool import AHEAD, JobPool, Pool

BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class Executor:
    """The backend, and for Ray the cluster's address (None: a Ray started on this machine)."""

    backend: str = "local"
    address: str | None = None

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise UserError(f"--backend: unknown {self.backend!r}; choose one of {', '.join(BACKENDS)}")
        if self.address is not None and self.backend != "ray":
            raise UserError("--ray-address: a Ray cluster's address; add --backend ray")

    @property
    def parallel(self) -> bool:
        """Ray runs even one worker remotely; the local backend runs one worker in this process."""
        return self.backend != "local"

    def pool(self, n: int, make: Callable[[], Callable], what: str, advice: str, ahead: int = AHEAD) -> JobPool:
        """`n` workers running `make()(job)` (case-parallel jobs: collect, deploy, the ladder). `ahead`: the
        jobs a Ray actor holds at once (the local pool's workers share one queue and need no such bound)."""
        if self.backend == "ray":
            return _ray().RayPool(n, make, what, advice, self.address, ahead)
        return Pool(n, make, what, advice)

    def remote_command(self, argv: list[str], log, env: dict, cpus: int, gpus: int = 0):
        """A command as a Ray task with `cpus` CPUs (and `gpus` GPUs), with Popen's poll / returncode /
        send_signal / wait (run-parallel jobs: the sweep's trainings; the local backend starts them as
        child processes)."""
        return _ray().RemoteCommand(argv, log, env, cpus, self.address, gpus)

    def close(self) -> None:
        """Ray's processes end with the command that started them (its own exit hook does not run after
        a stop's os._exit: Ray's agents outlived a stopped sweep by a minute)."""
        if self.backend == "ray":
            _ray().shutdown()


def _ray():
    try:
        from policy.util import ray_pool  # lazy: Ray is an optional extra
    except ImportError:
        raise UserError("--backend ray needs Ray: pip install 'st2orl[ray]'") from None
    return ray_pool


LOCAL = Executor()
