"""Mission files and the mission on the mesh: served by the ground, found by the services."""

from __future__ import annotations

import asyncio
from pathlib import Path

import msgspec
import pytest
import zenoh

from shared.config import ConfigError
from shared.geo import Datum
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.mission import MissionServer, MissionWatch, load_mission, write_mission
from shared.scenario import load_scenario, mission_from_scenario

pytestmark = pytest.mark.mesh

REPO = Path(__file__).resolve().parents[2]


def _mission():
    scenario, _ = load_scenario(REPO / "services/sim/scenarios/cs137_contour.toml")
    return mission_from_scenario(scenario, Datum(36.0, -115.0, 700.0), "test", "m1")


def test_mission_file_round_trip_and_errors(tmp_path: Path) -> None:
    mission = _mission()
    path = tmp_path / "mission.toml"
    write_mission(path, mission)
    loaded = load_mission(path)
    assert msgspec.structs.replace(loaded, t_ns=mission.t_ns) == mission
    path.write_text(path.read_text().replace("altitude_m = 10.0", "altitude_m = -3.0"))
    with pytest.raises(ConfigError, match=r"mission.toml: .*\$\.altitude_m"):
        load_mission(path)
    path.write_text(path.read_text() + "surprise = 1\n")
    with pytest.raises(ConfigError, match="surprise"):
        load_mission(path)


async def test_services_find_the_mission_and_follow_changes(router: str) -> None:
    loop = asyncio.get_running_loop()
    ground = ServiceRuntime(
        ServiceIdentity("ground", "test"), zenoh.open(client_config(router)), loop
    )
    drone = ServiceRuntime(
        ServiceIdentity("fusion", "test", "u1"), zenoh.open(client_config(router)), loop
    )
    try:
        watch = MissionWatch(drone, "test")
        waiting = asyncio.create_task(watch.current())
        await asyncio.sleep(0.3)
        assert not waiting.done(), "no mission is served yet: the service must wait"
        mission = _mission()
        server = MissionServer(ground, mission)
        assert await asyncio.wait_for(waiting, 5) == mission
        follower = asyncio.create_task(watch.follow())
        change = asyncio.create_task(watch.changed())
        await asyncio.sleep(0.1)
        newer = msgspec.structs.replace(mission, t_ns=mission.t_ns + 1, seq=1, mode="abort")
        server.put(newer)
        assert (await asyncio.wait_for(change, 5)).mode == "abort"
        follower.cancel()
    finally:
        drone.close()
        ground.close()
