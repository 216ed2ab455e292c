"""Files a user keeps are checked before work starts, written atomically (temp file, then rename) and
locked while a run writes them (see Locks below)."""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import secrets
import shutil
import socket
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from policy.util.errors import UserError
from policy.util.interrupt import uninterrupted

USER_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EROFS, errno.ENOENT}
# This run's mark in the names of the temp files that a run's clean-up removes by name pattern (videos,
# which worker processes write): the clean-up matches it, so it never removes another run's temp file
# of the same output. Set at import, so the workers forked from the command carry the command's.
RUN_TAG = f"{os.getpid()}-{secrets.token_hex(4)}"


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


def file_digest(f) -> str:
    """The sha256 of an open binary file, read from its start: the bytes of the inode it has open, whatever
    has been renamed onto its path since."""
    h = hashlib.sha256()
    f.seek(0)
    for block in iter(lambda: f.read(1 << 20), b""):
        h.update(block)
    return h.hexdigest()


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


# --- Locks -----------------------------------------------------------------------------------------
# A lock is a file (PATH.lock, DIR/run.lock) holding a JSON record of its run: pid, host, boot id and
# PID namespace. Its holder keeps an exclusive flock on it for the run's life, so whether a run holds
# it is the kernel's answer, not a guess from a pid: a run in another container on this machine holds
# the same inode's flock, and a killed run's flock is gone with its process. A stale lock is taken over
# by taking its flock, which only one process can, and rewriting it in place (never unlink-and-create,
# where two takers could each remove the other's new lock).

FLOCK_WAIT_S = 0.5  # how long a taker retries while checks (`lock_holder`) hold a lock shared
GENERIC_HOSTS = ("", "localhost", "localhost.localdomain")  # names that do not tell machines apart


@dataclass(frozen=True)
class Holder:
    """Who holds a lock: `pid` (-1: a run still writing its record), `where` it runs when not in this
    PID namespace, and whether it surely lives (its flock is held) or cannot be checked from here."""

    pid: int
    where: str | None = None  # "on host H", "in another PID namespace", ...
    certain: bool = True

    def who(self, what: str) -> str:
        pid = f" (pid {self.pid}{' ' + self.where if self.where else ''})" if self.pid > 0 else ""
        return f"another {what}{pid}"


def _read_first_line(path: str) -> str | None:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return None


def this_machine() -> dict:
    """What tells this process's view apart from another machine's or container's: the host name,
    the kernel's boot id (shared by the containers of one machine, new at every boot) and the PID
    namespace (a pid means a process only inside its own)."""
    try:
        pidns = os.readlink("/proc/self/ns/pid")
    except OSError:
        pidns = None
    return {"host": socket.gethostname(), "boot": _read_first_line("/proc/sys/kernel/random/boot_id"), "pidns": pidns}


