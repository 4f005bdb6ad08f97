"""`radswarm sensor KIND`: run a hot-swap sensor service (one per detector kind)."""

from __future__ import annotations

import argparse
import importlib

from shared.cli_args import add_onboard_arguments

SENSOR_SERVICES: dict[str, str] = {
    "clyc": "services.sensor_clyc.service",
    "czt": "services.sensor_czt.service",
}
"""Detector kind → module with `add_arguments(parser)` and `main(args) -> int`."""


def register(subparsers: argparse._SubParsersAction) -> None:

    parser = subparsers.add_parser(
        "sensor",
        help="run a hot-swap sensor service (czt, clyc)",
        description=(
            "Run a sensor service: it waits for its device (udev, or the emulator's device "
            "directory with --devices), streams while it is plugged, and withdraws at unplug."
        ),
    )
    kinds = parser.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True
    for kind, module_name in sorted(SENSOR_SERVICES.items()):
        module = importlib.import_module(module_name)
        sub = kinds.add_parser(kind, help=(module.__doc__ or "").strip().splitlines()[0])
        sub.add_argument(
            "--devices",
            metavar="DIR",
            help="watch the emulator's device directory instead of udev",
        )
        add_onboard_arguments(sub)
        module.add_arguments(sub)
        sub.set_defaults(handler=module.main)
