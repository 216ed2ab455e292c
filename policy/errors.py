"""The one exception a user can fix. The CLI prints its message on one line and exits 2; any other
exception is a bug and keeps its traceback."""


class UserError(ValueError):
    """A mistake in the user's input (a flag, a file, a checkpoint); the message names it and the fix."""
