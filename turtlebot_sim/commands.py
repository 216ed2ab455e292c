"""`st2orl deploy` and `st2orl sim2sim`: the PyBullet harness's commands."""


def add_commands(sub):
    """Register the harness's subcommands on the `st2orl` subparsers."""
