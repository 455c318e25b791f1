"""`safenight ...`: thin sub-commands (parse, call, print). The only module that prints.

Each sub-command lives in `studio/commands/<name>.py` with a `register(subparsers)` function;
heavy imports (MuJoCo, torch) happen inside the command, so `safenight --help` is instant.
Errors a user can fix (the packages' roots: `StudioError`, `RecorderError`, `PolicyError`,
`SafetyError`) print one line and exit 2; anything else is a bug and prints its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from studio import __version__

COMMAND_MODULES: tuple[str, ...] = (
    "studio.commands.studio_cmd",
    "studio.commands.snapshot",
    "studio.commands.bench",
    "studio.commands.dataset",
    "studio.commands.collect",
    "studio.commands.train",
    "studio.commands.eval",
    "studio.commands.analysis",
    "studio.commands.reproduce",
    "studio.commands.improve",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse's own errors: one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="safenight", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"safenight {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    from policy.config import PolicyError
    from policy.safety.errors import SafetyError
    from recorder.errors import RecorderError
    from studio.errors import StudioError

    try:
        return int(args.func(args) or 0)
    except (StudioError, RecorderError, PolicyError, SafetyError) as exc:
        print(f"safenight {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
