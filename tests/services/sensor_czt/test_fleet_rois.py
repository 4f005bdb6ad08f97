"""The CZT service grows its ROI set from the fleet's peak reports (any drone's)."""

from __future__ import annotations

import asyncio
from collections import Counter
from pathlib import Path

from services.sensor_czt.config import CztConfig
from services.sensor_czt.service import CztService
from shared.mesh.bridge import Received
from shared.messages import NuclideId, PeakReport


class _Runtime:
    def __init__(self) -> None:
        self.counters: Counter[str] = Counter()

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n


def _report(
    uas: str, *nuclides: tuple[str, float], sensor: str = "czt-GR1A-0002"
) -> Received[PeakReport]:
    message = PeakReport(
        t_ns=1, seq=0, uas_id=uas, sensor_id=sensor, live_time_s=5.0, real_time_s=5.0,
        nuclides=[NuclideId(name=n, confidence=c) for n, c in nuclides],
    )  # fmt: skip
    return Received(key=f"rs/demo/uas/{uas}/sensor/{sensor}/peaks", message=message)


async def _feed(items: list[Received[PeakReport]]):
    for item in items:
        yield item


def test_another_drones_identification_adds_its_main_lines(tmp_path: Path) -> None:
    service = CztService(CztConfig(uas="uas0", fleet="demo", devices=str(tmp_path)))
    runtime = _Runtime()
    clyc = "clyc-EMO-0003"
    reports = [
        _report("uas2", ("Ir192", 0.9), ("Zn65", 0.7), ("Be7", 0.2)),
        _report("uas1", ("Ag110m", 0.9), sensor=clyc),  # CLYC reports never add ROIs
        _report("uas1", ("Ag110m", 0.9), sensor=clyc),
        _report("uas2", ("Ir192", 1.0), ("Be7", 0.3), ("Xx999", 0.9)),  # Zn65 once only
        _report("uas2", ("Ir192", 1.0), ("Be7", 0.3), ("Xx999", 0.9)),
    ]
    asyncio.run(service.follow_identifications(runtime, _feed(reports)))  # type: ignore[arg-type]
    names = service.rois.names
    assert {"ir192_317", "ir192_468"} <= names  # named twice in a row by uas2's CZT (316.51 keV)
    assert not {"be7_478", "zn65_1116", "ag110m_658"} & names
    assert "cs137_662" in names  # the configured set stays
    assert runtime.counters["czt_roi_unknown_nuclide"] == 1  # Xx999, confirmed once, unknown
    assert runtime.counters["czt_rois_added"] == len(names) - 5  # five defaults
    assert service.driver.rois is service.rois  # the sessions see the same set
