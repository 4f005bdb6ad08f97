"""The ground station's observer hooks: every recorded message reaches them, failures do not."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from tests.dashboard import fixtures as fx


class _Runtime:
    """What `GroundStation.record` needs of a ServiceRuntime: counters."""

    def __init__(self) -> None:
        self.counters: Counter[str] = Counter()

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n


def test_observers_see_recorded_messages_and_a_failing_one_is_counted(tmp_path: Path) -> None:
    runtime = _Runtime()
    station = GroundStation(runtime, fx.mission(), tmp_path, ProductOptions())  # type: ignore[arg-type]
    seen: list[tuple[str, int]] = []

    def broken(_key: str, _message: object) -> None:
        raise RuntimeError("observer bug")

    station.observers += [broken, lambda key, message: seen.append((key, message.seq))]
    key, first = fx.fused("uas0", "czt-GR1A-0001", 1.0, 2.0, 10, seq=0)
    station.record(key, first)
    station.record(key, first)  # a duplicate is not passed on
    station.record(*fx.fix("uas0", 1.0, 2.0, seq=5))
    try:
        assert seen == [(key, 0), (fx.fix("uas0", 0, 0)[0], 5)]
        assert runtime.counters["observer_errors"] == 2
        assert station.ledger.count == 1  # the recorder went on
    finally:
        station.log.close()
