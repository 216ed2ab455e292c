"""One training run in its folder, the same for the offline, value-RL and PPO trainers.

A `Run` owns what every trainer does around its updates: the folder and its lock (`policy.util.io.run_folder`),
the resume file (refused, naming the flag and both values, when the run it holds differs), the log,
validation with keep-the-best, autosave, and SIGINT / SIGTERM / SIGHUP taken between steps and inside a
validation. A fix to any of these is made here once.

`resume.pt` holds the trainer's own parts (weights, optimisers, generators: `parts()`) beside the
run's `state`: the trainer's counters, the log, the best validation success, the wall time, and a
validation that a signal cut short (`pending`), which a resumed run repeats before it goes on.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import asdict
from pathlib import Path

import torch

from policy.runner.metrics import REWARD
from policy.util.errors import UserError, load_failure
from policy.util.interrupt import CtrlC
from policy.util.io import atomic_write, run_folder, torch_save
from policy.util.progress import progress_bar
from policy.util.settings import field_flag


def validation_row(m: dict) -> dict:
    """The validation figures every trainer logs."""
    return {
        "val_success": m["success_rate"],
        "val_collision": m["collision_rate"],
        "val_time_s": m["nav_time_s"],
        "val_reward": m[REWARD],
    }


def _leaves(d: dict, prefix: tuple = ()) -> dict:
    """{path tuple: value} of a nested dict."""
    out = {}
    for k, v in d.items():
        out.update(_leaves(v, (*prefix, k)) if isinstance(v, dict) and v else {(*prefix, k): v})
    return out


def _flag(path: tuple, configs: tuple) -> str:
    """The flag behind a leaf of a run's identity: the flag of the field of `configs` it names, but for the
    world and data (a field without a flag is said by its name)."""
    if path[0] == "env_config":
        return "--scenario (the world's config: " + ".".join(path[1:]) + ")"
    if path[-1] == "dataset_sha256":
        return "--dataset (its SHA-256)"
    flags = (field_flag(c, str(path[-1])) for c in configs)
    return next((f for f in flags if f), str(path[-1]))


def _short(v):
    return v[:12] + "..." if isinstance(v, str) and len(v) == 64 else v


def identity_diff(theirs: dict, mine: dict, configs: tuple = ()) -> str:
    """'--beta: 100 there, 30 now, ...' for every leaf that differs; `configs`: the classes whose fields
    the identity holds, for their flags."""
    a, b = _leaves(theirs), _leaves(mine)
    return ", ".join(
        f"{_flag(k, configs)}: {_short(a.get(k))!r} there, {_short(b.get(k))!r} now"
        for k in sorted(a.keys() | b.keys(), key=str)
        if a.get(k) != b.get(k)
    )


class Run:
    """`with Run(...) as run:` holds the folder; `run.state` holds `counters` (or the resumed values),
    `run.saved` the resume file's dict (empty for a new run). The trainer then calls `run.start(parts,
    measure, keep)` once its own state is restored, `run.check_stop(where)` between steps,
    `run.validate(head)` at its validation points and `run.autosave()`; a run that ends without an
    error is saved on the way out."""

    def __init__(
        self,
        out,
        *,
        resume: bool,
        force: bool,
        version: int,
        key: str,
        identity: dict,
        counters: dict,
        budget: tuple[str, int, str],
        save_every_s: float = 120.0,
        map_location: str = "cpu",
        configs: tuple = (),
    ):
        self.out, self.resume, self.force, self.configs = Path(out), resume, force, configs
        self.version, self.key, self.identity = version, key, identity
        self.budget, self.save_every_s, self.map_location = budget, save_every_s, map_location
        self.state = {**counters, "best": -1.0, "wall_s": 0.0, "log": [], "pending": None}
        self.saved: dict = {}
        self.ctrl_c = CtrlC()
        self.parts: Callable[[], dict] = dict
        self.measure: Callable | None = None
        self.keep: Callable[[], None] | None = None
        self.tail: Callable[[], dict] = dict

    @property
    def file(self) -> Path:
        return self.out / "resume.pt"

    def __enter__(self) -> Run:
        with ExitStack() as stack:  # a failure here releases what was taken
            stack.enter_context(run_folder(self.out, self.resume, self.force))
            if self.resume:
                self._load()
            self._t0 = time.monotonic() - self.state["wall_s"]
            self.last_save = time.monotonic()
            stack.enter_context(self.ctrl_c)
            self._held = stack.pop_all()
        return self

    def __exit__(self, kind, exc, tb) -> None:
        with self._held:  # the signals, then the folder's lock, even if the last save fails
            if kind is None:
                self.save()

    def _load(self) -> None:
        try:
            saved = torch.load(self.file, map_location=self.map_location, weights_only=True)
        except Exception as e:
            raise UserError(f"--resume: {self.file} cannot be read ({load_failure(e)}); --force starts over") from None
        if not isinstance(saved, dict) or saved.get("resume_version") != self.version or self.key not in saved:
            raise UserError(
                f"--resume: {self.file} is not a resume file of this st2orl version and --algo; --force starts over"
            )
        counter, limit, flag = self.budget
        if saved["run"] != self.identity:
            diff = identity_diff(saved["run"], self.identity, self.configs)
            raise UserError(
                f"--resume: {self.file} was made with another training config ({diff}); "
                f"pass the same flags ({flag} may grow), or --force to start over"
            )
        if saved["state"][counter] > limit:
            raise UserError(f"--resume: {self.file} is at {counter} {saved['state'][counter]}, past {flag} {limit}")
        self.saved, self.state = saved, {"pending": None, **saved["state"]}

    def clock(self) -> float:
        """Seconds of this run's wall time, resumed runs included."""
        return round(time.monotonic() - self._t0, 1)

    def save(self) -> None:
        """The log first: a kill between the two leaves the log ahead of resume.pt, whose state holds
        the log as of its own point, so a resumed run rewrites it."""
        self.state["wall_s"] = self.clock()
        log = self.state["log"]
        atomic_write(self.out / "log.jsonl", lambda tmp: tmp.write_text("".join(json.dumps(r) + "\n" for r in log)))
        resume = {"resume_version": self.version, "run": self.identity, "state": self.state, **self.parts()}
        torch_save(resume, self.file)
        self.last_save = time.monotonic()

    def autosave(self, now: bool = False) -> None:
        """Save when asked or when `save_every_s` has passed since the last save."""
        if now or time.monotonic() - self.last_save > self.save_every_s:
            self.save()

    def start(self, parts: Callable[[], dict], measure: Callable, keep: Callable[[], None], tail=dict) -> None:
        """What the trainer saves (`parts()`), how it validates (`measure(stop)` returns the metrics,
        stopping when `stop()` is true), how it keeps a new best (`keep()`) and what its validation
        rows add (`tail()`); then the validation a signal cut short, if any."""
        self.parts, self.measure, self.keep, self.tail = parts, measure, keep, tail
        if self.state["pending"] is not None:
            self.validate(self.state["pending"])

    def check_stop(self, where: str) -> None:
        """Between two steps: after SIGINT, SIGTERM or SIGHUP, save and stop."""
        if self.ctrl_c.hit:
            self.save()
            raise KeyboardInterrupt(f"saved at {where}; continue with --resume")

    def validate(self, head: dict) -> dict:
        """Validation success now: the log row `head` + the figures + `tail()` + the wall time, and
        the policy kept if it is the best so far. A signal during it stops within a step; the saved
        run repeats this validation when resumed."""
        self.state["pending"] = head
        try:
            m = self.measure(lambda: self.ctrl_c.hit)
        except KeyboardInterrupt:
            if not self.ctrl_c.hit:
                raise
            self.save()
            raise KeyboardInterrupt("saved during a validation; continue with --resume, which repeats it") from None
        row = {**head, **validation_row(m), **self.tail(), "wall_s": self.clock()}
        self.state["log"].append(row)
        self.state["pending"] = None
        if m["success_rate"] > self.state["best"]:
            self.state["best"] = m["success_rate"]
            self.keep()
        self.save()
        return row

    def log(self, row: dict) -> None:
        self.state["log"].append({**row, "wall_s": self.clock()})

    def progress(self, total: int, initial: int, desc: str, unit: str, enabled: bool, **kw):
        return progress_bar(
            total=total, initial=initial, desc=desc, unit=unit, disable=not enabled, smoothing=0.05, **kw
        )


def online_run(out, cfg, env, *, key: str, budget: tuple[str, str, str], counters: dict, version: int, **kw) -> Run:
    """The Run of an online trainer, whose identity is its config and the world's; `budget` is
    (the config's field, the state's counter, the flag), and that field may grow on resume."""
    field, counter, flag = budget
    mine = {k: v for k, v in asdict(cfg).items() if k not in (field, "save_every_s")}
    return Run(
        out,
        version=version,
        key=key,
        identity={key: mine, "env_config": env.to_dict()},
        counters=counters,
        budget=(counter, getattr(cfg, field), flag),
        save_every_s=cfg.save_every_s,
        configs=(type(cfg),),
        **kw,
    )
