"""The offline dataset: D4RL's flat HDF5 keys, validated loading, fast batch sampling.

Layout (N transitions, H humans):

    observations, next_observations   (N, 3, H, 13) float32   the paper's 3-frame joint states
    actions (N, 2) float32, rewards (N,) float32               executed (noisy, clipped) action; eq. 5
    terminals (N,) bool                                        collision or success only
    timeouts (N,) bool                                         the time limit (not terminal)
    infos/episode_id, infos/step (N,) int32
    infos/event (N,) int8                                      EVENT_CODES; 0 (running) except at an end
    infos/robot_state (N, 9) float32                           s_t's robot [px, py, vx, vy, r, gx, gy, v_pref, theta]
    infos/d_min (N,) float32                                   closest surface distance over the step
    perceived/observations, perceived/next_observations        with a sensor only (`collect --perception
                  (N, 3, H, 13) float32                         tracker`): the same stacks as the sensor
                                                               showed them (rows not seen: radius 0);
                                                               the `sensor` attribute says which sensor

The last episode may be cut by the capacity (Algorithm 1 stops when D is full): it then ends with
event 0 and neither flag. Loading reads h5py arrays and JSON attributes only; no pickle, no code.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from policy.crowd.config import CrowdConfig
from policy.crowd.reward import COLLISION, RUNNING, SUCCESS, TIMEOUT
from policy.crowd.state import FRAMES, JOINT_DIM
from policy.util.errors import DatasetError, UserError, first_line
from policy.util.io import file_digest

SCHEMA_VERSION = 1
EVENT_CODES = {RUNNING: 0, SUCCESS: 1, COLLISION: 2, TIMEOUT: 3}
EVENT_NAMES = {v: k for k, v in EVENT_CODES.items()}
REQUIRED_ATTRS = ("schema_version", "env_config", "scenario", "noise_std", "seed")
OBSERVATIONS = ("true", "perceived", "both")  # which stacks a learner reads
PERCEIVED = ("perceived/observations", "perceived/next_observations")


def _keys(h: int, perceived: bool = False):
    """Every dataset with its per-row shape and dtype (`perceived`: with the sensor's stacks)."""
    stack = ((FRAMES, h, JOINT_DIM), np.float32)
    return {
        **({k: stack for k in PERCEIVED} if perceived else {}),
        "observations": ((FRAMES, h, JOINT_DIM), np.float32),
        "next_observations": ((FRAMES, h, JOINT_DIM), np.float32),
        "actions": ((2,), np.float32),
        "rewards": ((), np.float32),
        "terminals": ((), np.bool_),
        "timeouts": ((), np.bool_),
        "infos/episode_id": ((), np.int32),
        "infos/step": ((), np.int32),
        "infos/event": ((), np.int8),
        "infos/robot_state": ((9,), np.float32),
        "infos/d_min": ((), np.float32),
    }


HEADROOM = 96 << 20  # free bytes a dataset write leaves: more than the 64 MiB chunk cache HDF5 flushes on close


class DatasetWriter:
    """Appends transitions to a new HDF5 file in the schema above, chunked and compressed.

    gzip level 1 with shuffle: every HDF5 reader has it, and it beat lzf here on both size and
    read speed. Appending as episodes arrive overlaps compression with collection.
    """

    def __init__(self, path: Path, human_num: int, perceived: bool = False):
        # A chunk cache that holds the partly filled chunk of every dataset between appends.
        self.file, self.path = h5py.File(path, "w", rdcc_nbytes=64 * 2**20), Path(path)
        self.n = 0
        for key, (row, dtype) in _keys(human_num, perceived).items():
            rows = max(1, 2**20 // (int(np.prod(row)) * np.dtype(dtype).itemsize))  # ~1 MiB chunks
            self.file.create_dataset(
                key,
                shape=(0, *row),
                maxshape=(None, *row),
                dtype=dtype,
                chunks=(rows, *row),
                compression="gzip",
                compression_opts=1,
                shuffle=True,
            )
        self.file["infos/event"].attrs["codes"] = json.dumps(EVENT_CODES)

    def append(self, arrays: dict, between: Callable[[], None] | None = None):
        """Add the rows; `between()` runs before each dataset's write (compressing a part's rows takes
        1 s or more), where a stop may raise: the file is then only fit to be aborted."""
        # HDF5 has no clean way out of a full disk (its close flushes the chunk cache and h5py then
        # crashes), so stop while there is room: the rows to add, plus the cache to flush.
        need, free = sum(a.nbytes for a in arrays.values()) + HEADROOM, shutil.disk_usage(self.path.parent).free
        if free < need:
            raise OSError(errno.ENOSPC, f"No space left on device: {free >> 20} MiB free, {need >> 20} MiB needed")
        m = len(arrays["rewards"])
        for key, data in arrays.items():
            if between is not None:
                between()
            ds = self.file[key]
            ds.resize(self.n + m, axis=0)
            ds[self.n :] = data
        self.n += m

    def close(self, attrs: dict):
        for k, v in attrs.items():
            self.file.attrs[k] = v
        self.file.close()

    def abort(self) -> None:
        """Close after a failure; the file is discarded. HDF5 flushes its chunk cache on close, and on a
        full disk those failing writes crash h5py (a segfault at exit): truncating first frees the room."""
        try:
            os.truncate(self.path, 0)
        except OSError:
            pass
        try:
            self.file.close()
        except Exception:  # noqa: BLE001 - the file is thrown away; the first error is the one to show
            pass


@dataclass
class OfflineDataset:
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_observations: np.ndarray
    terminals: np.ndarray
    infos: dict
    attrs: dict
    sha256: str | None = None  # of the file's bytes these arrays were read from

    def __len__(self) -> int:
        return len(self.rewards)

    @property
    def env_config(self) -> dict:
        return json.loads(self.attrs["env_config"])

    def complete_episodes(self) -> list[tuple[int, int]]:
        """(start, stop) rows of every episode that ended (a last one cut by the capacity has not)."""
        ids = self.infos["episode_id"]
        starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
        stops = np.r_[starts[1:], len(ids)]
        ended = self.infos["event"][stops - 1] != EVENT_CODES[RUNNING]
        return [(int(a), int(b)) for a, b in zip(starts[ended], stops[ended])]

    def sample(self, batch_size: int, rng: np.random.Generator):
        """A uniform random batch as torch tensors: (s, a, r, s', done)."""
        import torch  # lazy: the stats, the loader's checks and the Minari export run without torch

        idx = rng.integers(0, len(self), batch_size)
        return tuple(
            torch.from_numpy(x[idx])
            for x in (self.observations, self.actions, self.rewards, self.next_observations, self.terminals)
        )


def _fail(path, problem: str, fix: str = ""):
    raise DatasetError(f"{path}: {problem}" + (f"; {fix}" if fix else ""))


def _check_episodes(path, arrays: dict) -> None:
    """What the readers rely on: known event codes, episodes in order with steps 0, 1, 2, ...,
    an end event only on an episode's last row, and flags that agree with the events."""
    ids, steps, events = arrays["infos/episode_id"], arrays["infos/step"], arrays["infos/event"]
    unknown = np.setdiff1d(np.unique(events), list(EVENT_NAMES))
    if unknown.size:
        _fail(path, f"infos/event holds unknown code(s) {unknown.tolist()} (known: {EVENT_CODES})", "re-collect it")
    if np.any(np.diff(ids) < 0):
        _fail(path, "infos/episode_id decreases; episodes must be stored in order", "re-collect it")
    new = np.r_[True, ids[1:] != ids[:-1]]
    expected = np.arange(len(ids)) - np.maximum.accumulate(np.where(new, np.arange(len(ids)), 0))
    if not np.array_equal(steps, expected):
        _fail(path, "infos/step does not count 0, 1, 2, ... within each episode", "re-collect it")
    last = np.r_[new[1:], True]
    if np.any(events[~last] != EVENT_CODES[RUNNING]):
        _fail(path, "an episode has an end event before its last row", "re-collect it")
    terminal = np.isin(events, [EVENT_CODES[SUCCESS], EVENT_CODES[COLLISION]])
    if not (
        np.array_equal(arrays["terminals"], terminal)
        and np.array_equal(arrays["timeouts"], events == EVENT_CODES[TIMEOUT])
    ):
        _fail(path, "terminals/timeouts disagree with infos/event", "re-collect it")


# HDF5 lets a file declare any shape, and reading a dataset allocates its whole array first: so before
# anything is read, every array is checked against the bytes the file really stores for it. A filter can
# expand its stored bytes at most this much: deflate's format limit is 1032:1 (zlib.net/zlib_tech.html),
# LZF's 3-byte back reference copies at most 264 bytes (88:1); shuffle and fletcher32 do not compress.
# A real st2orl dataset reaches 108:1 (timeouts, a 500,000-row complex.h5), 5:1 overall.
FILTER_LZF = 32000  # h5py's own LZF filter (not in HDF5's h5z constants)
FILTER_EXPANSION = {
    h5py.h5z.FILTER_DEFLATE: 1032,
    FILTER_LZF: 100,
    h5py.h5z.FILTER_SHUFFLE: 1,
    h5py.h5z.FILTER_FLETCHER32: 1,
}
MAX_CHUNK_BYTES = 64 << 20  # one chunk is decompressed whole; st2orl writes ~1 MiB chunks


def _expansion(ds: h5py.Dataset) -> int | None:
    """How many bytes a stored byte of `ds` can become once read (None: a filter st2orl never writes)."""
    dcpl, ratio = ds.id.get_create_plist(), 1
    for i in range(dcpl.get_nfilters()):
        code = dcpl.get_filter(i)[0]
        if code not in FILTER_EXPANSION:
            return None
        ratio *= FILTER_EXPANSION[code]
    return ratio


def _check_sizes(path: Path, datasets: dict, reads: int) -> None:
    """Every array's declared size against what the file stores for it, and the load against this
    machine's memory, before a byte is allocated (`reads`: how many copies of the arrays a load keeps)."""
    n = datasets["rewards"].shape[0]
    stored_total, need = 0, 0
    for key, ds in datasets.items():
        if ds.shape[0] != n:
            _fail(path, f"'{key}' has {ds.shape[0]} rows, 'rewards' has {n}")
        if ds.is_virtual or ds.external:
            _fail(path, f"'{key}' keeps its data in other files (a virtual or external dataset)", "re-collect it")
        declared, stored, ratio = ds.size * ds.dtype.itemsize, ds.id.get_storage_size(), _expansion(ds)
        if ratio is None:
            _fail(path, f"'{key}' is stored with an HDF5 filter st2orl does not write", "re-collect it")
        chunk = int(np.prod(ds.chunks)) * ds.dtype.itemsize if ds.chunks else 0
        if chunk > MAX_CHUNK_BYTES:
            _fail(
                path, f"'{key}' has chunks of {chunk >> 20} MiB (at most {MAX_CHUNK_BYTES >> 20} MiB)", "re-collect it"
            )
        if declared > stored * ratio:
            _fail(
                path,
                f"'{key}' declares {n} rows ({_size(declared)}) but the file stores {_size(stored)} of it "
                "(damaged, or made to exhaust memory)",
                "re-collect it",
            )
        stored_total, need = stored_total + stored, need + declared
    if stored_total > path.stat().st_size:
        _fail(path, f"its arrays claim {_size(stored_total)}, more than the file's {_size(path.stat().st_size)}")
    free = _available_memory()
    if free is not None and need * reads > free:
        _fail(path, f"loading it needs {_size(need * reads)} of memory, this machine has {_size(free)} free")


def _size(nbytes: int) -> str:
    for unit, shift in (("GiB", 30), ("MiB", 20), ("KiB", 10)):
        if nbytes >= 1 << shift:
            return f"{nbytes / (1 << shift):.1f} {unit}"
    return f"{nbytes} B"


def _available_memory() -> int | None:
    """Bytes this process can still allocate: the kernel's MemAvailable plus free swap, or less under a
    cgroup's memory.max (a container's limit); None where /proc does not tell."""
    try:
        info = {ln.split(":")[0]: int(ln.split()[1]) << 10 for ln in Path("/proc/meminfo").read_text().splitlines()}
        free = info["MemAvailable"] + info.get("SwapFree", 0)
    except (OSError, KeyError, ValueError, IndexError):
        return None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text())
        if limit != "max":
            free = min(free, int(limit) - used)
    except (OSError, ValueError):
        pass
    return free


def _open_checks(path: Path, observations: str) -> None:
    if observations not in OBSERVATIONS:
        raise UserError(f"observations: {observations!r}; choose one of {', '.join(OBSERVATIONS)}")
    if path.is_dir():
        _fail(path, "is a folder, not a dataset file", "give the .h5 file `st2orl collect --out` wrote")
    if not path.is_file():
        _fail(path, "no such file", "collect one with `st2orl collect`")
    if not h5py.is_hdf5(path):
        _fail(path, "not an HDF5 file (or truncated before its header)")


def _header(f: h5py.File, path: Path, perceived: bool) -> tuple[dict, dict]:
    """The file's validated attributes (schema, world, scenario; the sensor when `perceived`) and its
    world config, parsed."""
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    missing = [k for k in REQUIRED_ATTRS if k not in attrs]
    if missing:
        _fail(path, f"missing attribute(s) {missing}", "not an st2orl dataset")
    if int(attrs["schema_version"]) != SCHEMA_VERSION:
        _fail(
            path,
            f"schema version {attrs['schema_version']}, this st2orl reads {SCHEMA_VERSION}",
            "re-collect it with this version",
        )
    try:
        cfg = json.loads(attrs["env_config"])
    except (json.JSONDecodeError, TypeError):
        _fail(path, "env_config attribute is not valid JSON", "not an st2orl dataset")
    if not isinstance(cfg, dict):
        _fail(path, f"env_config attribute is a JSON {type(cfg).__name__}, not an object", "not an st2orl dataset")
    try:
        world = CrowdConfig.from_dict(cfg)
    except (UserError, TypeError) as e:
        _fail(path, f"env_config attribute is not a valid world config ({e})", "re-collect it")
    if world.scenario != attrs["scenario"]:  # stats, train and export would each trust another
        _fail(
            path,
            f"env_config is for scenario '{world.scenario}' but the scenario attribute says '{attrs['scenario']}'",
            "re-collect it",
        )
    if perceived and not all(k in f for k in PERCEIVED):
        _fail(
            path,
            "holds no perceived observations",
            "collect it with a sensor (`st2orl collect --perception tracker ...`)",
        )
    if perceived:
        try:
            attrs["sensor"] = json.loads(attrs["sensor"])
        except (KeyError, json.JSONDecodeError, TypeError):
            _fail(path, "perceived observations without a valid sensor attribute", "re-collect it")
    return attrs, cfg


def dataset_header(path, observations: str = "true") -> dict:
    """A dataset's validated attributes without reading its arrays: what a command can check in a
    moment before it loads GiBs (`load_dataset` checks the same and the rest)."""
    path = Path(path)
    _open_checks(path, observations)
    try:
        with h5py.File(path, "r") as f:
            return _header(f, path, observations != "true")[0]
    except DatasetError:
        raise
    except (OSError, KeyError, RuntimeError) as e:
        _fail(path, f"corrupt or truncated HDF5 ({first_line(e)})", "re-collect it")


def load_dataset(
    path, scenario: str | None = None, human_num: int | None = None, observations: str = "true"
) -> OfflineDataset:
    """Open and validate a dataset: schema version, keys, shapes, dtypes, finite values, and (when
    given) that its scenario and number of humans match the model's. One-line DatasetError otherwise.

    `observations="perceived"` reads the sensor's stacks as `observations` and `next_observations`
    (and not the true ones, which would double the memory); "both" gives every transition twice,
    first as the sensor showed it, then as it was (2N rows, whole episodes in order in each half)."""
    path = Path(path)
    _open_checks(path, observations)
    try:
        # One open for the arrays and their digest: a file renamed onto `path` meanwhile (as `collect --force`
        # does) is neither loaded nor recorded; the bytes hashed are those read.
        with open(path, "rb") as raw, h5py.File(raw, "r") as f:
            perceived = observations != "true"
            attrs, cfg = _header(f, path, perceived)
            h = int(cfg.get("human_num") or -1)
            datasets = {}
            skip = ("observations", "next_observations") if observations == "perceived" else ()
            for key, (row_shape, dtype) in _keys(h, perceived).items():
                if key in skip:
                    continue
                if key not in f:
                    _fail(path, f"missing dataset '{key}'")
                ds = f[key]
                shape = ds.shape if isinstance(ds, h5py.Dataset) else None  # a group, or a scalar, has no rows
                if not shape or shape[1:] != row_shape:
                    _fail(path, f"'{key}' has rows of shape {shape[1:] if shape else None}, expected {row_shape}")
                if ds.dtype != dtype:
                    _fail(path, f"'{key}' has dtype {ds.dtype}, expected {np.dtype(dtype)}")
                datasets[key] = ds
            _check_sizes(path, datasets, reads=2 if observations == "both" else 1)  # before any allocation
            arrays = {key: ds[()] for key, ds in datasets.items()}
            digest = file_digest(raw)
    except DatasetError:
        raise
    except MemoryError:
        _fail(path, "does not fit in this process's memory (a ulimit or a container's limit?)")
    except (OSError, KeyError, RuntimeError) as e:
        _fail(path, f"corrupt or truncated HDF5 ({first_line(e)})", "re-collect it")

    n = len(arrays["rewards"])
    for key, a in arrays.items():
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            _fail(path, f"'{key}' contains NaN or infinite values")
    if n == 0:
        _fail(path, "holds no transitions", "collect one with `st2orl collect`")
    _check_episodes(path, arrays)
    if scenario is not None and attrs["scenario"] != scenario:
        _fail(path, f"dataset is for scenario '{attrs['scenario']}', the model is for '{scenario}'")
    if human_num is not None and h != human_num:
        _fail(path, f"dataset has {h} humans per state, the model expects {human_num}")
    true = ("observations", "next_observations")
    halves = {"true": [true], "perceived": [PERCEIVED], "both": [PERCEIVED, true]}[observations]
    join = lambda parts: parts[0] if len(parts) == 1 else np.concatenate(parts)  # noqa: E731
    obs, nxt = (join([arrays[half[j]] for half in halves]) for j in (0, 1))
    rows = {k: join([a] * len(halves)) for k, a in arrays.items() if not k.endswith("observations")}
    infos = {k.split("/", 1)[1]: v for k, v in rows.items() if k.startswith("infos/")}
    return OfflineDataset(
        obs, rows["actions"], rows["rewards"], nxt, rows["terminals"].astype(np.float32), infos, attrs, digest
    )
