"""`run(GroundStationConfig)`: the ground station (and its dashboard) in the service runtime."""

from __future__ import annotations

import sys
from pathlib import Path

from services.ground_station.config import GroundStationConfig
from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from shared.config import ConfigError
from shared.log import setup_logging
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
from shared.mission import load_mission


def run(config: GroundStationConfig) -> int:
    """Run until SIGTERM/SIGINT (then write the products); 2 when the mission file or the
    dashboard address cannot be used, before joining the mesh."""
    setup_logging("ground-station", level=config.log_level)
    try:
        mission = load_mission(Path(config.mission), config.overrides)
    except ConfigError as error:
        print(f"radswarm ground: {error}", file=sys.stderr)
        return 2
    if mission.fleet_id != config.fleet:
        print(
            f"radswarm ground: {config.mission} is for fleet {mission.fleet_id!r}, "
            f"not --fleet {config.fleet!r}",
            file=sys.stderr,
        )
        return 2
    scenario = Path(config.scenario) if config.scenario is not None else None
    http = config.http

    async def main(runtime: ServiceRuntime) -> None:
        station = GroundStation(runtime, mission, Path(config.out), ProductOptions(scenario))
        if http is None:
            await station.run()
            return
        from services.ground_station.dashboard.server import serve_dashboard

        async with serve_dashboard(station, *http):
            await station.run()

    if http is not None:
        from services.ground_station.dashboard.server import DashboardBindError, check_bindable

        try:  # fail before joining the mesh, with the flag named
            check_bindable(*http)
        except DashboardBindError as error:
            print(f"radswarm ground: {error}", file=sys.stderr)
            return 2
    identity = ServiceIdentity("ground-station", config.fleet)
    return run_event_loop(serve(identity, main, router=config.router))
