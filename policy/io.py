"""Files a user keeps are checked before work starts and written atomically (temp file, then rename)."""
from __future__ import annotations

import errno
import json
import os
import tempfile
from pathlib import Path

from policy.errors import UserError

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
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        if e.errno in USER_ERRNOS:  # the disk, not the program: the user's to fix; the old file stays
            raise UserError(f"{path}: could not be written ({e.strerror}); the previous file is untouched") from e
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path, data: dict) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(json.dumps(data, indent=2) + "\n"))
