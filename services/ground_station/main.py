"""`run(GroundStationConfig)`: the ground station (and its console) in the service runtime."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from services.ground_station.config import GroundStationConfig
from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from shared.config import ConfigError
from shared.log import setup_logging
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
from shared.messages import Mission
from shared.mission import load_mission


def console_options(config: GroundStationConfig, mission: Mission):  # -> ConsoleOptions
    """The console's operators, TLS and mission control (raises ValueError, OperatorError,
    TlsError).

    HTTPS: `tls_cert`/`tls_key`; else, with a fleet PKI on a non-loopback address, the
    ground's own certificate from the PKI (its identity), so deployed fleets serve HTTPS."""
    from services.ground_station.console.control import MissionControl
    from services.ground_station.console.operators import OperatorStore
    from services.ground_station.console.routes import is_loopback
    from services.ground_station.console.tls import pki_files, server_context
    from services.ground_station.dashboard.server import ConsoleOptions
    from shared.mesh.secure import ENV_IDENTITY, ENV_PKI

    http = config.http_address
    assert http is not None
    context = None
    if config.tls_cert is not None and config.tls_key is not None:
        context = server_context(Path(config.tls_cert), Path(config.tls_key))
    elif os.environ.get(ENV_PKI) and not is_loopback(http[0]):
        identity = os.environ.get(ENV_IDENTITY, "")
        if not identity.startswith("ground-"):
            raise ValueError("HTTPS from the fleet PKI needs --identity ground-ID")
        context = server_context(*pki_files(Path(os.environ[ENV_PKI]), identity))
    operators = OperatorStore.load(Path(config.operators)) if config.operators else OperatorStore()
    return ConsoleOptions(
        operators=operators,
        ssl_context=context,
        one_time_login=config.one_time_login,
        control=MissionControl(mission, staged=config.staged),
    )


def run(config: GroundStationConfig) -> int:
    """Run until SIGTERM/SIGINT (then write the products); 2 when the mission file, the
    console's files or the dashboard address cannot be used, before joining the mesh."""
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
    http = config.http_address

    options = None
    if http is not None:
        from services.ground_station.console.operators import OperatorError
        from services.ground_station.console.tls import TlsError

        try:
            options = console_options(config, mission)
        except (ValueError, OperatorError, TlsError) as error:
            print(f"radswarm ground: {error}", file=sys.stderr)
            return 2
        assert options.control is not None
        mission = options.control.current  # staged: the plan in mode hold

    async def main(runtime: ServiceRuntime) -> None:
        station = GroundStation(runtime, mission, Path(config.out), ProductOptions(scenario))
        if http is None:
            await station.run()
            return
        from services.ground_station.dashboard.server import serve_dashboard

        async with serve_dashboard(station, *http, options):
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
