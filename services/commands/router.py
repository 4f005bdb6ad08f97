"""`radswarm router`: a Zenoh router in this process (ground or drone role)."""

from __future__ import annotations

import argparse

from shared.cli_args import endpoint, identifier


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
    parser.add_argument(
        "--listen",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        help="endpoint to listen on, repeatable (default tcp/127.0.0.1:7447, with --pki "
        "tls/127.0.0.1:7447)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        type=endpoint,
        default=[],
        metavar="ENDPOINT",
        help="router to dial (a drone router dials the ground router), repeatable",
    )
    secure = parser.add_argument_group("secure profile")
    secure.add_argument("--pki", metavar="DIR", help="PKI directory (radswarm pki init/issue)")
    secure.add_argument("--role", choices=["ground", "drone"], help="this router's role")
    secure.add_argument("--id", type=identifier, metavar="ID", help="its id (certificate ROLE-ID)")
    secure.add_argument("--fleet", type=identifier, metavar="F", help="the fleet it serves")
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning"])
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import datetime as dt
    import sys

    from shared.log import setup_logging
    from shared.mesh.router import run_router
    from shared.mesh.runtime import run_event_loop

    setup_logging("router", level=args.log_level)
    secure_flags = {"--role": args.role, "--id": args.id, "--fleet": args.fleet}
    if args.pki is None:
        given = [flag for flag, value in secure_flags.items() if value is not None]
        if given:
            print(f"radswarm router: {', '.join(given)} need --pki DIR", file=sys.stderr)
            return 2
        from shared.mesh.profiles import DEFAULT_ROUTER

        return run_event_loop(run_router(args.listen or [DEFAULT_ROUTER], args.connect))

    from shared.mesh.secure import secure_router_config
    from shared.pki import PkiError

    missing = [flag for flag, value in secure_flags.items() if value is None]
    if missing:
        print(f"radswarm router: --pki needs {', '.join(missing)}", file=sys.stderr)
        return 2
    listen = args.listen or ["tls/127.0.0.1:7447"]
    try:
        config = secure_router_config(
            args.pki, args.role, args.id, args.fleet, listen, args.connect,
            now=dt.datetime.now(dt.UTC),
        )  # fmt: skip
    except PkiError as error:
        print(f"radswarm router: {error}", file=sys.stderr)
        return 2
    return run_event_loop(run_router(listen, args.connect, config=config))
