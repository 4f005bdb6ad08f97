"""`radswarm fusion`: the per-drone fusion service (nav fixes, geotagged measurements, history).

Only argparse here at import time: the service module (zenoh, numpy, sqlite) is imported by
the handler.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from shared.cli_args import add_onboard_arguments, seconds_up_to


def parse_datum(text: str) -> tuple[float, float, float]:
    """argparse type for `LAT,LON,ALT` (degrees, degrees, ellipsoidal metres)."""
    try:
        lat, lon, alt = (float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--datum {text!r}: expected LAT,LON,ALT, e.g. 47.3977,8.5456,488.0"
        ) from None
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        raise argparse.ArgumentTypeError(f"--datum {text!r}: values must be finite")
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and -1000.0 <= alt <= 100_000.0):
        raise argparse.ArgumentTypeError(
            f"--datum {text!r}: lat in [-90, 90], lon in [-180, 180], alt in [-1000, 100000] m"
        )
    return lat, lon, alt


def nav_connection(text: str) -> str:
    """argparse type for a navigation connection string (validated, kept as text)."""
    from services.fusion.transport import ConnectionStringError, parse_connection

    try:
        parse_connection(text)
    except ConnectionStringError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return text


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
    parser.add_argument(
        "--nav", required=True, type=nav_connection, metavar="URL",
        help="navigation source connection string, e.g. udpin:0.0.0.0:14550",
    )  # fmt: skip
    parser.add_argument(
        "--store", type=Path, metavar="PATH",
        help="sqlite store of fused measurements (default ./fused-{uas}.sqlite, or "
        "$STATE_DIRECTORY/fused-{uas}.sqlite under systemd)",
    )  # fmt: skip
    parser.add_argument(
        "--datum", type=parse_datum, metavar="LAT,LON,ALT",
        help="fleet ENU datum (default: the mission's, from the ground station)",
    )  # fmt: skip
    parser.add_argument(
        "--max-gap-s", type=seconds_up_to(10.0), default=0.25, metavar="S",
        help="bracketing fixes further apart than this make a measurement stale (default 0.25)",
    )  # fmt: skip
    add_onboard_arguments(parser)
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from services.fusion.service import main

    return main(args)
