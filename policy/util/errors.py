"""The one exception a user can fix. The CLI prints its message on one line and exits 2; any other
exception is a bug and keeps its traceback."""


class UserError(ValueError):
    """A mistake in the user's input (a flag, a file, a checkpoint); the message names it and the fix."""


class DatasetError(UserError):
    """A dataset file that cannot be used; the message names the file and the problem.

    Here, not in policy.data, so that code which only reads features (deployment) need not import
    the dataset layer (h5py) to raise it."""


def check_count(flag: str, value: int, low: int = 1, high: int | None = None) -> None:
    """One line naming `flag` unless low <= value (<= high)."""
    if value < low or (high is not None and value > high):
        bound = f">= {low}" if high is None else f"in {low}..{high}"
        raise UserError(f"{flag}: must be {bound}, got {value}")
