"""Flags generated from config dataclasses: a setting's name, type, default and help are written once,
in its config's field (`policy.util.settings.setting`), and its flag is made here, with its inverse
(`command_line`) and the field -> flag map that the CLI's messages use."""

from __future__ import annotations

import argparse
import types
import typing

from policy.util.settings import flag_of, settings_of


def count(text: str) -> int:
    """argparse type of an integer flag that also takes 5e5 or 500_000."""
    try:
        value = float(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not value.is_integer():
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(value)


_TYPES = {int: count, float: float, str: str}

# Configs name their fields in their errors (`tau: ...`, `DetectorConfig.max_range ...`); the user typed
# a flag. Each generated flag enters here as its parser is built; these few are the fields behind
# hand-written flags of evaluate, collect and deploy.
FIELD_FLAGS = {
    "safety_space": "--safety-space",
    "CameraConfig.width": "--width",
    "CameraConfig.height": "--height",
    "DeployConfig.frames_per_step": "--frames-per-step",
}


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
    config's own default applies; `defaults`: a command's own defaults where they differ (shown in --help)."""
    hints = typing.get_type_hints(cls)
    for f in settings_of(cls):
        default = (defaults or {}).get(f.name, f.default)
        meta, kind = f.metadata, hints[f.name]
        flag = flag_of(f)
        kw = {"dest": f.name, "default": argparse.SUPPRESS, "help": meta["help"]}
        if kind is bool:
            kw["action"] = "store_false" if meta["negate"] else "store_true"
        else:
            kw.update(type=_parser_of(kind), choices=meta["choices"])
            if not meta["choices"]:
                kw["metavar"] = flag[2:].replace("-", "_").upper()
            if default is not None:
                shown = f"{default:g}" if isinstance(default, float) else str(default)
                help = kw["help"] if "{default}" in kw["help"] else kw["help"] + " (default {default})"
                kw["help"] = help.format(default=shown)
        for name in (f.name, f"{cls.__name__}.{f.name}"):
            if FIELD_FLAGS.setdefault(name, flag) != flag:
                raise AssertionError(f"{cls.__name__}.{f.name}: flagged {flag} here, {FIELD_FLAGS[name]} elsewhere")
        group.add_argument(flag, **kw)


def given(args: argparse.Namespace, cls) -> dict:
    """The settings of `cls` that this command line gave, by field name."""
    return {f.name: getattr(args, f.name) for f in settings_of(cls) if hasattr(args, f.name)}


def given_flags(args: argparse.Namespace, cls) -> list[str]:
    """The flags of `cls`'s settings that this command line gave."""
    return [flag_of(f) for f in settings_of(cls) if hasattr(args, f.name)]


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


def user_message(message: str) -> str:
    """A config's error with its field said as its flag."""
    for name, flag in FIELD_FLAGS.items():
        if message.startswith(name) and not message[len(name) : len(name) + 1].isidentifier():
            return flag + message[len(name) :]
    return message
