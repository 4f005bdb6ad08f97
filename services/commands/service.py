"""`radswarm service NAME --config FILE`: run a deployed service from its node's config file.

This is what the systemd units start. NAME is a drone service (`router`, `sensor-czt`,
`sensor-clyc`, `fusion`, `agent`, reading `drone.toml`) or a ground service (`ground-router`,
`brain`, `ground-station`, reading `ground.toml`). The file becomes the flags of the ordinary
verb (`shared.node_config.service_argv`); a table's `args` list adds any other flag of that
verb, and `--set` overrides a value of the file (`--set fusion.max_gap_s=0.5`). The verbs
themselves and their flags are unchanged.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NODE_SERVICES = (
    "router", "sensor-czt", "sensor-clyc", "fusion", "agent",
    "ground-router", "brain", "ground-station",
)  # fmt: skip
"""Kept literal here so `--help` needs no import of the config module (same as SERVICES)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "service",
        help="run a deployed service from /etc/radswarm/{drone,ground}.toml (systemd units)",
        description=(
            "Run service NAME with its settings from --config (drone.toml for router, "
            "sensor-czt, sensor-clyc, fusion, agent; ground.toml for ground-router, brain, "
            "ground-station). A table's args list adds more flags of the verb; --set overrides "
            "a value of the file. --print shows the resulting command instead of running it."
        ),
    )
    parser.add_argument(
        "name", choices=NODE_SERVICES, metavar="NAME", help=", ".join(NODE_SERVICES)
    )
    parser.add_argument("--config", required=True, type=Path, metavar="FILE")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="override a config value (dotted.key=TOML value)",
    )  # fmt: skip
    parser.add_argument("--print", action="store_true", help="print the verb and flags, do not run")
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import os
    import shlex
    import sys

    from services.cli import build_parser
    from shared.config import ConfigError
    from shared.node_config import load_node_config, service_argv

    state_directory = os.environ.get("STATE_DIRECTORY", "").split(":")[0]
    try:
        config = load_node_config(args.name, args.config, tuple(args.set))
        argv = service_argv(args.name, config, state_directory)
    except ConfigError as error:
        print(f"radswarm service {args.name}: {error}", file=sys.stderr)
        return 2
    if args.print:
        print(shlex.join(["radswarm", *argv]))
        return 0
    parser = build_parser()
    try:
        verb_args = parser.parse_args(argv)
    except SystemExit as exit_:
        print(
            f"radswarm service {args.name}: the flags from {args.config} were rejected "
            f"(radswarm {shlex.join(argv)})",
            file=sys.stderr,
        )
        return int(exit_.code or 2)
    return int(verb_args.handler(verb_args) or 0)
