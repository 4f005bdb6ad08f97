"""`radswarm router`: a Zenoh router in this process (ground or drone role)."""

from __future__ import annotations

import argparse

from services.commands._args import endpoint


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "router",
        help="run a Zenoh router (ground or drone role) in this process",
        description=(
            "Run a Zenoh router until SIGTERM/SIGINT. A ground router only listens; a drone "
            "router listens on loopback for its services and --connect's to the ground router. "
            "Use port 0 to let the OS choose; the bound endpoints are logged at start."
        ),
    )
    parser.add_argument(
        "--listen",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        help="endpoint to listen on, repeatable (default tcp/127.0.0.1:7447)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        type=endpoint,
        default=[],
        metavar="ENDPOINT",
        help="router to dial (a drone router dials the ground router), repeatable",
    )
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning"])
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import asyncio

    from shared.log import setup_logging
    from shared.mesh.profiles import DEFAULT_ROUTER
    from shared.mesh.router import run_router

    setup_logging("router", level=args.log_level)
    return asyncio.run(run_router(args.listen or [DEFAULT_ROUTER], args.connect))
