"""Config fields that are also command-line settings.

A field made by `setting` carries its help (and its flag, where the flag is not the field's name) in
its metadata; `policy.cli.flags` generates the flag from it, so a setting is written once, in its
config. Configs validate with field names, and the CLI says each as its flag (`policy.cli.flags.FIELD_FLAGS`).
"""

from __future__ import annotations

from dataclasses import MISSING, field, fields


def setting(default=MISSING, help: str = "", *, flag: str | None = None, negate: bool = False, choices=None, **kw):
    """A dataclass field with a command-line flag, `--name-with-dashes` unless `flag` names another.
    `negate`: a bool that is True by default and whose flag turns it off (ego_history, `--raw-history`)."""
    return field(default=default, metadata={"help": help, "flag": flag, "negate": negate, "choices": choices}, **kw)


def flag_of(f) -> str:
    """The flag of a dataclass field made by `setting`."""
    return f.metadata["flag"] or "--" + f.name.replace("_", "-")


def settings_of(cls) -> list:
    """The fields of `cls` that are command-line settings, in declaration order."""
    return [f for f in fields(cls) if "help" in f.metadata]
