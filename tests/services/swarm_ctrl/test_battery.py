"""The battery: the emulator's drain model and the agent's reserve decision (pure)."""

from __future__ import annotations

import numpy as np
import pytest

from services.sim.autopilot import AutopilotEmulator, BatteryModel
from services.swarm_ctrl.battery import ReserveWatch, below_reserve, reserve_reason
from shared.scenario import ScenarioError, parse_scenario

S = 1_000_000_000


def test_drain_follows_power_over_capacity() -> None:
    model = BatteryModel(capacity_wh=100.0, hover_power_w=300.0, speed_power_w_per_mps2=5.0)
    # hover: 300 W for 60 s is 5 Wh of 100 Wh
    assert model.drain(1.0, 0.0, 60.0) == pytest.approx(0.95)
    # 2 m/s adds 20 W
    assert model.drain(1.0, 2.0, 60.0) == pytest.approx(1.0 - 320.0 * 60 / 360_000)
    # half the capacity drains twice as fast, and never below 0
    small = BatteryModel(capacity_wh=50.0)
    assert 1.0 - small.drain(1.0, 0.0, 60.0) == pytest.approx(2 * (1.0 - model.drain(1.0, 0, 60)))
    assert small.drain(0.01, 5.0, 3600.0) == 0.0
    with pytest.raises(ValueError, match="capacity"):
        BatteryModel(capacity_wh=0.0)


def test_emulator_drains_only_while_armed_and_faster_when_moving() -> None:
    still = AutopilotEmulator(1, (36.0, -115.0, 700.0), battery=BatteryModel(capacity_wh=10.0))
    still.step(10.0)
    assert still.battery == 1.0  # disarmed on the ground
    still.armed = True
    still.step(10.0)
    hover_drop = 1.0 - still.battery
    assert hover_drop == pytest.approx(300.0 * 10.0 / 36_000.0, rel=1e-6)
    moving = AutopilotEmulator(2, (36.0, -115.0, 700.0), battery=BatteryModel(capacity_wh=10.0))
    moving.armed = True
    moving.vel_ff = np.array([4.0, 0.0, 0.0])  # fly north at 4 m/s (GUIDED feed-forward)
    moving.mode = 4
    moving.step(10.0)
    assert 1.0 - moving.battery > hover_drop
    assert AutopilotEmulator(3, (36.0, -115.0, 700.0)).battery == 1.0  # default: full


def test_reserve_needs_a_sustained_low_reading() -> None:
    watch = ReserveWatch(hold_ns=3 * S)
    assert not watch.update(0.19, 0.2, 0)
    assert not watch.update(0.21, 0.2, 2 * S)  # recovered: the clock restarts
    assert not watch.update(0.19, 0.2, 3 * S)
    assert not watch.update(0.18, 0.2, 5 * S)
    assert watch.update(0.18, 0.2, 6 * S)
    assert not ReserveWatch().update(-1.0, 0.2, 10 * S)  # unknown never triggers
    assert below_reserve(0.1, 0.2) and not below_reserve(-1.0, 0.2)
    assert reserve_reason(0.184, 0.2) == "battery 18 % below the mission's reserve 20 %"


def _scenario(**swarm: object) -> dict:
    return {
        "duration_s": 10.0,
        "field": {},
        "swarm": {"n_uas": 3, "radius_m": 2.0, "start_center_m": [0.0, 0.0], **swarm},
        "mission": {"mode": "seek", "battery_reserve_fraction": 0.3},
    }


def test_scenario_sets_batteries_per_drone() -> None:
    scenario = parse_scenario(
        _scenario(battery_capacity_wh=80.0, uas=[{"index": 1, "battery_capacity_wh": 5.0}])
    )
    assert scenario.swarm.battery_capacity_wh == 80.0
    spec = scenario.swarm.uas_spec(1)
    assert spec is not None and spec.battery_capacity_wh == 5.0
    assert scenario.swarm.uas_spec(0) is None
    assert scenario.mission.battery_reserve_fraction == 0.3
    assert parse_scenario(_scenario()).swarm.battery_capacity_wh == 100.0
    with pytest.raises(ScenarioError, match="battery_capacity"):
        parse_scenario(_scenario(uas=[{"index": 0, "battery_capacity_wh": -1.0}]))
    with pytest.raises(ScenarioError, match="twice"):
        parse_scenario(_scenario(uas=[{"index": 0}, {"index": 0}]))
