"""Chaos: a drone's battery runs low while its radio link is cut (4 drones, two brains).

uas3 has a 10 Wh battery (≈ 96 s armed before 80 % is used; the others 100 Wh). Its link to the
ground is cut once the swarm flies, so the decision to go home is the drone's alone: its agent
must send it home (RTL) below the mission's 20 % reserve and declare `returning` with no ground
in reach. When the link heals, the ground sees the token, the active brain gives uas3 no slot,
and the three others fly on with the mission.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import Path

import pytest
import pytest_asyncio

from shared import keys
from tests.chaos.harness import FLEET, ChaosFleet, now_ns, wait_until

pytestmark = [
    pytest.mark.chaos,
    pytest.mark.mesh,
    pytest.mark.slow,
    pytest.mark.timeout(420),
    pytest.mark.asyncio(loop_scope="module"),
]

REPO = Path(__file__).resolve().parents[2]
LOW = "uas3"
OTHERS = ("uas0", "uas1", "uas2")


@pytest_asyncio.fixture(scope="module", loop_scope="module")
async def fleet(tmp_path_factory: pytest.TempPathFactory) -> AsyncIterator[ChaosFleet]:
    tmp = tmp_path_factory.mktemp("chaos-battery")
    scenario = tmp / "low_battery.toml"
    base = (REPO / "services" / "sim" / "scenarios" / "cs137_contour.toml").read_text()
    scenario.write_text(base + "\n[[swarm.uas]]\nindex = 3\nbattery_capacity_wh = 10.0\n")
    chaos = ChaosFleet(tmp / "fleet", drones=4, scenario_path=scenario)
    try:
        await chaos.start()
        await chaos.wait_flying()
        yield chaos
    finally:
        if not chaos.stopped:
            await chaos.shutdown()


def _leaving(fleet: ChaosFleet, after_ns: int) -> bool:
    return any(
        h.status == "degraded" and "out of the formation: battery" in h.detail
        for _, h in fleet.drone[LOW].health_of("agent", LOW, after_ns)
    )


async def test_low_battery_return_while_the_link_is_cut(fleet: ChaosFleet) -> None:
    assert fleet.ground is not None
    assert not _leaving(fleet, 0), "the battery ran low before the link was cut: no chaos"
    proxy = fleet.demo.proxies[LOW]
    returning = keys.uas_returning(FLEET, LOW)
    t_cut = now_ns()
    proxy.cut()
    try:
        left = await wait_until(lambda: _leaving(fleet, t_cut), 150.0, step_s=0.2)
        assert left is not None, "the agent did not send its drone home alone"
        on_drone = fleet.drone[LOW].token_change(returning, True, t_cut)
        assert on_drone is not None, "returning was declared on the drone, without the ground"
        assert fleet.ground.token_change(returning, True, t_cut) is None  # the link is down
    finally:
        t_heal = now_ns()
        proxy.heal()

    seen = await wait_until(
        lambda: fleet.ground.token_change(returning, True, t_heal) is not None, 20.0
    )
    assert seen is not None, "the ground never saw uas3 returning"

    def respaced() -> bool:
        recent = [c for t, c in list(fleet.ground.commands) if t >= seen]
        return bool(recent) and sorted(s.uas_id for s in recent[-1].slots) == list(OTHERS)

    assert await wait_until(respaced, 10.0) is not None, "uas3 kept its slot"

    def flying(uas: str) -> bool:
        health = fleet.drone[uas].health_of("agent", uas, seen)
        return bool(health) and health[-1][1].detail.startswith("flying")

    t_check = now_ns()
    assert await wait_until(lambda: all(flying(u) for u in OTHERS), 30.0) is not None
    for uas in OTHERS:  # the mission goes on: the three others move on the contour
        assert await wait_until(lambda u=uas: fleet.moving_at(u, t_check) is not None, 30.0)
    recent = [c for t, c in list(fleet.ground.commands) if t >= t_check]
    assert recent and all(c.mode == "contour" for c in recent)
    assert all(LOW not in {s.uas_id for s in c.slots} for c in recent)
