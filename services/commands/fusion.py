"""`radswarm fusion`: the per-drone fusion service (nav fixes, geotagged measurements, history).

Only argparse here at import time: the service module (zenoh, numpy, sqlite) is imported by
the handler.
"""

from __future__ import annotations

import argparse
from typing import Any

from services.commands._config import Entry
from shared.cli_args import add_onboard_arguments, geodetic


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Every flag of `radswarm fusion`."""
    parser.add_argument(
        "--nav", required=True, metavar="URL",
        help="navigation source connection string, e.g. udpin:0.0.0.0:14550",
    )  # fmt: skip
    parser.add_argument(
        "--store", metavar="PATH",
        help="sqlite store of fused measurements (default ./fused-{uas}.sqlite, or "
        "$STATE_DIRECTORY/fused-{uas}.sqlite under systemd)",
    )  # fmt: skip
    parser.add_argument(
        "--datum", type=geodetic, metavar="LAT,LON,ALT",
        help="fleet ENU datum (default: the mission's, from the ground station)",
    )  # fmt: skip
    parser.add_argument(
        "--max-gap-s", type=float, metavar="S",
        help="bracketing fixes further apart than this make a measurement stale (default 0.25)",
    )  # fmt: skip
    add_onboard_arguments(parser)


def _config_type() -> type:
    from services.fusion.config import FusionServiceConfig

    return FusionServiceConfig


def _run(config: Any) -> int:
    from services.fusion.service import run

    return run(config)


ENTRY = Entry(add_arguments, _config_type, _run)


def register(subparsers: argparse._SubParsersAction) -> None:

    parser = subparsers.add_parser(
        "fusion",
        help="run the fusion service of one drone (nav/fix, fused, history queryable)",
        description=(
            "Read the navigation source (--nav: udpin:HOST:PORT, udpout:, tcp:, serial, "
            "sbp+tcp:…), publish its fixes on nav/fix, geotag every count batch of this UAS's "
            "sensors, store it (sqlite WAL) and publish it on fused; serve the store as a "
            "history queryable (?seq_lo=N;seq_hi=M half-open, ?last)."
        ),
    )
    add_arguments(parser)
    parser.set_defaults(handler=ENTRY.handler(parser))
