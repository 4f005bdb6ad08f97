"""The world's emulated GR1 counts what the scenario's field says it counts."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.sim.emulators.gr1 import EmulatedGR1
from services.sim.world import WorldDrone


@pytest.mark.parametrize(("total_cps", "background_cps"), [(500.0, 20.0), (80.0, 60.0)])
def test_counted_rate_matches_the_field(
    tmp_path: Path, total_cps: float, background_cps: float
) -> None:
    """`radswarm sim run` counts `Field.rate_cps`; the mesh fleet's detector must count the
    same on average (above its LLD, live-time corrected), or the fleet follows another contour."""
    czt = EmulatedGR1("GR1A-0001", device_dir=tmp_path, seed=7, tick_s=0.02)
    drone = WorldDrone(0, "uas0", None, czt, None, None)  # type: ignore[arg-type]
    drone.set_czt_counted(total_cps, background_cps)
    device = czt.device
    duration_s = 200.0
    for _ in range(200):
        device.generate(duration_s / 200)
    events = device.counters.events
    live_s = duration_s - events * device.dead_time_s
    rate_cps = events / live_s
    sigma_cps = events**0.5 / live_s
    assert abs(rate_cps - total_cps) < 4 * sigma_cps, (rate_cps, total_cps, sigma_cps)
    assert device.counters.below_lld > 0  # the LLD does cut: the compensation is needed
