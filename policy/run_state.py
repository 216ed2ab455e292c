"""What both trainers (offline `policy.train`, online `policy.algos.value_rl`) do with their run
folder's `resume.pt` and `log.jsonl`: read them back with one-line errors, and write them
atomically, the log first, at validation points and every few minutes between."""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

from policy.errors import UserError
from policy.io import atomic_write, torch_save
from policy.metrics import REWARD


def load_resume(path: Path, version: int, key: str, map_location: str = "cpu") -> dict:
    """The resume file's dict; it must hold `key` (the trainer's own state) and our `version`."""
    try:
        saved = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:
        raise UserError(f"--resume: {path} is damaged ({str(e).splitlines()[0][:100]}); --force starts over") from None
    if not isinstance(saved, dict) or saved.get("resume_version") != version or key not in saved:
        raise UserError(f"--resume: {path} is not a resume file of this st2orl version and --algo; --force starts over")
    return saved


def load_matching(path: Path, version: int, key: str, run: dict, same: str) -> dict:
    """`load_resume`, refused unless the file's `run` (what a resumed run must share) equals `run`;
    `same` names the flags to repeat."""
    saved = load_resume(path, version, key)
    if saved["run"] != run:
        raise UserError(
            f"--resume: {path} was made with another training config; pass the same {same}, or --force to start over"
        )
    return saved


def save_run(folder: Path, log: list[dict], state: dict) -> None:
    """The log first: a kill between the two leaves rows past the checkpoint, which resume drops."""
    atomic_write(folder / "log.jsonl", lambda tmp: tmp.write_text("".join(json.dumps(r) + "\n" for r in log)))
    torch_save(state, folder / "resume.pt")


class Autosave:
    """`save()` when asked (`now=True`, at validation points) or when `every_s` has passed since the last."""

    def __init__(self, save, every_s: float):
        self.save, self.every_s, self.last = save, every_s, time.monotonic()

    def __call__(self, now: bool = False) -> None:
        if now or time.monotonic() - self.last > self.every_s:
            self.save()
            self.last = time.monotonic()


def validation_row(m: dict) -> dict:
    """The validation figures both trainers log."""
    return {
        "val_success": m["success_rate"],
        "val_collision": m["collision_rate"],
        "val_time_s": m["nav_time_s"],
        "val_reward": m[REWARD],
    }
