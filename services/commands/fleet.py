"""`radswarm fleet up FLEET.toml`: start a fleet file's processes (or one host's part)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "fleet",
        help="run a fleet from a fleet file (the same description for real and emulated)",
        description="Fleet files describe drones, services, endpoints and devices.",
    )
    sub = parser.add_subparsers(dest="fleet_verb", metavar="SUBVERB")
    sub.required = True
    up = sub.add_parser(
        "up",
        help="start the fleet file's processes until Ctrl-C",
        description=(
            "Start the processes a fleet file describes: all of them, or with --only one "
            "host's part ('ground' or a UAS id, e.g. on a drone's companion computer). "
            "Example: deploy/fleet/fleet.toml."
        ),
    )
    up.add_argument("fleet_file", type=Path, metavar="FLEET.toml")
    up.add_argument("--only", metavar="PART", help="'ground' or one UAS id")
    up.add_argument("--logs", type=Path, default=Path("fleet-logs"), metavar="DIR")
    up.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import sys

    from services.fleet.fleetfile import load_fleet
    from services.fleet.up import plan, run_fleet
    from shared.config import ConfigError
    from shared.mesh.runtime import run_event_loop

    try:
        fleet, base = load_fleet(args.fleet_file)
        plan(fleet, base, args.only)
    except (ConfigError, ValueError) as error:
        print(f"radswarm fleet up: {error}", file=sys.stderr)
        return 2
    return run_event_loop(run_fleet(fleet, base, args.only, args.logs))
