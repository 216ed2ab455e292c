"""Files a user keeps are checked before work starts and written atomically (temp file, then rename)."""

from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from policy.util.errors import UserError
from policy.util.interrupt import uninterrupted

USER_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EROFS, errno.ENOENT}


def check_output(path, suffixes: tuple[str, ...]) -> Path:
    """One-line UserError unless `path` has a right suffix and lies in an existing, writable folder."""
    path = Path(path)
    if path.suffix.lower() not in suffixes:
        raise UserError(f"{path}: output must end in {' or '.join(suffixes)}")
    if path.is_dir():
        raise UserError(f"{path}: is a folder; give a file name")
    folder = path.parent
    if not folder.is_dir():
        raise UserError(f"{path}: folder {folder} does not exist; create it first (mkdir -p {folder})")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UserError(f"{path}: folder {folder} is not writable; pick another output path")
    return path


def atomic_write(path, write) -> Path:
    """Call write(tmp_path) on a temp file beside `path`, then rename it over `path`."""
    path, tmp = Path(path), None
    try:
        with uninterrupted():  # from the temp file's creation to `tmp`: a Ctrl-C between them would leave it
            fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")  # the folder
            os.close(fd)  # may have vanished
            tmp = Path(name)
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException as e:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        if isinstance(e, OSError) and e.errno in USER_ERRNOS:  # the disk, not the program: the old file stays
            raise UserError(f"{path}: could not be written ({e.strerror}); the previous file is untouched") from e
        raise
    return path


def torch_save(obj, path) -> Path:
    """torch.save through atomic_write. torch reports a full disk as a RuntimeError of its zip writer
    ("iostream error", "unexpected pos"), not an OSError: on a nearly full disk it becomes the same one line."""
    import torch  # heavy: only the commands that save weights pay for it

    def write(tmp: Path) -> None:
        try:
            torch.save(obj, tmp)
        except RuntimeError:
            free = shutil.disk_usage(tmp.parent).free
            if free > 64 << 20:  # room left: not the disk, a bug
                raise
            raise OSError(errno.ENOSPC, f"No space left on device: {free >> 10} KiB free") from None

    return atomic_write(path, write)


def write_json(path, data: dict) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(json.dumps(data, indent=2) + "\n"))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _started_at(pid: int) -> float | None:
    """When process `pid` started (seconds since the epoch), where /proc tells; else None."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        boot = next(
            float(line.split()[1]) for line in Path("/proc/stat").read_text().splitlines() if line.startswith("btime")
        )
        return boot + int(stat.rsplit(")", 1)[1].split()[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, StopIteration, ValueError, IndexError):
        return None


def lock_holder(lock: Path) -> int | None:
    """The live process holding `lock`, or None if the lock is stale (its process is gone, or its pid
    now belongs to a process that started after the lock was written)."""
    try:
        text, written = lock.read_text().strip(), lock.stat().st_mtime
    except OSError:
        return None
    if not text:  # its creator is between creating and writing it, unless that was long ago
        return -1 if time.time() - written < 5 else None
    pid = int(text) if text.isdigit() else 0
    if not pid or pid == os.getpid() or not _alive(pid):
        return None
    started = _started_at(pid)
    return None if started is not None and started > written + 1 else pid  # + 1: the clocks' resolutions


def _remove_leftovers(path: Path) -> None:
    """The temp files `atomic_write` left for `path` (or, for a folder, inside it) when its run was killed."""
    for tmp in path.glob(".*.tmp") if path.is_dir() else path.parent.glob(f".{path.name}.*.tmp"):
        tmp.unlink(missing_ok=True)


@contextmanager
def output_lock(path, what: str = "run", lock=None):
    """Hold `lock` (default PATH.lock; it holds our pid) while a run writes `path`; a second run is
    refused while the holder lives, and the lock of a killed run is taken over."""
    lock = Path(lock or f"{path}.lock")
    owned = False
    try:
        with uninterrupted():  # from the lock's creation to `owned`: a Ctrl-C between them would leave it
            owned = _take_lock(lock, path, what)
        yield
    finally:
        if owned:
            lock.unlink(missing_ok=True)


def _take_lock(lock: Path, path, what: str) -> bool:
    for _ in range(3):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            pid = lock_holder(lock)
            if pid is not None:
                who = f"another {what}" + (f" (pid {pid})" if pid > 0 else "")
                raise UserError(
                    f"{path}: {who} is writing it; wait for it to end or stop it (its lock is {lock}; "
                    "if no such run exists, delete that file)"
                ) from None
            lock.unlink(missing_ok=True)  # stale: its run was killed, and so were its temp files' owners
            _remove_leftovers(Path(path))
            continue
        except OSError as e:
            raise UserError(f"{lock}: cannot create the lock ({e.strerror}); pick another output path") from None
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return True
    raise UserError(f"{path}: could not take the lock {lock}; another run keeps taking it")


RUN_FILES = ("policy.pt", "resume.pt", "log.jsonl")  # what a training run writes in its folder


def check_out_folder(out: Path) -> None:
    """An `--out` folder (a training run's, a sweep's) may be new, but not a file, and its parent must
    exist: a typo does not become a tree of new folders."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: is a file; give a folder")
    if not out.parent.is_dir():
        raise UserError(f"--out {out}: folder {out.parent} does not exist; create it first (mkdir -p {out.parent})")


@contextmanager
def run_folder(out, resume: bool, force: bool):
    """A training run's folder, checked before any work: resume needs its resume.pt, a new run an
    empty folder (or --force), and the folder must be writable. Held under the folder's lock; --force
    first removes the previous run's files, so that two runs never share the folder."""
    out = Path(out)
    if resume and not (out / "resume.pt").is_file():
        raise UserError(f"--resume: no checkpoint in {out} (resume.pt missing); start without --resume")
    check_out_folder(out)
    holder = lock_holder(out / "run.lock")
    if holder is not None:
        raise UserError(
            f"{out}: another training run{f' (pid {holder})' if holder > 0 else ''} is using it; wait "
            f"for it to end or stop it (its lock is {out / 'run.lock'}; if no such run exists, delete "
            "that file)"
        )
    # A killed run's lock and temp files are not a run's content (the lock's takeover removes them).
    names = [p.name for p in out.iterdir()] if out.is_dir() else []
    left = [n for n in names if n != "run.lock" and not n.endswith(".tmp")]
    if not resume and left and not force:
        hint = "--resume to continue its run or " if "resume.pt" in left else ""
        raise UserError(f"{out} is not empty; pass {hint}--force to start over")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with uninterrupted():  # a probe left behind would make the folder "not empty"
            (out / ".write-test").touch()
            (out / ".write-test").unlink()
    except OSError as e:
        raise UserError(f"{out}: not writable ({e.strerror}); pick another --out") from None
    with output_lock(out, "training run", lock=out / "run.lock"):
        if force and not resume:
            for name in RUN_FILES:
                (out / name).unlink(missing_ok=True)
        yield


def replacing(path) -> str:
    """What a command adds to 'X -> PATH' when it replaces (atomically) a cheap output that was there."""
    return " (replaced the previous file)" if path and Path(path).is_file() else ""
