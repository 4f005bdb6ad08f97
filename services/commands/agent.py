"""`radswarm agent`: the per-UAS agent (mission and swarm commands → autopilot setpoints).

Only argparse here at import time: the service module (zenoh, pymavlink) is imported by the
handler.
"""

from __future__ import annotations

import argparse
from typing import Any

from services.commands._config import Entry
from shared.cli_args import add_onboard_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Every flag of `radswarm agent`."""
    parser.add_argument(
        "--autopilot", required=True, metavar="URL",
        help="MAVLink connection string of the autopilot, e.g. udpout:127.0.0.1:5762",
    )  # fmt: skip
    add_onboard_arguments(parser)


def _config_type() -> type:
    from services.swarm_ctrl.config import AgentConfig

    return AgentConfig


def _run(config: Any) -> int:
    from services.swarm_ctrl.agent import run

    return run(config)


ENTRY = Entry(add_arguments, _config_type, _run)


def register(subparsers: argparse._SubParsersAction) -> None:

    parser = subparsers.add_parser(
        "agent",
        help="run the agent of one drone (mission + swarm commands → MAVLink setpoints)",
        description=(
            "Wait for the mission, connect the autopilot (--autopilot: udpout:HOST:PORT, "
            "udpin:, tcp:, serial), declare the UAS alive, take off for a seek/contour mission "
            "and stream setpoints from the swarm commands; hold without fresh commands; land "
            "or return on abort; leave the vehicle in LOITER/HOLD on SIGTERM."
        ),
    )
    add_arguments(parser)
    parser.set_defaults(handler=ENTRY.handler(parser))
