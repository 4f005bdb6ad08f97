"""`radswarm ground`: the ground station (mission server, recorder, mission products)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from services.commands._config import Entry
from services.ground_station.dashboard.address import OFF
from shared.cli_args import add_log_level_argument, add_pki_arguments


def _http(text: str) -> str | None:
    """argparse type for `--http`: `HOST:PORT` (checked by the config), or `off` (None)."""
    return None if text == OFF else text


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Every flag of `radswarm ground`."""
    from shared.mesh.profiles import DEFAULT_ROUTER

    parser.add_argument("--fleet", metavar="F", help="default: default")
    parser.add_argument("--router", metavar="ENDPOINT", help=f"default: {DEFAULT_ROUTER}")
    add_pki_arguments(parser)
    parser.add_argument("--mission", required=True, metavar="FILE", help="mission.toml")
    parser.add_argument("--out", required=True, metavar="DIR")
    parser.add_argument(
        "--scenario", metavar="FILE", help="simulated mission: score against its field"
    )
    parser.add_argument(
        "--no-live-sources", action="store_false", dest="live_sources", default=None,
        help="do not re-estimate the sources live (rs/{fleet}/ground/sources)",
    )  # fmt: skip
    refine = parser.add_argument_group("refinement (docs/swarm.md, mode refine)")
    refine.add_argument(
        "--refine-s", type=float, metavar="S",
        help="after the main mission, orbit the least certain source estimate for S s "
        "(default 0: off)",
    )  # fmt: skip
    refine.add_argument(
        "--refine-after-s", type=float, metavar="S",
        help="a contour or seek mission's length before the refinement (a survey: its lanes)",
    )  # fmt: skip
    refine.add_argument(
        "--refine-orbit-cps", type=float, metavar="CPS",
        help="gross rate the refined source alone gives on the orbit (sets its radius; "
        "default 5000)",
    )  # fmt: skip
    parser.add_argument("--set", action="append", dest="overrides", metavar="KEY=VALUE",
                        help="override a mission.toml value")  # fmt: skip
    parser.add_argument(
        "--http", type=_http, metavar="HOST:PORT",
        help="serve the live dashboard here (port 0: any free port; the URL is logged as "
        "'dashboard up'); default: no dashboard",
    )  # fmt: skip
    console = parser.add_argument_group("console (docs/dashboard.md)")
    console.add_argument(
        "--staged", action="store_true", default=None,
        help="serve the mission in mode hold until an operator starts it from the console",
    )  # fmt: skip
    console.add_argument(
        "--operators", metavar="FILE",
        help="operators file (radswarm operator add); without it only a one-time login works",
    )  # fmt: skip
    console.add_argument(
        "--one-time-login", action="store_true", default=None,
        help="log a one-time login URL with 'dashboard up' (radswarm demo prints it)",
    )  # fmt: skip
    console.add_argument("--tls-cert", metavar="PEM", help="serve HTTPS: certificate")
    console.add_argument("--tls-key", metavar="KEY", help="serve HTTPS: private key")
    add_log_level_argument(parser)


def _config_type() -> type:
    from services.ground_station.config import GroundStationConfig

    return GroundStationConfig


def czt_counts_per_photon(energy_keV: float, window_keV: tuple[float, float] | None) -> float:
    """The GR1 CZT's counts per incident photon in the detector model the emulators use
    (`services/sim/gamma_response.py`): with a window (lo, hi keV), the net counts of that ROI
    after the CZT service's side-window subtraction (`services/sensor_czt/net_roi.py`); without,
    all the counts it reports (those above its default LLD, as its gross count rate)."""
    window = None if window_keV is None else (round(window_keV[0], 3), round(window_keV[1], 3))
    return _czt_counts_per_photon(round(energy_keV, 3), window)


@dataclass(frozen=True)
class _Window:
    lo_keV: float
    hi_keV: float


@lru_cache(maxsize=1024)
def _czt_counts_per_photon(energy_keV: float, window_keV: tuple[float, float] | None) -> float:
    from services.sensor_czt.net_roi import net_windows
    from services.sim.gamma_response import GammaLine, expected_spectrum, gr1_czt
    from shared.devices.gr1.protocol import DEFAULT_LLD_CHANNEL

    detector = gr1_czt()
    counts = expected_spectrum(detector, [GammaLine(energy_keV, 1.0)]).total_cps.copy()
    counts[:DEFAULT_LLD_CHANNEL] = 0.0  # the device reports nothing below its LLD
    if window_keV is None:
        return float(counts.sum())
    rois = net_windows([_Window(*window_keV)], detector.energy_cal_keV, detector.n_channels)
    return float(rois.net(counts)[1][0])


def _run(config: Any) -> int:
    from services.ground_station.main import run

    # the launcher knows the detector model (the station may not import the simulator)
    return run(config, counts_per_photon=czt_counts_per_photon)


ENTRY = Entry(add_arguments, _config_type, _run)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "ground",
        help="run the ground station: serve the mission, record everything, write products",
        description=(
            "Serve the mission from --mission, record every stream of the fleet into "
            "DIR/mission.mcap, fill gaps from the drones' fused history, and on SIGTERM "
            "write the mission products into --out: track.csv, measurements.csv, "
            "metrics.json, contour.geojson, contour.kml, map.tif (with rasterio), "
            "spectra/*.n42, sources.geojson, sources.kml, maps/*.png, report.html with "
            "map.png, plot.png (docs/fleet.md); meanwhile publish live source estimates on "
            "rs/{fleet}/ground/sources."
        ),
    )
    add_arguments(parser)
    parser.set_defaults(handler=ENTRY.handler(parser))
