"""Config fields that are also command-line flags: declared once, on the field.

`safenight train` builds `--field-name` for every field declared with `flag(...)` (its type
from the field's annotation, its help from here), so a new switch is one line in
`policy/config.py` and nothing in the command.
"""

from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Any, NamedTuple, get_args, get_type_hints


def flag(default: Any, help: str, metavar: str | None = None) -> Any:
    """A config field that `safenight train` sets with `--field-name` (unset: the preset's
    value); the flag's type is the field's, its help this text."""
    return field(default=default, metadata={"flag": help, "metavar": metavar})


class Flag(NamedTuple):
    name: str  # the field's
    kind: type  # int, float, str or bool (a `--x/--no-x` switch)
    help: str
    metavar: str | None


def flag_fields(cls: type) -> tuple[Flag, ...]:
    """The fields of config class `cls` declared with `flag(...)`, in their order."""
    hints = get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if "flag" in f.metadata:
            kind = next((a for a in get_args(hints[f.name]) if a is not type(None)), hints[f.name])
            out.append(Flag(f.name, kind, f.metadata["flag"], f.metadata["metavar"]))
    return tuple(out)
