"""`radswarm ground`: the ground station (mission server, recorder, mission products)."""

from __future__ import annotations

import argparse
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

from services.ground_station.dashboard.address import http_address
from shared.cli_args import add_pki_arguments, endpoint, identifier

if TYPE_CHECKING:
    from services.ground_station.dashboard.server import ConsoleOptions
    from services.ground_station.source_products import SourceOptions
    from shared.messages import Mission


def register(subparsers: argparse._SubParsersAction) -> None:
    from shared.mesh.profiles import DEFAULT_ROUTER

    parser = subparsers.add_parser(
        "ground",
        help="run the ground station: serve the mission, record everything, write products",
        description=(
            "Serve the mission from --mission, record every stream of the fleet into "
            "DIR/mission.mcap, fill gaps from the drones' fused history, and on SIGTERM "
            "write the mission products into --out: track.csv, measurements.csv, "
            "metrics.json, contour.geojson, contour.kml, map.tif (with rasterio), "
            "spectra/*.n42, report.html with map.png, plot.png (docs/fleet.md)."
        ),
    )
    parser.add_argument("--fleet", default="default", type=identifier, metavar="F")
    parser.add_argument("--router", type=endpoint, default=DEFAULT_ROUTER, metavar="ENDPOINT")
    add_pki_arguments(parser)
    parser.add_argument("--mission", required=True, type=Path, metavar="FILE", help="mission.toml")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR")
    parser.add_argument(
        "--scenario", type=Path, metavar="FILE", help="simulated mission: score against its field"
    )
    parser.add_argument(
        "--no-live-sources", action="store_true",
        help="do not re-estimate the sources live (rs/{fleet}/ground/sources)",
    )  # fmt: skip
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a mission.toml value")  # fmt: skip
    parser.add_argument(
        "--http", type=http_address, metavar="HOST:PORT",
        help="serve the live dashboard here (port 0: any free port; the URL is logged as "
        "'dashboard up'); default: no dashboard",
    )  # fmt: skip
    console = parser.add_argument_group("console (docs/dashboard.md)")
    console.add_argument(
        "--staged", action="store_true",
        help="serve the mission in mode hold until an operator starts it from the console",
    )  # fmt: skip
    console.add_argument(
        "--operators", type=Path, metavar="FILE",
        help="operators file (radswarm operator add); without it only a one-time login works",
    )  # fmt: skip
    console.add_argument(
        "--one-time-login", action="store_true",
        help="log a one-time login URL with 'dashboard up' (radswarm demo prints it)",
    )  # fmt: skip
    console.add_argument("--tls-cert", type=Path, metavar="PEM", help="serve HTTPS: certificate")
    console.add_argument("--tls-key", type=Path, metavar="KEY", help="serve HTTPS: private key")
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning"])
    parser.set_defaults(handler=main)


def console_options(args: argparse.Namespace, mission: Mission) -> ConsoleOptions:
    """The console's operators, TLS and mission control from the flags (raises ValueError).

    HTTPS: `--tls-cert/--tls-key`; else, with `--pki` on a non-loopback address, the ground's
    own certificate from the fleet PKI (`--identity`), so deployed fleets serve HTTPS."""
    import os

    from services.ground_station.console.control import MissionControl
    from services.ground_station.console.operators import OperatorStore
    from services.ground_station.console.routes import is_loopback
    from services.ground_station.console.tls import pki_files, server_context
    from services.ground_station.dashboard.server import ConsoleOptions
    from shared.mesh.secure import ENV_IDENTITY, ENV_PKI

    if (args.tls_cert is None) != (args.tls_key is None):
        raise ValueError("--tls-cert and --tls-key go together")
    context = None
    if args.tls_cert is not None:
        context = server_context(args.tls_cert, args.tls_key)
    elif os.environ.get(ENV_PKI) and not is_loopback(args.http[0]):
        identity = os.environ.get(ENV_IDENTITY, "")
        if not identity.startswith("ground-"):
            raise ValueError("HTTPS from the fleet PKI needs --identity ground-ID")
        context = server_context(*pki_files(Path(os.environ[ENV_PKI]), identity))
    operators = OperatorStore.load(args.operators) if args.operators else OperatorStore()
    return ConsoleOptions(
        operators=operators,
        ssl_context=context,
        one_time_login=args.one_time_login,
        control=MissionControl(mission, staged=args.staged),
    )


