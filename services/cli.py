"""The `radswarm` command line: one verb per module in `services.commands`.

Each module there defines `register(subparsers)`, adding its parser and setting
`handler` (a callable taking the parsed namespace and returning an exit code).
Discovery keeps verbs independent: adding a verb never edits this file. Modules
import their heavy dependencies inside their handlers so `--help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

from services import commands
from shared.lifeline import die_with_parent


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every verb found in `services.commands`."""
    parser = argparse.ArgumentParser(
        prog="radswarm",
        description="Radiation mapping with drone swarms over Eclipse Zenoh.",
    )
    subparsers = parser.add_subparsers(dest="verb", metavar="VERB")
    subparsers.required = True
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `radswarm` console script; returns the process exit code."""
    die_with_parent(os.environ)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
