"""`radswarm router`: a Zenoh router in this process (ground or drone role)."""

from __future__ import annotations

import argparse
from typing import Any

from services.commands._config import Entry
from shared.cli_args import add_log_level_argument


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Every flag of `radswarm router`."""
    parser.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="endpoint to listen on, repeatable (default tcp/127.0.0.1:7447, with --pki "
        "tls/127.0.0.1:7447)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="router to dial (a drone router dials the ground router), repeatable",
    )
    secure = parser.add_argument_group("secure profile")
    secure.add_argument("--pki", metavar="DIR", help="PKI directory (radswarm pki init/issue)")
    secure.add_argument("--role", metavar="{ground,drone}", help="this router's role")
    secure.add_argument("--id", metavar="ID", help="its id (certificate ROLE-ID)")
    secure.add_argument("--fleet", metavar="F", help="the fleet it serves")
    add_log_level_argument(parser)


def _config_type() -> type:
    from shared.mesh.router_config import RouterConfig

    return RouterConfig


def run(config: Any) -> int:
    """Run the router of `config` (a `RouterConfig`) until SIGTERM/SIGINT."""
    import datetime as dt
    import sys

    from shared.log import setup_logging
    from shared.mesh.router import run_router
    from shared.mesh.runtime import run_event_loop

    setup_logging("router", level=config.log_level)
    connect = list(config.connect)
    if config.pki is None:
        from shared.mesh.profiles import DEFAULT_ROUTER

        return run_event_loop(run_router(list(config.listen or [DEFAULT_ROUTER]), connect))

    from shared.mesh.secure import secure_router_config
    from shared.pki import PkiError

    listen = list(config.listen or ["tls/127.0.0.1:7447"])
    try:
        zenoh_config = secure_router_config(
            config.pki, config.role, config.id, config.fleet, listen, connect,
            now=dt.datetime.now(dt.UTC),
        )  # fmt: skip
    except PkiError as error:
        print(f"radswarm router: {error}", file=sys.stderr)
        return 2
    return run_event_loop(run_router(listen, connect, config=zenoh_config))


ENTRY = Entry(add_arguments, _config_type, run)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "router",
        help="run a Zenoh router (ground or drone role) in this process",
        description=(
            "Run a Zenoh router until SIGTERM/SIGINT. A ground router only listens; a drone "
            "router listens on loopback for its services and --connect's to the ground router. "
            "Use port 0 to let the OS choose; the bound endpoints are logged at start. With "
            "--pki the router runs the secure profile: tls/ endpoints only, mutual TLS with the "
            "fleet CA and access control by certificate (docs/security.md)."
        ),
    )
    add_arguments(parser)
    parser.set_defaults(handler=ENTRY.handler(parser))
