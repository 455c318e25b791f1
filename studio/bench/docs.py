"""`safenight bench TARGET --docs FILE`: one bench's figures as a dated section of a Markdown
file (docs/benchmarks.md), replacing that target's earlier section and keeping the others.

A section sits between `<!-- bench:TARGET -->` and `<!-- /bench:TARGET -->`, so a rerun
finds it whatever was written around it; the figures are a table of dotted keys.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

HEADER = (
    "# Benchmarks\n\n"
    "Each section is the last run of one `safenight bench TARGET --docs docs/benchmarks.md`: "
    "when, on what machine, and its figures (the JSON the command prints, flattened). Compare "
    "figures only within one section, or across sections measured on the same machine.\n"
)


def flatten(figures: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(dotted key, value) for every leaf of nested dicts; lists stay whole."""
    for key, value in figures.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            yield from flatten(value, name + ".")
        else:
            yield name, value


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    text = value if isinstance(value, str) else json.dumps(value)
    return text.replace("|", "\\|")


def section(target: str, command: str, figures: Mapping[str, Any], machine: str) -> str:
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    rows = "\n".join(f"| `{k}` | {_cell(v)} |" for k, v in flatten(figures))
    return (
        f"<!-- bench:{target} -->\n## `safenight bench {target}`\n\n"
        f"Measured {when} on {machine} by `{command}`.\n\n"
        f"| figure | value |\n|---|---|\n{rows}\n<!-- /bench:{target} -->\n"
    )


def write(path: Path, target: str, command: str, figures: Mapping[str, Any], machine: str) -> None:
    """Put `target`'s section into the Markdown file at `path` (created with a header)."""
    new = section(target, command, figures, machine)
    text = path.read_text() if path.exists() else HEADER
    pattern = re.compile(
        rf"<!-- bench:{re.escape(target)} -->\n.*?<!-- /bench:{re.escape(target)} -->\n", re.S
    )
    if pattern.search(text):
        text = pattern.sub(lambda _: new, text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + new
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)  # a reader never sees half a file
