"""`radswarm agent`: the per-UAS agent (mission and swarm commands → autopilot setpoints).

Only argparse here at import time: the service module (zenoh, pymavlink) is imported by the
handler.
"""

from __future__ import annotations

import argparse

from shared.cli_args import add_onboard_arguments


def autopilot_connection(text: str) -> str:
    """argparse type for a MAVLink connection string (validated, kept as text)."""
    from services.fusion.transport import ConnectionStringError, parse_connection

    try:
        endpoint_ = parse_connection(text)
    except ConnectionStringError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    if endpoint_.protocol != "mavlink":
        raise argparse.ArgumentTypeError(f"--autopilot {text!r}: an autopilot speaks MAVLink")
    return text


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
    parser.add_argument(
        "--autopilot", required=True, type=autopilot_connection, metavar="URL",
        help="MAVLink connection string of the autopilot, e.g. udpout:127.0.0.1:5762",
    )  # fmt: skip
    add_onboard_arguments(parser)
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from services.swarm_ctrl.agent import main

    return main(args)
