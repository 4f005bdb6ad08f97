"""`run(GroundStationConfig)`: the ground station (and its console) in the service runtime."""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Coroutine
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from services.ground_station.config import GroundStationConfig
from services.ground_station.live_sources import LiveOptions, LiveSources
from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from services.ground_station.source_products import SourceOptions
from services.ground_station.sources import CountsPerPhoton, EstimateOptions
from shared.config import ConfigError
from shared.lifecycle import running
from shared.log import setup_logging
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
from shared.messages import Mission
from shared.mission import load_mission
from shared.pki import PkiError
from shared.signing import from_environment

if TYPE_CHECKING:
    from services.ground_station.console.desk import MissionDesk

log = logging.getLogger(__name__)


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


def source_options(
    scenario: Path | None, counts_per_photon: CountsPerPhoton | None
) -> SourceOptions:
    """The source estimate's assumptions: sources on the ground (local up 0) for a real
    mission; for a simulated one (`scenario`) the flight plane the emulated world computes its
    field in, and the scenario's buildings as known obstacles."""
    from shared.localization.obstacles import Box
    from shared.scenario import ScenarioError, build_field, load_scenario

    if scenario is None:
        return SourceOptions(EstimateOptions(), counts_per_photon)
    boxes: tuple[Box, ...] = ()
    try:
        parsed, base_dir = load_scenario(scenario)
        boxes = tuple(
            Box(o.min_m, o.max_m, o.mu_per_m) for o in build_field(parsed, base_dir).obstacles
        )
    except ScenarioError as error:  # the products report it too; estimate without buildings
        log.warning(
            "scenario unreadable: no known buildings", extra={"fields": {"reason": str(error)}}
        )
    return SourceOptions(EstimateOptions(source_plane_up_m=None, obstacles=boxes),
                         counts_per_photon)  # fmt: skip


def _refine_desk(config: GroundStationConfig, station: GroundStation) -> MissionDesk | None:
    """Without a console, the refiner's own mission desk (no operator can act on it)."""
    from services.ground_station.console.control import MissionControl
    from services.ground_station.console.desk import MissionDesk

    if config.refine_s <= 0:
        return None
    return MissionDesk(station, MissionControl(station.mission), drones=list)


def _refine_pass(
    config: GroundStationConfig,
    station: GroundStation,
    desk: MissionDesk | None,
    runtime: ServiceRuntime,
) -> list[Coroutine[Any, Any, None]]:
    """The refinement pass's loop (none when refine_s is 0). A console's refine action without
    a target flies the pass's choice, or without a pass the least certain estimate."""
    from services.ground_station.refine_pass import RefinePass
    from services.ground_station.refiner import Refiner, candidates
    from shared.swarm.refine import choose_target

    if desk is None:
        return []
    if config.refine_s <= 0:
        desk.choose_refine = lambda: choose_target(
            candidates(station.sources), orbit_cps=config.refine_orbit_cps
        )
        return []
    after_s = None if desk.control.plan.mode == "survey" else config.refine_after_s
    refiner = Refiner(config.refine_s, after_s, orbit_cps=config.refine_orbit_cps)
    refine = RefinePass(refiner, desk, lambda: station.sources, count=runtime.count)
    desk.choose_refine = refine.choose
    station.observers.append(refine.observe)
    return [refine.run()]


def run(config: GroundStationConfig, counts_per_photon: CountsPerPhoton | None = None) -> int:
    """Run until SIGTERM/SIGINT (then write the products); 2 when the mission file, the
    console's files or the dashboard address cannot be used, before joining the mesh.

    `counts_per_photon` is the CZT's response (the launcher's detector model): with it the
    source estimate gives activities, dose rates and gross strengths of nuclide channels."""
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
    try:
        security = from_environment(os.environ)
    except PkiError as error:
        print(f"radswarm ground: {error}", file=sys.stderr)
        return 2
    key = security[0] if security is not None else None
    if key is not None and not key.common_name.startswith("ground-"):
        print(
            f"radswarm ground: --identity {key.common_name}: missions are signed by a ground "
            "identity (ground-ID)",
            file=sys.stderr,
        )
        return 2
    if config.refine_s > 0 and config.refine_after_s is None and mission.mode != "survey":
        print(
            f"radswarm ground: --refine-s with a {mission.mode} mission needs --refine-after-s "
            "(the main mission's length)",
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

    sources = source_options(scenario, counts_per_photon)
    products = ProductOptions(scenario, sources=sources)

    async def main(runtime: ServiceRuntime) -> None:
        live = None
        if config.live_sources:
            live = LiveSources(
                publish=lambda message: None,
                options=LiveOptions(estimate=replace(sources.estimate, profile_check=False)),
                counts_per_photon=sources.counts_per_photon,
            )
        station = GroundStation(
            runtime, mission, Path(config.out), products, live_sources=live, key=key
        )
        if http is None:
            desk = _refine_desk(config, station)
            async with running(*_refine_pass(config, station, desk, runtime)):
                await station.run()
            return
        from services.ground_station.dashboard.server import serve_dashboard

        async with serve_dashboard(station, *http, options) as server:
            desk = server.console.desk if server.console is not None else None
            async with running(*_refine_pass(config, station, desk, runtime)):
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
