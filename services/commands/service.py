"""`radswarm service NAME --config FILE`: run a deployed service from its node's config file.

This is what the systemd units start. NAME is a drone service (`router`, `sensor-czt`,
`sensor-clyc`, `fusion`, `agent`, reading `drone.toml`) or a ground service (`ground-router`,
`brain`, `ground-station`, reading `ground.toml`). The file's values for that service
(`shared.node_config.node_service`) and its table's `args` (any other flag of the ordinary
verb) are validated into the same config the verb's flags build, and the service runs with
it; `--set` overrides a value of the file (`--set fusion.max_gap_s=0.5`).
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

NODE_SERVICES = (
    "router", "sensor-czt", "sensor-clyc", "fusion", "agent",
    "ground-router", "brain", "ground-station",
)  # fmt: skip
"""Kept literal here so `--help` needs no import of the config module (same as SERVICES)."""

ENTRIES: dict[str, tuple[str, str]] = {
    "router": ("services.commands.router", "ENTRY"),
    "sensor-czt": ("services.commands.sensor", "CZT"),
    "sensor-clyc": ("services.commands.sensor", "CLYC"),
    "fusion": ("services.commands.fusion", "ENTRY"),
    "agent": ("services.commands.agent", "ENTRY"),
    "ground-router": ("services.commands.router", "ENTRY"),
    "brain": ("services.commands.swarm", "ENTRY"),
    "ground-station": ("services.commands.ground", "ENTRY"),
}
"""Service name → the command module and its `Entry` (flags, config type, run)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "service",
        help="run a deployed service from /etc/radswarm/{drone,ground}.toml (systemd units)",
        description=(
            "Run service NAME with its settings from --config (drone.toml for router, "
            "sensor-czt, sensor-clyc, fusion, agent; ground.toml for ground-router, brain, "
            "ground-station). A table's args list adds more flags of the verb; --set overrides "
            "a value of the file. --print shows the resulting configuration instead of "
            "running it."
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
    parser.add_argument(
        "--print", action="store_true",
        help="print the service's validated configuration as JSON, do not run",
    )  # fmt: skip
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import os
    import sys

    import msgspec

    from services.commands._config import Entry, config_from_node
    from shared.cli_args import check_pki_dir
    from shared.config import ConfigError
    from shared.mesh.secure import ENV_IDENTITY, ENV_PKI
    from shared.node_config import load_node_config, node_service

    module_name, entry_name = ENTRIES[args.name]
    entry: Entry = getattr(importlib.import_module(module_name), entry_name)
    state_directory = os.environ.get("STATE_DIRECTORY", "").split(":")[0]
    where = str(args.config)
    environment: dict[str, str] = {}
    try:
        node_config = load_node_config(args.name, args.config, tuple(args.set))
        node = node_service(args.name, node_config, state_directory)
        if node.pki is not None:  # where the runtime's session factory reads them
            environment = {ENV_PKI: node.pki, ENV_IDENTITY: node.identity or ""}
            os.environ.update(environment)
        config = config_from_node(
            entry.config_type(), node.fields, node.keys, node.table, node.args,
            entry.add_arguments, where,
        )  # fmt: skip
        if node.pki is not None and not args.print:
            try:
                check_pki_dir(node.pki)
            except ValueError as error:
                raise ConfigError(f"{where}: security.pki: {error}") from None
    except ConfigError as error:
        print(f"radswarm service {args.name}: {error}", file=sys.stderr)
        return 2
    if args.print:
        shown = {"service": args.name, "config": config, "environment": environment}
        print(msgspec.json.encode(shown).decode())
        return 0
    return entry.run(config)
