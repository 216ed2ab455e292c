"""Flags generated from config dataclasses: a setting's name, type, default and help are written once,
in its config's field (`policy.util.settings.setting`), and its flag is made here, with its inverse
(`command_line`); a config's refusal of a field is said as that flag (`user_message`)."""

from __future__ import annotations

import argparse
import math
import types
import typing

from policy.util.errors import SettingError, UserError
from policy.util.settings import field_flag, flag_of, settings_of


def count(text: str) -> int:
    """argparse type of an integer flag that also takes 5e5 or 500_000."""
    try:
        value = float(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(value)


def metres(text: str) -> float:
    """argparse type of a distance flag: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0 (m), got {text!r}")
    return value


_TYPES = {int: count, float: float, str: str}


def _none_or(kind):
    """argparse type of an optional setting: a value, or `none`."""

    def parse(text: str):
        return None if text.lower() == "none" else _TYPES[kind](text)

    parse.__name__ = _TYPES[kind].__name__  # argparse names the type in its "invalid float value" message
    return parse


def _parser_of(kind):
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        (inner,) = (a for a in typing.get_args(kind) if a is not type(None))
        return _none_or(inner)
    return _TYPES[kind]


def add_settings(group, cls, defaults: dict | None = None) -> None:
    """A flag per setting of `cls`. A flag not given leaves its field out of the namespace, so that the
    config's own default applies; `defaults`: a command's own defaults where they differ from the config's."""
    hints = typing.get_type_hints(cls)
    for f in settings_of(cls):
        meta, kind, flag = f.metadata, hints[f.name], flag_of(f)
        own = (defaults or {}).get(f.name, argparse.SUPPRESS)
        kw = {"dest": f.name, "default": own, "help": meta["help"]}
        if kind is bool:
            kw["action"] = "store_false" if meta["negate"] else "store_true"
        else:
            kw.update(type=_parser_of(kind), choices=meta["choices"])
            if not meta["choices"]:
                kw["metavar"] = flag[2:].replace("-", "_").upper()
            default = f.default if own is argparse.SUPPRESS else own
            if default is not None:
                shown = f"{default:g}" if isinstance(default, float) else str(default)
                help = kw["help"] if "{default}" in kw["help"] else kw["help"] + " (default {default})"
                kw["help"] = help.format(default=shown)
        group.add_argument(flag, **kw)


def given(args: argparse.Namespace, cls) -> dict:
    """The settings of `cls` that this command line gave, by field name."""
    return {f.name: getattr(args, f.name) for f in settings_of(cls) if hasattr(args, f.name)}


def given_flags(args: argparse.Namespace, cls) -> list[str]:
    """The flags of `cls`'s settings that this command line set off the config's default."""
    return [flag_of(f) for f in settings_of(cls) if getattr(args, f.name, f.default) != f.default]


def command_line(cls, values: dict) -> list[str]:
    """The flags that give `values` (a config's to_dict()): `add_settings`'s inverse, defaults left out."""
    out = []
    for f in settings_of(cls):
        value = values.get(f.name, f.default)
        if value == f.default:
            continue
        if isinstance(value, bool):
            out.append(flag_of(f))  # a bool off its default is its flag, store_true or store_false alike
        else:
            out += [flag_of(f), "none" if value is None else str(value)]
    return out


def user_message(e: UserError) -> str:
    """A user error's line: a config's refused field said as the flag that set it."""
    flag = field_flag(e.config, e.field) if isinstance(e, SettingError) else None
    return f"{flag}: {e.problem}" if flag else str(e)
