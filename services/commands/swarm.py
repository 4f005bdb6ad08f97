"""`radswarm swarm`: the swarm brain (gradient, heading PID, spin, slots) on the mesh."""

from __future__ import annotations

import argparse
from typing import Any

from services.commands._config import Entry
from shared.cli_args import add_log_level_argument, add_pki_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Every flag of `radswarm swarm`."""
    from shared.mesh.profiles import DEFAULT_ROUTER

    parser.add_argument("--fleet", required=True, metavar="F")
    parser.add_argument("--router", metavar="ENDPOINT", help=f"default: {DEFAULT_ROUTER}")
    add_pki_arguments(parser)
    parser.add_argument("--id", help="this brain's id (default brain)")
    parser.add_argument("--estimator", metavar="{circle,lsq,kalman}", help="default: lsq")
    parser.add_argument("--sensor", metavar="{czt,clyc}",
                        help="which sensor kind the swarm follows (default czt)")  # fmt: skip
    parser.add_argument("--rate-hz", type=float, metavar="HZ", help="default: 10, in [0.5, 100]")
    parser.add_argument("--set", action="append", dest="tuning", metavar="KEY=VALUE",
                        help="controller tuning override (see docs/swarm.md)")  # fmt: skip
    add_log_level_argument(parser)


def _config_type() -> type:
    from services.swarm_ctrl.config import BrainConfig

    return BrainConfig


def _run(config: Any) -> int:
    from services.swarm_ctrl.brain import run

    return run(config)


ENTRY = Entry(add_arguments, _config_type, _run)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "swarm",
        help="run the swarm brain: fused measurements in, formation commands out (10 Hz)",
        description=(
            "Follow the fleet's mission, track members from their agents' liveliness tokens, "
            "run the swarm controller at --rate-hz on each member's latest fused measurement "
            "and publish rs/F/swarm/cmd and rs/F/swarm/state."
        ),
    )
    add_arguments(parser)
    parser.set_defaults(handler=ENTRY.handler(parser))