def _boot_time() -> float | None:
    """When this machine booted (seconds since the epoch), where /proc tells."""
    try:
        lines = Path("/proc/stat").read_text().splitlines()
        return next(float(ln.split()[1]) for ln in lines if ln.startswith("btime"))
    except (OSError, StopIteration, ValueError, IndexError):
        return None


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
        boot = _boot_time()
        return None if boot is None else boot + int(stat.rsplit(")", 1)[1].split()[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def _pid_holder(pid: int, written: float) -> Holder | None:
    """A pid of this PID namespace: its process, unless it is gone or started after the lock was
    written (its pid was reused)."""
    if pid <= 0 or pid == os.getpid() or not _alive(pid):
        return None
    started = _started_at(pid)
    return None if started is not None and started > written + 1 else Holder(pid)  # + 1: the clocks' resolutions


def _record(text: str) -> dict | None:
    """A lock's record: ours (JSON), an older st2orl's (a bare pid: {"pid": N}), or None (empty, foreign)."""
    if text.isdigit():
        return {"pid": int(text)}
    try:
        rec = json.loads(text)
    except ValueError:
        return None
    return rec if isinstance(rec, dict) and isinstance(rec.get("pid"), int) else None


def _judge(text: str, written: float, flock_works: bool) -> Holder | None:
    """The holder of a lock whose flock nobody holds (`flock_works`: this filesystem has flocks, so
    a run of this machine would hold it), or None when its run is surely gone."""
    rec = _record(text)
    if rec is None:  # empty: its creator died before writing it, or, without flocks, is writing it now
        return Holder(-1) if not text and not flock_works and time.time() - written < 5 else None
    if "boot" not in rec:  # an older st2orl's: a pid of this machine, and no flock
        return _pid_holder(rec["pid"], written)
    here = this_machine()
    # This machine, this boot (where no /proc tells the boot, as on macOS: this host's name)
    if rec.get("boot") == here["boot"] and (here["boot"] is not None or rec.get("host") == here["host"]):
        if flock_works:
            return None  # a live run of this kernel would hold the flock, in any container
        if rec.get("pidns") == here["pidns"]:
            return _pid_holder(rec["pid"], written)
        return Holder(rec["pid"], "in another PID namespace", certain=False)
    host, boot = rec.get("host"), _boot_time()
    if host == here["host"] and host not in GENERIC_HOSTS and boot and float(rec.get("started", written)) < boot:
        return None  # this machine's, from before its last boot
    return Holder(rec["pid"], _where(rec, here), certain=False)


def _where(rec: dict, here: dict) -> str | None:
    """Where a lock's record was written, seen from `here` (None: this PID namespace, or unknown)."""
    if "boot" not in rec or (rec.get("boot"), rec.get("pidns")) == (here["boot"], here["pidns"]):
        return None
    if rec.get("boot") == here["boot"]:
        return "in another PID namespace"
    return f"on host {rec.get('host')}" + (" under another boot" if rec.get("host") == here["host"] else "")


def _try_flock(fd: int, kind: int, wait_s: float = FLOCK_WAIT_S) -> bool | None:
    """Take flock `kind` on `fd`: True; False if a run holds it (exclusively), at once, or if checks
    (shared, an instant each) keep it for `wait_s`; None where this filesystem has no flocks."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            fcntl.flock(fd, kind | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if kind == fcntl.LOCK_SH or time.monotonic() > deadline:
                return False
        except OSError as e:
            if e.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                return None
            raise
        try:  # exclusive refused: by a run's exclusive flock, or only by a check's shared one?
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return False  # a run holds it
        fcntl.flock(fd, fcntl.LOCK_UN)
        time.sleep(0.005)


def _same_file(fd: int, path: Path) -> bool:
    try:
        st, mine = os.stat(path), os.fstat(fd)
    except OSError:
        return False
    return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)


def _contents(fd: int) -> tuple[str, float]:
    data = os.pread(fd, 4096, 0)
    return data.decode(errors="replace").strip(), os.fstat(fd).st_mtime


def lock_holder(lock) -> Holder | None:
    """The run holding `lock`, or None if there is no lock or its run is gone. Only looks: the lock
    is not taken (its flock is tried shared for an instant, which a taker's retries outlast)."""
    try:
        fd = os.open(lock, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        flocked = _try_flock(fd, fcntl.LOCK_SH, wait_s=0)
        text, written = _contents(fd)
    finally:
        os.close(fd)  # releases the shared flock, if taken
    if flocked is False:  # a live run holds it: the record only says who
        rec = _record(text) or {"pid": -1}
        return Holder(rec["pid"], _where(rec, this_machine()))
    return _judge(text, written, flocked is True)


def _refusal(path, lock: Path, what: str, verb: str, holder: Holder) -> UserError:
    if not holder.certain:
        return UserError(
            f"{path}: its lock {lock} was written by pid {holder.pid} {holder.where}, which this machine "
            "cannot check; if no such run exists, delete that file"
        )
    return UserError(
        f"{path}: {holder.who(what)} is {verb} it; wait for it to end or stop it (its lock is {lock}; "
        "if no such run exists, delete that file)"
    )


def _remove_leftovers(path: Path) -> None:
    """The temp files `atomic_write` left for `path` (or, for a folder, inside it) when its run was killed."""
    for tmp in path.glob(".*.tmp") if path.is_dir() else path.parent.glob(f".{path.name}.*.tmp"):
        tmp.unlink(missing_ok=True)


@contextmanager
def output_lock(path, what: str = "run", lock=None, verb: str = "writing"):
    """Hold `lock` (default PATH.lock) while a run writes `path`: a second run is refused while the
    holder lives, and the lock of a killed run is taken over, by one run only however many try."""
    lock = Path(lock or f"{path}.lock")
    fd = None
    try:
        with uninterrupted():  # from the lock's creation to `fd`: a Ctrl-C between them would leave it
            fd = _take_lock(lock, path, what, verb)
        yield
    finally:
        if fd is not None:
            if _same_file(fd, lock):  # not a lock someone made after deleting ours by hand
                lock.unlink(missing_ok=True)
            os.close(fd)  # after the unlink: a taker waiting on this inode then finds it gone


def _take_lock(lock: Path, path, what: str, verb: str) -> int:
    """The lock's file descriptor, its flock held (the lock is ours while it stays open)."""
    record = json.dumps({"pid": os.getpid(), **this_machine(), "started": round(time.time(), 3)})
    for _ in range(5):
        try:
            fd, created = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644), True
        except FileExistsError:
            try:
                fd, created = os.open(lock, os.O_RDWR | os.O_CLOEXEC), False
            except FileNotFoundError:  # removed between the two opens: its run just ended
                continue
            except OSError as e:
                raise UserError(f"{lock}: cannot open the lock ({e.strerror}); pick another output path") from None
        except OSError as e:
            raise UserError(f"{lock}: cannot create the lock ({e.strerror}); pick another output path") from None
        try:
            flocked = _try_flock(fd, fcntl.LOCK_EX)
            if flocked is False:
                raise _refusal(path, lock, what, verb, lock_holder(lock) or Holder(-1))
            if not _same_file(fd, lock):  # its holder removed it while we waited: a new one now
                os.close(fd)
                continue
            text, written = _contents(fd)
            if not created:
                holder = _judge(text, written, flocked is True)
                if holder is None and flocked is None:  # no flock to make a takeover atomic: the user decides
                    raise UserError(
                        f"{path}: the lock {lock} is stale (its run is gone), but this file system has no file "
                        "locks to take it over safely; delete that file"
                    )
                if holder is not None:
                    raise _refusal(path, lock, what, verb, holder)
                _remove_leftovers(Path(path))  # stale: its run was killed, and so were its temp files' owners
            os.ftruncate(fd, 0)
            os.pwrite(fd, record.encode(), 0)
            return fd
        except BaseException as e:
            os.close(fd)
            if created and not isinstance(e, UserError):
                lock.unlink(missing_ok=True)
            if isinstance(e, OSError) and e.errno in USER_ERRNOS:
                raise UserError(f"{lock}: cannot write the lock ({e.strerror}); pick another output path") from None
            raise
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
        raise _refusal(out, out / "run.lock", "training run", "using", holder)
    # A killed run's lock and temp files are not a run's content (the lock's takeover removes them).
    names = [p.name for p in out.iterdir()] if out.is_dir() else []
    left = [n for n in names if n != "run.lock" and not n.endswith(".tmp")]
    if not resume and left and not force:
        hint = "--resume to continue its run or " if "resume.pt" in left else ""
        raise UserError(f"{out} is not empty; pass {hint}--force to start over")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with uninterrupted():  # a probe left behind would make the folder "not empty"
            fd, probe = tempfile.mkstemp(dir=out, prefix=".write-test.", suffix=".tmp")  # this run's own:
            os.close(fd)  # two runs starting on one folder never remove each other's (a stale lock's
            Path(probe).unlink(missing_ok=True)  # takeover may have: it clears a killed run's temp files)
    except OSError as e:
        raise UserError(f"{out}: not writable ({e.strerror}); pick another --out") from None
    with output_lock(out, "training run", lock=out / "run.lock", verb="using"):
        if force and not resume:
            for name in RUN_FILES:
                (out / name).unlink(missing_ok=True)
        yield


def replacing(path) -> str:
    """What a command adds to 'X -> PATH' when it replaces (atomically) a cheap output that was there."""
    return " (replaced the previous file)" if path and Path(path).is_file() else ""
