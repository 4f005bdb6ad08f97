"""CLYC gamma-neutron sensor on a Bridgeport eMorpho

`radswarm sensor clyc --uas U [--fleet F] [--router E] [--devices DIR] [--kev-per-bin K]
[--record PATH] [--window-s 0.1] [--spectrum-period-s 5] [--peaks-window-s 30]
[--roi NAME:KEV]...`

Runs all the time; each eMorpho that appears (udev, or a descriptor in the emulator's device
directory with --devices) becomes `rs/{f}/uas/{u}/sensor/clyc-{serial}` with its `info`,
`counts` (every window), `spectrum` and `psd` (every spectrum period) and `peaks` (sliding
window) until it is unplugged. This module is the command line only; the wiring is
`sensor.EmorphoSensor`, the data path `pipeline.ClycPipeline`. Heavy imports happen in `main`
(the CLI imports this module to build its help).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from shared.cli_args import roi, seconds


def _kev_per_bin(text: str) -> float:
    try:
        value = float(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from error
    if not (math.isfinite(value) and 0.0 < value <= 100.0):
        raise argparse.ArgumentTypeError(f"keV per MCA bin must be in (0, 100]: {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The CLYC-specific flags of `radswarm sensor clyc`."""
    parser.add_argument(
        "--kev-per-bin",
        type=_kev_per_bin,
        metavar="K",
        help="energy gain in keV per MCA bin (default: the device's, else PSD self-calibration)",
    )
    parser.add_argument(
        "--record",
        type=Path,
        metavar="PATH",
        help="append the raw 2048-byte list-mode buffers, exactly as read, to PATH",
    )
    parser.add_argument(
        "--window-s", type=seconds, default=0.1, metavar="S", help="count window (0.1 s)"
    )
    parser.add_argument(
        "--spectrum-period-s",
        type=seconds,
        default=5.0,
        metavar="S",
        help="period of spectrum and PSD messages (5 s)",
    )
    parser.add_argument(
        "--peaks-window-s",
        type=seconds,
        default=30.0,
        metavar="S",
        help="sliding window of the peak analysis, in steps of the spectrum period (30 s)",
    )
    parser.add_argument(
        "--roi",
        type=roi,
        action="append",
        metavar="NAME:KEV",
        help="gamma region of interest KEV ± 1.5 FWHM, repeatable; replaces the default set "
        "(am241_60, cs137_662, co60_1173, co60_1332, k40_1461, as the CZT service)",
    )


def main(args: argparse.Namespace) -> int:
    """Run the service until SIGTERM/SIGINT; 0 on a clean stop, 1 on failure, 2 on bad args."""

    from services.sensor_clyc.pipeline import DEFAULT_ROI_LINES_KEV, PipelineConfig
    from services.sensor_clyc.sensor import ClycServiceConfig, EmorphoSensor
    from shared.hotplug import DirectorySource, HotplugSource, UdevSource
    from shared.hotswap import HotSwap
    from shared.log import setup_logging
    from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve

    try:
        pipeline = PipelineConfig(
            window_s=args.window_s,
            spectrum_period_s=args.spectrum_period_s,
            peaks_window_s=args.peaks_window_s,
            kev_per_bin=args.kev_per_bin,
            roi_lines_keV=tuple(args.roi) if args.roi else DEFAULT_ROI_LINES_KEV,
        )
    except ValueError as error:
        print(f"radswarm sensor clyc: {error}", file=sys.stderr)
        return 2
    if args.record is not None:
        try:
            args.record.open("ab").close()  # fail now, not at the first plug
        except OSError as error:
            print(f"radswarm sensor clyc: --record {args.record}: {error}", file=sys.stderr)
            return 2
    setup_logging("sensor-clyc", args.uas, args.log_level)
    source: HotplugSource = DirectorySource(args.devices) if args.devices else UdevSource(("tty",))
    driver = EmorphoSensor(ClycServiceConfig(pipeline=pipeline, record_path=args.record))

    async def run(runtime: ServiceRuntime) -> None:
        await HotSwap(runtime, args.fleet, args.uas, source, driver).run()

    identity = ServiceIdentity("sensor-clyc", args.fleet, args.uas)
    return run_event_loop(serve(identity, run, router=args.router))
