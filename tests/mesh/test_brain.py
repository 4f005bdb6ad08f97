"""The brain on the mesh: membership from agent tokens, fused in, commands and state out."""

from __future__ import annotations

import asyncio
import math
import time

import pytest
import zenoh

from services.swarm_ctrl.brain import Brain, reading_of
from shared import keys
from shared.geo import Datum
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import FusedMeasurement, SwarmCommand, SwarmState
from shared.mission import MissionServer
from shared.scenario import load_scenario, mission_from_scenario
from tests.mesh.conftest import REPO

pytestmark = pytest.mark.mesh


def _fused(
    uas: str, seq: int, east: float, north: float, fix: str = "rtk_fixed"
) -> FusedMeasurement:
    rate = (
        2.0e5
        * math.exp(-0.0093 * math.hypot(east - 25, north - 25))
        / ((east - 25) ** 2 + (north - 25) ** 2)
    )
    return FusedMeasurement(
        t_ns=time.time_ns(), seq=seq, uas_id=uas, sensor_id="czt-X", batch_seq=seq,
        duration_ns=100_000_000, live_time_s=0.1, gross_counts=round(rate * 0.1),
        gross_rate_cps=rate, lat_deg=36.0, lon_deg=-115.0, alt_m=710.0, east_m=east,
        north_m=north, up_m=10.0, pos_unc_m=0.02, fix=fix,
    )  # fmt: skip


def test_reading_usability() -> None:
    good = _fused("u0", 0, 5.0, 5.0)
    assert reading_of(good, "gross", 10.0, 10.5).usable
    assert not reading_of(good, "gross", 10.0, 13.0).usable, "stale by age"
    assert not reading_of(_fused("u0", 0, 5, 5, fix="3d"), "gross", 10.0, 10.1).usable
    assert not reading_of(good, "cs137_662", 10.0, 10.1).usable, "ROI missing"


async def test_brain_commands_every_member_and_respaces_on_loss(router: str) -> None:
    loop = asyncio.get_running_loop()

    def runtime(name: str, uas: str = "") -> ServiceRuntime:
        return ServiceRuntime(
            ServiceIdentity(name, "test", uas), zenoh.open(client_config(router)), loop
        )

    ground, brain_rt, drones = runtime("ground"), runtime("brain"), runtime("drones", "u0")
    try:
        scenario, _ = load_scenario(REPO / "services/sim/scenarios/cs137_contour.toml")
        MissionServer(ground, mission_from_scenario(scenario, Datum(36, -115, 700), "test", "m1"))
        cmds = drones.subscribe(keys.swarm_cmd("test"), SwarmCommand)
        states = drones.subscribe(keys.swarm_state("test"), SwarmState)
        brain = Brain(brain_rt, "test", "brain")
        task = asyncio.create_task(brain.run())
        for uas in ("u0", "u1", "u2"):
            drones.declare_token(keys.uas_alive("test", uas))
        pubs = {
            u: drones.publisher(keys.fused("test", u), FusedMeasurement) for u in ("u0", "u1", "u2")
        }
        positions = {"u0": (7.0, 5.0), "u1": (4.0, 6.7), "u2": (4.0, 3.3)}
        for seq in range(20):
            for uas, (e, n) in positions.items():
                pubs[uas].put(_fused(uas, seq, e, n))
            await asyncio.sleep(0.05)
        command = (await cmds.get(timeout_s=5)).message
        while cmds.pending():
            command = (await cmds.get(timeout_s=1)).message
        assert sorted(s.uas_id for s in command.slots) == ["u0", "u1", "u2"]
        assert command.mode == "contour" and command.altitude_m == 10.0
        state = (await states.get(timeout_s=5)).message
        assert state.t_avg_cps > 0 and sorted(state.members) == ["u0", "u1", "u2"]
        drones.undeclare_token(keys.uas_alive("test", "u2"))
        await asyncio.sleep(0.5)
        while cmds.pending():
            command = (await cmds.get(timeout_s=1)).message
        assert sorted(s.uas_id for s in command.slots) == ["u0", "u1"]
        angles = [
            math.atan2(s.north_m - command.center_north_m, s.east_m - command.center_east_m)
            for s in command.slots
        ]
        gap = abs((angles[0] - angles[1] + math.pi) % (2 * math.pi) - math.pi)
        assert gap == pytest.approx(math.pi, abs=0.35), "two members sit opposite each other"
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
    finally:
        for rt in (ground, brain_rt, drones):
            rt.close()
