"""CZT gamma spectrometer (Kromek GR1 / GR1-A) over hidraw.

`radswarm sensor czt --uas U [--fleet F] [--router E] [--devices DIR]`: the hot-swap service
of the drone's CZT spectrometer. It waits for a GR1 (udev, or the emulator's device directory
with `--devices`), and while one is plugged publishes 10 Hz `counts`, a `spectrum` every
period and `peaks` from a sliding window; it withdraws the sensor's token at unplug. Thin
wiring: the work is in `driver.py` (plug sessions), `accumulator.py` and `peaks.py` (pure).

Only argparse at the top: `radswarm --help` imports this module to list the kinds.
"""

from __future__ import annotations

import argparse

from shared.cli_args import roi, seconds

ROI_HALF_WIDTH_FWHM = 1.5


def _byte(text: str) -> int:
    try:
        value = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= 255:
        raise argparse.ArgumentTypeError(f"{text!r} must be in 0..255")
    return value


def _channel(text: str) -> int:
    from shared.devices.gr1.protocol import MIN_LLD_CHANNEL, N_CHANNELS

    try:
        value = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not MIN_LLD_CHANNEL <= value < N_CHANNELS:
        raise argparse.ArgumentTypeError(
            f"{text!r} must be a channel in {MIN_LLD_CHANNEL}..{N_CHANNELS - 1}"
        )
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The CZT-specific flags of `radswarm sensor czt`."""
    parser.add_argument(
        "--window-s", type=seconds, default=0.1, metavar="S",
        help="count batch window (default 0.1 s: 10 Hz counts)",
    )  # fmt: skip
    parser.add_argument(
        "--spectrum-period-s", type=seconds, default=5.0, metavar="S",
        help="publish the spectrum of each period of this length (default 5 s)",
    )  # fmt: skip
    parser.add_argument(
        "--peaks-window-s", type=seconds, default=30.0, metavar="S",
        help="sliding window of the peak search, in whole spectrum periods (default 30 s)",
    )  # fmt: skip
    parser.add_argument(
        "--roi", type=roi, action="append", metavar="NAME:KEV",
        help="region of interest KEV ± 1.5 FWHM, repeatable; replaces the default set "
        "(am241_60, cs137_662:661.66, co60_1173, co60_1332, k40_1461)",
    )  # fmt: skip
    parser.add_argument("--gain", type=_byte, metavar="N", help="set the gain byte at plug")
    parser.add_argument(
        "--lld", type=_channel, metavar="CH", help="set the low-level discriminator channel"
    )
    parser.add_argument(
        "--serial-glob", default="*", metavar="GLOB",
        help="serve only units whose USB serial matches (default *)",
    )  # fmt: skip


def build_config(args: argparse.Namespace):  # -> DriverConfig (import kept inside)
    """The driver configuration from parsed flags; raises ValueError naming a bad combination."""
    from services.sensor_czt.accumulator import DEFAULT_ROI_LINES_KEV
    from services.sensor_czt.driver import DriverConfig

    rois = tuple(args.roi) if args.roi else DEFAULT_ROI_LINES_KEV
    names = [name for name, _ in rois]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"--roi names must be unique, repeated: {', '.join(duplicates)}")
    return DriverConfig(
        window_ns=round(args.window_s * 1e9),
        spectrum_period_ns=round(args.spectrum_period_s * 1e9),
        peaks_window_s=args.peaks_window_s,
        roi_lines_keV=rois,
        gain=args.gain,
        lld_channel=args.lld,
        serial_glob=args.serial_glob,
    )


def main(args: argparse.Namespace) -> int:
    """Run the service until SIGTERM/SIGINT; exit code 0 on a clean stop, 2 on bad flags."""
    import sys

    from services.sensor_czt.driver import GR1Driver
    from shared.hotplug import DirectorySource, UdevSource
    from shared.hotswap import HotSwap
    from shared.log import setup_logging
    from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve

    try:
        config = build_config(args)
    except ValueError as error:
        print(f"radswarm sensor czt: {error}", file=sys.stderr)
        return 2
    setup_logging("sensor-czt", args.uas, args.log_level)
    source = DirectorySource(args.devices) if args.devices else UdevSource(("hidraw",))
    driver = GR1Driver(config)

    async def run(runtime: ServiceRuntime) -> None:
        await HotSwap(runtime, args.fleet, args.uas, source, driver).run()

    identity = ServiceIdentity("sensor-czt", args.fleet, args.uas)
    return run_event_loop(serve(identity, run, router=args.router))
