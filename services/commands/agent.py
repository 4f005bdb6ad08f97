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
    parser.add_argument(
        "--expect-service", action="append", metavar="NAME",
        help="an onboard service preflight requires (repeat; default sensor-czt, sensor-clyc, "
        "fusion); sensor-KIND also requires a plugged, calibrated, counting KIND sensor",
    )  # fmt: skip
    parser.add_argument(
        "--store", metavar="PATH",
        help="fusion's store (preflight checks the free space where it lives; default "
        "./fused-{uas}.sqlite, fusion's own default)",
    )  # fmt: skip
    parser.add_argument(
        "--state-dir", metavar="DIR",
        help="where the agent keeps its replay protection across restarts (default "
        "$STATE_DIRECTORY under systemd, else the current directory)",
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
