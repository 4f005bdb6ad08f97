"""`GroundStation.finish`: final gap fill, the contour into the MCAP before it closes, products."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from tests.services.ground_station.synthetic import LEVEL_CPS, spiral_recording


class _QuietMesh:
    """A runtime whose drones have nothing more to give (every query answers nothing)."""

    def __init__(self) -> None:
        self.queries: list[str] = []

    async def get(self, selector: str, _type: Any, **_: Any) -> list[Any]:
        self.queries.append(selector)
        return []

    def count(self, name: str, n: int = 1) -> None:
        raise AssertionError(f"nothing was recovered, yet {name} += {n}")


async def test_finish_logs_the_contour_then_writes_the_products(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    source = spiral_recording(duration_s=60.0, clyc=False, spectra=False)
    assert source.mission is not None
    mesh = _QuietMesh()
    station = GroundStation(mesh, source.mission, tmp_path, ProductOptions())  # type: ignore[arg-type]
    for message in source.sorted_fused():
        station.record(f"rs/test/uas/{message.uas_id}/fused", message)
    await station.finish()
    assert any(q.endswith("?last") for q in mesh.queries)  # the final fill ran
    with (tmp_path / "mission.mcap").open("rb") as handle:
        topics = [c.topic for _, c, _ in make_reader(handle).iter_messages()]
    assert topics.count("/contour") == 1 and topics[-1] == "/contour"
    doc = json.loads((tmp_path / "contour.geojson").read_text())
    assert doc["features"][0]["properties"]["level_cps"] == LEVEL_CPS
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["fused_measurements"] == len(source.sorted_fused())
    assert metrics["fused_lost"] == 0