def czt_counts_per_photon(energy_keV: float, photopeak: bool) -> float:
    """The GR1 CZT's counts per incident photon in the detector model the emulators use
    (`services/sim/gamma_response.py`): full-energy peak only, or all the counts it reports
    (those above its default LLD, as its gross count rate)."""
    return _czt_counts_per_photon(round(energy_keV, 3), photopeak)


@lru_cache(maxsize=256)
def _czt_counts_per_photon(energy_keV: float, photopeak: bool) -> float:
    from services.sim.gamma_response import GammaLine, expected_spectrum, gr1_czt
    from shared.devices.gr1.protocol import DEFAULT_LLD_CHANNEL

    spectrum = expected_spectrum(gr1_czt(), [GammaLine(energy_keV, 1.0)])
    if photopeak:
        return float(spectrum.components["photopeak"].sum())
    return float(spectrum.total_cps[DEFAULT_LLD_CHANNEL:].sum())


def source_options(scenario: Path | None) -> SourceOptions:
    """The source estimate's assumptions: sources on the ground (local up 0) for a real
    mission; for a simulated one (--scenario) the flight plane the emulated world computes its
    field in, and the scenario's buildings as known obstacles."""
    from services.ground_station.source_products import SourceOptions
    from services.ground_station.sources import EstimateOptions
    from shared.localization.obstacles import Box

    if scenario is None:
        return SourceOptions(EstimateOptions(), czt_counts_per_photon)
    from shared.scenario import ScenarioError, build_field, load_scenario

    boxes: tuple[Box, ...] = ()
    try:
        parsed, base_dir = load_scenario(scenario)
        field = build_field(parsed, base_dir)
        boxes = tuple(Box(o.min_m, o.max_m, o.mu_per_m) for o in field.obstacles)
    except ScenarioError as error:  # the products report it too; estimate without buildings
        import logging

        logging.getLogger(__name__).warning(
            "scenario unreadable: no known buildings", extra={"fields": {"reason": str(error)}}
        )
    return SourceOptions(EstimateOptions(source_plane_up_m=None, obstacles=boxes),
                         czt_counts_per_photon)  # fmt: skip


def main(args: argparse.Namespace) -> int:
    import sys

    from services.ground_station.products import ProductOptions
    from services.ground_station.service import GroundStation
    from shared.config import ConfigError
    from shared.log import setup_logging
    from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
    from shared.mission import load_mission

    setup_logging("ground-station", level=args.log_level)
    try:
        mission = load_mission(args.mission, tuple(args.set))
    except ConfigError as error:
        print(f"radswarm ground: {error}", file=sys.stderr)
        return 2
    if mission.fleet_id != args.fleet:
        print(
            f"radswarm ground: {args.mission} is for fleet {mission.fleet_id!r}, "
            f"not --fleet {args.fleet!r}",
            file=sys.stderr,
        )
        return 2

    options = None
    if args.http is not None:
        from services.ground_station.console.operators import OperatorError
        from services.ground_station.console.tls import TlsError

        try:
            options = console_options(args, mission)
        except (ValueError, OperatorError, TlsError) as error:
            print(f"radswarm ground: {error}", file=sys.stderr)
            return 2
        assert options.control is not None
        mission = options.control.current  # staged: the plan in mode hold
    elif args.staged:
        print("radswarm ground: --staged needs --http (the console starts the mission)",
              file=sys.stderr)  # fmt: skip
        return 2

    sources = source_options(args.scenario)
    products = ProductOptions(args.scenario, sources=sources)

    async def run(runtime: ServiceRuntime) -> None:
        from services.ground_station.live_sources import LiveOptions, LiveSources

        live = None
        if not args.no_live_sources:
            live = LiveSources(
                publish=lambda message: None,
                options=LiveOptions(estimate=replace(sources.estimate, profile_check=False)),
                counts_per_photon=sources.counts_per_photon,
            )
        station = GroundStation(runtime, mission, args.out, products, live_sources=live)
        if args.http is None:
            await station.run()
            return
        from services.ground_station.dashboard.server import serve_dashboard

        async with serve_dashboard(station, *args.http, options):
            await station.run()

    if args.http is not None:
        from services.ground_station.dashboard.server import DashboardBindError, check_bindable

        try:  # fail before joining the mesh, with the flag named
            check_bindable(*args.http)
        except DashboardBindError as error:
            print(f"radswarm ground: {error}", file=sys.stderr)
            return 2
    identity = ServiceIdentity("ground-station", args.fleet)
    return run_event_loop(serve(identity, run, router=args.router))
