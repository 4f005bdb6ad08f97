"""Chaos on a running 4-drone fleet (issue 8): links, processes, sensors, GPS, drones, brains.

One fleet for the module (see conftest.py); the faults run in file order, each test waits for
the swarm to fly again first ("the mission goes on"), and the last test stops the fleet and
checks that every fused measurement taken during any fault reached the ground recorder.

Bounds: the promises (lease 1 s, hold 1 s after the last command, sensor token gone ≤ 0.1 s and
streaming again ≤ 1 s, takeover ≤ 1 s), plus what a loaded 2-core machine needs where a bound
covers a Python process start or the vehicle's braking; the measured numbers go to
`bench/chaos.py` and docs/reliability.md.
"""

from __future__ import annotations

import json

import pytest

from tests.chaos import harness
from tests.chaos.harness import ChaosFleet, FaultResult

pytestmark = [
    pytest.mark.chaos,
    pytest.mark.mesh,
    pytest.mark.slow,
    pytest.mark.timeout(240),
    pytest.mark.asyncio(loop_scope="module"),
]

LEASE_S = 1.0
HOLD_AFTER_S = 1.0
HEALTH_PERIOD_S = 1.0
STOP_S = 5.0
"""Fault → the vehicle's true speed below 0.3 m/s: 1 s without commands, then braking from up
to 2 m/s — and the world (the emulated autopilots) itself starved on a loaded machine."""
RESTART_S = 40.0
"""A Python service process starting on a loaded 2-core machine (imports, session, device)."""


def _keep(results: list[FaultResult], result: FaultResult) -> FaultResult:
    results.append(result)
    print(json.dumps(result.as_json()))
    return result


@pytest.mark.parametrize(
    ("uas", "mode", "outage_s"),
    [("uas0", "cut", 3.0), ("uas1", "fade", 3.0), ("uas2", "cut", 10.0), ("uas3", "fade", 10.0)],
)
async def test_link_outage(
    fleet: ChaosFleet, results: list[FaultResult], uas: str, mode: str, outage_s: float
) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.link_outage(fleet, uas, mode, outage_s))
    assert r.detect_s is not None and r.detect_s <= 2 * LEASE_S, "the drone notices in its lease"
    agent_hold = r.extra["agent_hold_s"]
    assert agent_hold is not None and agent_hold <= HOLD_AFTER_S + HEALTH_PERIOD_S + 0.5, (
        "the agent holds 1 s after the last command (seen in its 1 Hz health)"
    )
    assert r.extra["hold_s"] is not None and r.extra["hold_s"] <= STOP_S, "the drone stops"
    assert r.recover_s is not None and r.recover_s <= 5.0, "fused flows to the ground again"
    assert r.extra["resume_s"] is not None and r.extra["resume_s"] <= 5.0, "the agent resumes"
    assert r.windows[uas][1] - r.windows[uas][0] > 5 * outage_s, "fused went on meanwhile"


async def test_link_flapping(fleet: ChaosFleet, results: list[FaultResult]) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.link_flapping(fleet, "uas0", cycles=5))
    assert r.detect_s is not None and r.detect_s <= 2 * LEASE_S
    assert r.recover_s is not None and r.recover_s <= 5.0


@pytest.mark.parametrize(("uas", "sensor"), [("uas1", "czt"), ("uas2", "clyc")])
async def test_sensor_unplug_replug(
    fleet: ChaosFleet, results: list[FaultResult], uas: str, sensor: str
) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.sensor_replug(fleet, uas, sensor))
    assert r.detect_s is not None and r.detect_s <= 0.1, "token gone ≤ 0.1 s"
    assert r.recover_s is not None and r.recover_s <= 1.0, "streaming again ≤ 1 s"
    assert r.extra["same_process"], "no restart"


