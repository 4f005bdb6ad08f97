"""The ground station publishes its live source estimate on `rs/{f}/ground/sources`.

Test data: `tests/services/ground_station/synthetic.spiral_recording` (Poisson counts of a
1/R² source written out in that helper), recorded into a station on a loopback router.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
import zenoh

from services.ground_station.live_sources import LiveOptions, LiveSources
from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from services.ground_station.sources import EstimateOptions
from shared import keys
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import SourceEstimates
from tests.services.ground_station.synthetic import SOURCE_M, spiral_recording

pytestmark = pytest.mark.mesh

FAST = EstimateOptions(source_plane_up_m=9.0, k_max=2, profile_check=False)


async def test_the_station_publishes_source_estimates(router: str, tmp_path: Path) -> None:
    source = spiral_recording(duration_s=60.0, clyc=False, spectra=False)
    assert source.mission is not None
    loop = asyncio.get_running_loop()
    ground = ServiceRuntime(
        ServiceIdentity("ground-station", "test"), zenoh.open(client_config(router)), loop
    )
    viewer = ServiceRuntime(
        ServiceIdentity("viewer", "test"), zenoh.open(client_config(router)), loop
    )
    try:
        received = viewer.subscribe(keys.ground_sources("test"), SourceEstimates)
        live = LiveSources(lambda m: None, options=LiveOptions(estimate=FAST))
        station = GroundStation(ground, source.mission, tmp_path, ProductOptions(),
                                live_sources=live)  # fmt: skip
        for m in source.sorted_fused():
            station.record(f"rs/test/uas/{m.uas_id}/fused", m)
        task = asyncio.create_task(station._sources_loop(live))
        got = await asyncio.wait_for(anext(aiter(received)), 60)
        task.cancel()
        message = got.message
        assert got.key == "rs/test/ground/sources" and message.mission_id == "spiral-1"
        assert message.n_measurements == len(source.sorted_fused())
        best = message.sources[0]
        assert abs(best.east_m - SOURCE_M[0]) < 0.5 and abs(best.north_m - SOURCE_M[1]) < 0.5
        assert any(s.reported for s in message.sources)
        assert {c.channel for c in message.channels} >= {"gross", "Cs137"}
        assert station.sources == message
    finally:
        ground.close()
        viewer.close()
