"""The world's emulated detectors see the sum of each source's own nuclide spectrum.

Independent references: the field's 1/R² law (`Field.rate_cps`) for the counted total, and the
evaluated line energies of Cs-137 (661.7 keV) and Co-60 (1173.2, 1332.5 keV) for where each
source's photopeaks must be.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from services.sim.world import World
from shared.scenario import build_field, parse_scenario

TWO_NUCLIDES = {
    "duration_s": 60.0,
    "field": {
        "background_cps": 2.0,
        "sources": [
            {"position_m": [0.0, 0.0], "strength_cps_at_1m": 1.0e5},
            {"position_m": [30.0, 0.0], "strength_cps_at_1m": 1.0e5, "nuclide": "Co60"},
        ],
    },
    "swarm": {"n_uas": 1, "radius_m": 2.0, "start_center_m": [0.0, 0.0]},
    "mission": {"mode": "seek"},
}


def _window(drone, lo_keV: float, hi_keV: float) -> float:
    energies = drone.czt.device.detector.energy_keV(np.arange(drone.czt.device.detector.n_channels))
    mask = (energies >= lo_keV) & (energies < hi_keV)
    return float(drone.czt.device.expected_cps[mask].sum())


def _net(drone, lo_keV: float, hi_keV: float) -> float:
    """Window minus the mean of two equal side windows (the continuum under a peak)."""
    width = hi_keV - lo_keV
    sides = _window(drone, lo_keV - width / 2, lo_keV) + _window(drone, hi_keV, hi_keV + width / 2)
    return _window(drone, lo_keV, hi_keV) - sides


@pytest.fixture
def world(tmp_path: Path) -> World:
    scenario = parse_scenario(TWO_NUCLIDES)
    world = World(scenario, build_field(scenario, tmp_path), tmp_path, n_drones=1)
    world.build()
    return world


@pytest.mark.parametrize(("east_m", "near"), [(3.0, "Cs137"), (27.0, "Co60")])
def test_spectrum_is_the_sum_of_the_sources(world: World, east_m: float, near: str) -> None:
    drone = world.drones[0]
    total = float(world.gamma_field.rate_cps(east_m, 4.0))
    counted = world.counted_by_nuclide(east_m, 4.0, 0.0, total)
    decays = drone.set_czt_scene(world.scene, counted, world.gamma_field.background_cps)
    lld = drone.czt.device.lld_channel
    assert drone.czt.device.expected_cps[lld:].sum() == pytest.approx(total, rel=1e-6)
    cs_peak = _net(drone, 650.0, 675.0)
    co_peak = _net(drone, 1315.0, 1350.0)
    if near == "Cs137":
        assert cs_peak > 20 * co_peak
    else:
        assert co_peak > 5 * cs_peak  # Cs-137 is 27 m off: its peak is still seen
    weights = world.scene.clyc_line_weights(decays)
    assert len(weights) == len(world.clyc_model.lines)
    assert sum(weights) == pytest.approx(1.0)


def test_both_peaks_midway(world: World) -> None:
    drone = world.drones[0]
    total = float(world.gamma_field.rate_cps(15.0, 0.0))
    counted = world.counted_by_nuclide(15.0, 0.0, 0.0, total)
    assert counted[world.scene.nuclides.index("Cs137")] == pytest.approx(
        counted[world.scene.nuclides.index("Co60")], rel=0.05
    )
    drone.set_czt_scene(world.scene, counted, world.gamma_field.background_cps)
    assert _net(drone, 650.0, 675.0) > 0.01 * total
    assert _net(drone, 1315.0, 1350.0) > 0.005 * total


def test_detectors_are_set_for_the_middle_of_the_tick(world: World) -> None:
    """The rates hold for a tick: taken where the drone will be half a tick on, the counts do
    not lag the position (a lag is a bias along track, opposite on opposite lanes)."""
    from services.sim.world import TICK_S

    drone = world.drones[0]
    ap = drone.autopilot
    ap.pos_ned[:] = (0.0, 4.0, -10.0)  # north, east, down (4 m east of home)
    ap.vel_ned[:] = (0.0, 2.0, 0.0)  # 2 m/s east
    truth = world.update_devices(0.0)
    east_now = truth[0][0]
    east_mid = east_now + 2.0 * TICK_S / 2
    lld = drone.czt.device.lld_channel
    counted = float(drone.czt.device.expected_cps[lld:].sum())
    north = truth[0][1]
    assert counted == pytest.approx(float(world.gamma_field.rate_cps(east_mid, north)), rel=1e-6)
    assert truth[0][3] == pytest.approx(float(world.gamma_field.rate_cps(east_now, north)))
    assert counted != pytest.approx(truth[0][3], rel=1e-3)
