"""`radswarm ground`: the ground station (mission server, recorder, mission products)."""

from __future__ import annotations

import argparse
from pathlib import Path

from services.ground_station.dashboard.address import http_address
from shared.cli_args import add_pki_arguments, endpoint, identifier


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
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a mission.toml value")  # fmt: skip
    parser.add_argument(
        "--http", type=http_address, metavar="HOST:PORT",
        help="serve the live dashboard here (port 0: any free port; the URL is logged as "
        "'dashboard up'); default: no dashboard",
    )  # fmt: skip
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning"])
    parser.set_defaults(handler=main)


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

    async def run(runtime: ServiceRuntime) -> None:
        station = GroundStation(runtime, mission, args.out, ProductOptions(args.scenario))
        if args.http is None:
            await station.run()
            return
        from services.ground_station.dashboard.server import serve_dashboard

        async with serve_dashboard(station, *args.http):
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
