"""`radswarm ls`: what is alive now, from liveliness tokens."""

from __future__ import annotations

import argparse

from shared.cli_args import add_pki_arguments, endpoint, identifier


def register(subparsers: argparse._SubParsersAction) -> None:
    from shared.mesh.profiles import DEFAULT_ROUTER

    parser = subparsers.add_parser(
        "ls",
        help="list fleets, UAS, services and plugged sensors that are alive now",
        description=(
            "Query the liveliness tokens under rs/** (or rs/FLEET/**) and print one line per "
            "fleet, UAS, service and plugged sensor. Tokens vanish within milliseconds of a "
            "process dying, and within the 1 s lease of a silent link."
        ),
    )
    parser.add_argument("--router", type=endpoint, default=DEFAULT_ROUTER, metavar="ENDPOINT")
    add_pki_arguments(parser)
    parser.add_argument("--fleet", type=identifier, metavar="F", help="only this fleet")
    parser.add_argument("--timeout", type=float, default=2.0, metavar="S", help="query timeout")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import json
    import sys

    import zenoh

    from shared import keys
    from shared.mesh.inventory import build_inventory
    from shared.mesh.secure import service_config_factory
    from shared.pki import PkiError

    selector = keys.fleet_all(args.fleet) if args.fleet else f"{keys.ROOT}/**"
    try:
        session = zenoh.open(service_config_factory(args.router)())
    except (zenoh.ZError, PkiError) as error:
        print(f"radswarm ls: cannot reach router {args.router}: {error}", file=sys.stderr)
        return 2
    try:
        token_keys = [
            str(reply.ok.key_expr)
            for reply in session.liveliness().get(selector, timeout=args.timeout)
            if reply.ok is not None
        ]
    finally:
        session.close()
    inventory = build_inventory(token_keys)
    if args.json:
        print(json.dumps(inventory.to_dict()))
    else:
        for line in inventory.lines():
            print(line)
    return 0
