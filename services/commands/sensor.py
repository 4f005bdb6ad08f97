"""`radswarm sensor KIND`: run a hot-swap sensor service (one per detector kind).

The flags of each kind are defined here (`add_czt_arguments`, `add_clyc_arguments`), validated
into the service's config (`CztConfig`, `ClycConfig`) and handed to the service's `run`. Only
argparse at import time: `radswarm --help` imports this module.
"""

from __future__ import annotations

import argparse
from typing import Any

from services.commands._config import Entry
from shared.cli_args import add_onboard_arguments, integer, roi


def _add_common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--devices", metavar="DIR", help="watch the emulator's device directory instead of udev"
    )
    add_onboard_arguments(parser)


def add_czt_arguments(parser: argparse.ArgumentParser) -> None:
    """Every flag of `radswarm sensor czt`."""
    _add_common(parser)
    parser.add_argument(
        "--window-s", type=float, metavar="S",
        help="count batch window (default 0.1 s: 10 Hz counts)",
    )  # fmt: skip
    parser.add_argument(
        "--spectrum-period-s", type=float, metavar="S",
        help="publish the spectrum of each period of this length (default 5 s)",
    )  # fmt: skip
    parser.add_argument(
        "--peaks-window-s", type=float, metavar="S",
        help="sliding window of the peak search, in whole spectrum periods (default 30 s)",
    )  # fmt: skip
    parser.add_argument(
        "--roi", type=roi, action="append", metavar="NAME:KEV",
        help="region of interest KEV ± 1.5 FWHM, repeatable; replaces the default set "
        "(am241_60, cs137_662:661.66, co60_1173, co60_1332, k40_1461)",
    )  # fmt: skip
    parser.add_argument("--gain", type=integer, metavar="N", help="set the gain byte at plug")
    parser.add_argument(
        "--lld", type=integer, metavar="CH", help="set the low-level discriminator channel"
    )
    parser.add_argument(
        "--serial-glob", metavar="GLOB",
        help="serve only units whose USB serial matches (default *)",
    )  # fmt: skip


def add_clyc_arguments(parser: argparse.ArgumentParser) -> None:
    """Every flag of `radswarm sensor clyc`."""
    _add_common(parser)
    parser.add_argument(
        "--kev-per-bin", type=float, metavar="K",
        help="energy gain in keV per MCA bin (default: the device's, else PSD self-calibration)",
    )  # fmt: skip
    parser.add_argument(
        "--record", metavar="PATH",
        help="append the raw 2048-byte list-mode buffers, exactly as read, to PATH",
    )  # fmt: skip
    parser.add_argument("--window-s", type=float, metavar="S", help="count window (0.1 s)")
    parser.add_argument(
        "--spectrum-period-s", type=float, metavar="S",
        help="period of spectrum and PSD messages (5 s)",
    )  # fmt: skip
    parser.add_argument(
        "--peaks-window-s", type=float, metavar="S",
        help="sliding window of the peak analysis, in steps of the spectrum period (30 s)",
    )  # fmt: skip
    parser.add_argument(
        "--roi", type=roi, action="append", metavar="NAME:KEV",
        help="gamma region of interest KEV ± 1.5 FWHM, repeatable; replaces the default set "
        "(am241_60, cs137_662, co60_1173, co60_1332, k40_1461, as the CZT service)",
    )  # fmt: skip


def _czt_config() -> type:
    from services.sensor_czt.config import CztConfig

    return CztConfig


def _run_czt(config: Any) -> int:
    from services.sensor_czt.service import run

    return run(config)


def _clyc_config() -> type:
    from services.sensor_clyc.config import ClycConfig

    return ClycConfig


def _run_clyc(config: Any) -> int:
    from services.sensor_clyc.service import run

    return run(config)


CZT = Entry(add_czt_arguments, _czt_config, _run_czt)
CLYC = Entry(add_clyc_arguments, _clyc_config, _run_clyc)
KINDS: dict[str, tuple[Entry, str]] = {
    "clyc": (CLYC, "CLYC gamma-neutron sensor on a Bridgeport eMorpho"),
    "czt": (CZT, "CZT gamma spectrometer (Kromek GR1 / GR1-A) over hidraw"),
}
"""Detector kind → its entry and help line."""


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
    for kind, (entry, help_text) in sorted(KINDS.items()):
        sub = kinds.add_parser(kind, help=help_text, description=help_text)
        entry.add_arguments(sub)
        sub.set_defaults(handler=entry.handler(sub))
