"""Config fields that are also command-line settings.

A field made by `setting` carries its help (and its flag, where the flag is not the field's name) in
its metadata; `policy.cli.flags` generates the flag from it, so a setting is written once, in its
config. A config refuses a value with a `SettingError` naming its class and field, which the command
line says as the flag (`policy.cli.flags.user_message`).
"""

from __future__ import annotations

from dataclasses import MISSING, field, fields


def setting(default=MISSING, help: str | None = None, *, flag: str | None = None, negate: bool = False, choices=None):
    """A dataclass field with a command-line flag, `--name-with-dashes` unless `flag` names another.
    With `help` the flag is generated from it (`settings_of`); without, the flag is written by hand and
    the field only says which flag it is. `negate`: a bool that is True by default and whose flag turns
    it off (ego_history, `--raw-history`)."""
    if negate and default is not True:
        raise ValueError("setting: a negated flag turns off a field that is True by default")
    return field(default=default, metadata={"help": help, "flag": flag, "negate": negate, "choices": choices})


def flag_of(f) -> str | None:
    """The flag of a dataclass field made by `setting`; None for any other field."""
    if "flag" not in f.metadata:
        return None
    return f.metadata["flag"] or "--" + f.name.replace("_", "-")


def field_flag(cls, name: str) -> str | None:
    """The flag of `cls`'s field `name`, or None."""
    return next((flag_of(f) for f in fields(cls) if f.name == name), None)


def settings_of(cls) -> list:
    """The fields of `cls` whose flags are generated from them, in declaration order."""
    return [f for f in fields(cls) if f.metadata.get("help") is not None]
