"""A refine revision on the mesh makes the swarm orbit its target.

The ground serves the mission; the brain runs for real; three drones are perfect vehicles that
fly the setpoint their own `SetpointPlanner` (the agent's gate) makes of the brain's commands
and report it as their fused position. The ground then puts a refine revision (the target in
the mission, as the refiner issues it): the drones go onto the circle, spread along it and
turn; then another target.
"""

from __future__ import annotations

import asyncio
import math
import time

import msgspec
import pytest
import zenoh

from services.swarm_ctrl.brain import Brain
from services.swarm_ctrl.setpoints import SetpointPlanner
from shared import keys
from shared.geo import Datum
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import FusedMeasurement, SwarmCommand
from shared.mission import MissionServer
from shared.scenario import load_scenario, mission_from_scenario
from shared.swarm.refine_leg import ORBIT_SPEED_FRACTION
from tests.mesh.conftest import REPO

pytestmark = [pytest.mark.mesh, pytest.mark.timeout(60)]

DRONES = ("u0", "u1", "u2")


def _fused(uas: str, seq: int, east: float, north: float) -> FusedMeasurement:
    return FusedMeasurement(
        t_ns=time.time_ns(), seq=seq, uas_id=uas, sensor_id="czt-X", batch_seq=seq,
        duration_ns=100_000_000, live_time_s=0.1, gross_counts=40, gross_rate_cps=400.0,
        lat_deg=36.0, lon_deg=-115.0, alt_m=710.0, east_m=east, north_m=north, up_m=10.0,
        pos_unc_m=0.02, fix="rtk_fixed",
    )  # fmt: skip


async def test_a_refine_revision_makes_the_swarm_orbit_its_target(router: str) -> None:
    loop = asyncio.get_running_loop()

    def runtime(name: str, uas: str = "") -> ServiceRuntime:
        return ServiceRuntime(
            ServiceIdentity(name, "test", uas), zenoh.open(client_config(router)), loop
        )

    ground, brain_rt, drones = runtime("ground"), runtime("brain"), runtime("drones", "u0")
    try:
        scenario, _ = load_scenario(REPO / "services/sim/scenarios/three_sources.toml")
        plan = mission_from_scenario(scenario, Datum(36, -115, 700), "test", "m1")
        server = MissionServer(ground, plan)
        commands = drones.subscribe(keys.swarm_cmd("test"), SwarmCommand, maxsize=4096)
        brain_task = asyncio.create_task(Brain(brain_rt, "test", "brain").run())
        planners = {
            u: SetpointPlanner(u, plan.geofence, max_speed_mps=plan.max_speed_mps, mission_id="m1")
            for u in DRONES
        }
        pubs = {u: drones.publisher(keys.fused("test", u), FusedMeasurement) for u in DRONES}
        position = {"u0": (10.0, 30.0), "u1": (12.0, 33.0), "u2": (8.0, 31.0)}
        for uas in DRONES:
            drones.declare_token(keys.uas_alive("test", uas))
        track: list[tuple[float, dict[str, tuple[float, float]], SwarmCommand | None]] = []
        newest: list[SwarmCommand | None] = [None]

        async def fly(seconds: float) -> None:
            """Perfect vehicles: each drone is where its planner's setpoint is."""
            seq = len(track)
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                for received in commands.drain():
                    newest[0] = received.message
                    for planner in planners.values():
                        planner.offer(received.message, time.time_ns())
                now = time.time_ns()
                for uas, planner in planners.items():
                    if planner.latest is not None:
                        sp = planner.setpoint(now, (*position[uas], 10.0))
                        position[uas] = (sp.east_m, sp.north_m)
                    pubs[uas].put(_fused(uas, seq, *position[uas]))
                seq += 1
                track.append((time.monotonic(), dict(position), newest[0]))
                await asyncio.sleep(0.05)

        await fly(2.0)  # the contour mission runs
        assert newest[0] is not None and newest[0].mode == "contour"
        refine = msgspec.structs.replace(
            plan, t_ns=time.time_ns(), seq=1, mode="refine", refine_east_m=26.0,
            refine_north_m=38.0, refine_radius_m=3.5, refine_channel="gross",
            issued_by="auto-refiner",
        )  # fmt: skip
        server.put(refine)
        await fly(1.0)  # the brain takes it up: onto the circle, each on its bearing
        assert track[-1][2] is not None and track[-1][2].mode == "refine"
        for e, n in track[-1][1].values():
            assert math.hypot(e - 26.0, n - 38.0) == pytest.approx(3.5, abs=0.05)
        await fly(14.0)  # they spread evenly along it (at most 240° at 0.34 rad/s)
        since = len(track)
        await fly(6.0)
        orbit = track[since:]
        assert all(cmd is not None and cmd.mode == "refine" for _, _, cmd in orbit)
        last = orbit[-1][2]
        assert last is not None
        assert (last.center_east_m, last.center_north_m, last.radius_m) == (26.0, 38.0, 3.5)
        rate = last.spin_rate_radps
        assert rate == pytest.approx(ORBIT_SPEED_FRACTION * plan.max_speed_mps / 3.5)
        for _, where, _ in orbit:  # every drone on the circle, evenly spaced
            angles = sorted(
                math.atan2(n - 38.0, e - 26.0) % (2 * math.pi) for e, n in where.values()
            )
            for e, n in where.values():
                assert math.hypot(e - 26.0, n - 38.0) == pytest.approx(3.5, abs=0.05)
            gaps = [b - a for a, b in zip(angles, [*angles[1:], angles[0] + 2 * math.pi],
                                          strict=True)]  # fmt: skip
            assert gaps == pytest.approx([2 * math.pi / 3] * 3, abs=0.05)
        # and it turns: u0's bearing advances at the spin rate
        (t0, first, _), (t1, final, _) = orbit[0], orbit[-1]
        a0 = math.atan2(first["u0"][1] - 38.0, first["u0"][0] - 26.0)
        a1 = math.atan2(final["u0"][1] - 38.0, final["u0"][0] - 26.0)
        turned = (a1 - a0) % (2 * math.pi)
        assert turned == pytest.approx(rate * (t1 - t0), abs=0.25)
        # a new target: a new orbit there
        server.put(msgspec.structs.replace(
            refine, t_ns=time.time_ns(), seq=2, refine_east_m=35.0, refine_north_m=28.0,
            refine_radius_m=4.0,
        ))  # fmt: skip
        await fly(2.0)
        moved = track[-1]
        assert moved[2] is not None and (moved[2].center_east_m, moved[2].radius_m) == (35, 4)
        for e, n in moved[1].values():
            assert math.hypot(e - 35.0, n - 28.0) == pytest.approx(4.0, abs=0.05)
        assert all(p.counters["rejected_impossible"] == 0 for p in planners.values())
        brain_task.cancel()
        await asyncio.gather(brain_task, return_exceptions=True)
    finally:
        for rt in (ground, brain_rt, drones):
            rt.close()
