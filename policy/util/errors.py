"""The one exception a user can fix. The CLI prints its message on one line and exits 2; any other
exception is a bug and keeps its traceback."""

import math
import numbers
import pickle
import re


class UserError(ValueError):
    """A mistake in the user's input (a flag, a file, a checkpoint); the message names it and the fix."""


class DatasetError(UserError):
    """A dataset file that cannot be used; the message names the file and the problem.

    Here, not in policy.data, so that code which only reads features (deployment) need not import
    the dataset layer (h5py) to raise it."""


def is_number(x) -> bool:
    """A finite real number (an int, a float or a numpy scalar), not a bool: what a number read from a file, a
    flag or a config must be."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)


class SettingError(UserError):
    """A config field's value refused. It carries the config class and the field, so that the command line
    can say the field as the flag it typed (`policy.cli.flags.user_message`); its text names Class.field."""

    def __init__(self, config: type, field: str, problem: str):
        super().__init__(f"{config.__name__}.{field}: {problem}")
        self.config, self.field, self.problem = config, field, problem


def check_count(name: str, value: int, low: int = 1, high: int | None = None, config: type | None = None) -> None:
    """One line naming `name` (a flag, or `config`'s field) unless low <= value (<= high)."""
    if value < low or (high is not None and value > high):
        bound = f">= {low}" if high is None else f"in {low}..{high}"
        if config is not None:
            raise SettingError(config, name, f"must be {bound}, got {value}")
        raise UserError(f"{name}: must be {bound}, got {value}")


def check_counts(config, **lows: int) -> None:
    """`check_count` of each field of the `config` instance named in `lows`, against its lower bound."""
    for name, low in lows.items():
        check_count(name, getattr(config, name), low, config=type(config))


def load_failure(e: Exception) -> str:
    """Why `torch.load(..., weights_only=True)` refused a file, in a few words: torch's own message is a
    paragraph (with terminal colour codes) about its pickle rules, which a cut at 120 characters leaves
    mid-word."""
    if isinstance(e, pickle.UnpicklingError):
        found = re.search(r"GLOBAL ([\w.]+)", str(e))
        what = f" ({found.group(1)})" if found else ""
        return f"it holds Python objects beyond tensors and plain data{what}, which are never unpickled"
    return first_line(e)


def first_line(e: BaseException, limit: int = 120) -> str:
    """An exception's first line for a one-line message: colour codes stripped, cut at a word."""
    line = (re.sub(r"\x1b\[[0-9;]*m", "", str(e)).strip().splitlines() or [type(e).__name__])[0]
    return line if len(line) <= limit else line[:limit].rsplit(" ", 1)[0] + " ..."