async def test_rtk_loss(fleet: ChaosFleet, results: list[FaultResult]) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.rtk_loss(fleet, "uas3"))
    assert r.detect_s is not None and r.detect_s <= 2.0, "its measurements are flagged"
    assert r.extra["members"] == len(fleet.uas)
    assert r.extra["usable_max"] is not None and r.extra["usable_max"] < len(fleet.uas), (
        "its measurements are not used for control"
    )
    assert r.extra["slots_min"] == len(fleet.uas) and r.extra["uas_in_slots"], "formation holds"
    assert r.recover_s is not None and r.recover_s <= 2.0


@pytest.mark.parametrize("service", ["sensor-czt", "sensor-clyc", "fusion", "agent"])
async def test_sigkill_drone_service(
    fleet: ChaosFleet, results: list[FaultResult], service: str
) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.kill_and_restart(fleet, "uas1", service))
    assert r.detect_s is not None and r.detect_s <= 2 * LEASE_S
    assert r.extra["others_ok"], "the other drones go on"
    assert r.recover_s is not None and r.recover_s <= RESTART_S, "the service is back"
    assert r.extra["alive"]


@pytest.mark.parametrize("router", ["router-uas2", "router-ground"])
async def test_router_restart(fleet: ChaosFleet, results: list[FaultResult], router: str) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.router_restart(fleet, router))
    assert r.detect_s is not None and r.detect_s <= 2 * LEASE_S
    assert r.recover_s is not None and r.recover_s <= RESTART_S


async def test_brain_failover(fleet: ChaosFleet, results: list[FaultResult]) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.brain_failover(fleet))
    assert r.recover_s is not None and r.recover_s <= 1.0, "the standby takes over within 1 s"
    assert r.extra["old_after_restart"] == 0, "a restarted replica does not pre-empt"
    assert not harness.never_two(fleet)
    await fleet.wait_flying(30)  # the mission continues


async def test_every_brain_lost(fleet: ChaosFleet, results: list[FaultResult]) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.brains_lost(fleet))
    assert r.extra["all_held"], "every agent holds without swarm commands"
    assert r.detect_s is not None and r.detect_s <= HOLD_AFTER_S + HEALTH_PERIOD_S + 0.5
    assert r.extra["stopped_s"] is not None and r.extra["stopped_s"] <= STOP_S
    assert r.recover_s is not None and r.recover_s <= RESTART_S
    assert len(r.extra["brains"]) == 1, "one active replica after the restart"
    assert r.extra["moving_again_s"] is not None


async def test_ground_station_restart(fleet: ChaosFleet, results: list[FaultResult]) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.ground_station_restart(fleet))
    assert r.recover_s is not None and r.recover_s <= RESTART_S
    assert r.extra["mission_kept"], "the first recording is kept, not overwritten"


async def test_one_of_four_drones_lost(fleet: ChaosFleet, results: list[FaultResult]) -> None:
    await fleet.wait_flying(60)
    r = _keep(results, await harness.drone_lost(fleet, "uas3"))
    assert r.detect_s is not None and r.detect_s <= 2 * LEASE_S, "re-spaced to three"
    assert r.extra["lost_uas_absent"]
    assert r.extra["spacing_err_rad"] is not None and r.extra["spacing_err_rad"] < 0.05
    assert r.extra["centre_moved_m"] is not None and r.extra["centre_moved_m"] > 1.0, (
        "the mission goes on"
    )
    assert r.recover_s is not None and r.recover_s <= 5.0, "the drone rejoins"


async def test_nothing_was_lost(fleet: ChaosFleet, results: list[FaultResult]) -> None:
    """Last: stop the fleet in order; every fused measurement of every fault window is in the
    ground station's recording, and its own count of missing measurements is zero."""
    await fleet.wait_flying(60)
    await fleet.shutdown()
    harness.account_losses(fleet.out, results)
    (fleet.out / "chaos.json").write_text(json.dumps([r.as_json() for r in results], indent=1))
    lost = {r.fault: r.lost for r in results if r.lost}
    assert not lost, f"fused measurements lost: {lost}"
    metrics = json.loads((fleet.out / "metrics.json").read_text())
    assert metrics["fused_lost"] == 0
    assert not harness.never_two(fleet)
