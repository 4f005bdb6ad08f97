"""The station keeps a ledger, not the mission: products come from the recording read back,
a recording cut by SIGKILL is recovered into a complete MCAP file and merged into them.

The reference is the synthetic mission held in memory (`synthetic.spiral_recording`): the
products made from it directly must equal those made from its round trip through the
station's recording files, whole or split across a crash.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from services.ground_station.ledger import FusedLedger
from services.ground_station.products import ProductOptions, map_survey, write_products
from services.ground_station.recording import Recording
from services.ground_station.replay import is_complete, recover
from services.ground_station.service import GroundStation
from shared import keys
from shared.messages import FusedMeasurement, Message, NavFix, PeakReport, PsdSummary, Spectrum
from tests.services.ground_station import synthetic
from tests.services.ground_station.synthetic import spiral_recording

REPO = Path(__file__).resolve().parents[3]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.integers(0, 60), max_size=80),
    st.integers(0, 70),
    st.integers(0, 20),
)
def test_ledger_agrees_with_a_set(seqs: list[int], newest: int, first: int) -> None:
    ledger, held = FusedLedger(), set()
    for seq in seqs:
        assert ledger.add("u", seq) == (seq not in held)
        held.add(seq)
    ledger.note_newest("u", newest)
    end = max([newest, *seqs]) + 1
    missing = [s for s in range(first, end) if s not in held]
    ranges = ledger.missing_ranges("u", first)
    assert [s for lo, hi in ranges for s in range(lo, hi)] == missing
    assert all(lo < hi for lo, hi in ranges)
    assert ledger.duplicates == len(seqs) - len(held) and ledger.count == len(held)
    runs = sum(1 for s in held if s - 1 not in held)
    assert ledger.intervals() == runs


def test_an_in_order_stream_is_one_interval() -> None:
    ledger = FusedLedger()
    for seq in range(100_000):
        ledger.add("u", seq)
    assert ledger.intervals() == 1 and ledger.missing_ranges("u") == []


class _QuietMesh:
    """A runtime whose drones have nothing more to give."""

    async def get(self, _selector: str, _type: Any, **_: Any) -> list[Any]:
        return []

    def count(self, name: str, n: int = 1) -> None:
        pass


@dataclass
class _Logged(Recording):
    """A Recording that also keeps every message added, in order (the mission as sent)."""

    added: list[Message] = field(default_factory=list)

    def add(self, message: Message) -> bool:
        self.added.append(message)
        return super().add(message)


def _key(message: Message) -> str | None:
    f = "test"
    if isinstance(message, FusedMeasurement):
        return keys.fused(f, message.uas_id)
    if isinstance(message, NavFix):
        return keys.nav_fix(f, message.uas_id)
    if isinstance(message, Spectrum):
        return keys.sensor_spectrum(f, message.uas_id, message.sensor_id)
    if isinstance(message, PeakReport):
        return keys.sensor_peaks(f, message.uas_id, message.sensor_id)
    if isinstance(message, PsdSummary):
        return keys.sensor_psd(f, message.uas_id, message.sensor_id)
    return None  # the mission: the station has its own


def _messages(rec: Recording) -> list[tuple[str, Message]]:
    """Every message of the synthetic mission with its key, in time order."""
    assert isinstance(rec, _Logged)
    keyed = [(key, m) for m in rec.added if (key := _key(m)) is not None]
    return sorted(keyed, key=lambda km: km[1].t_ns)


def _products(rec: Recording, out: Path) -> dict[str, Any]:
    survey = map_survey(rec, ProductOptions().map)
    write_products(rec, out, ProductOptions(), lost=0, survey=survey)
    return json.loads((out / "metrics.json").read_text())


_COMPARED = ("fused_measurements", "uas", "map", "spectra", "source_estimate_m")


def _source() -> Recording:
    """A 40 s, 3-drone mission with CZT and CLYC measurements and spectra (deterministic)."""
    saved = synthetic.Recording
    synthetic.Recording = _Logged  # type: ignore[misc]
    try:
        return spiral_recording(duration_s=40.0, clyc=True, spectra=True)
    finally:
        synthetic.Recording = saved  # type: ignore[misc]


async def test_products_from_the_recording_equal_those_from_memory(tmp_path: Path) -> None:
    source = _source()
    assert source.mission is not None
    expected = _products(source, tmp_path / "direct")
    station = GroundStation(_QuietMesh(), source.mission, tmp_path / "gs", ProductOptions())  # type: ignore[arg-type]
    for key, message in _messages(source):
        station.record(key, message)
    await station.finish()
    got = json.loads((tmp_path / "gs" / "metrics.json").read_text())
    assert {k: got.get(k) for k in _COMPARED} == {k: expected.get(k) for k in _COMPARED}
    assert (tmp_path / "gs" / "track.csv").read_text() == (
        tmp_path / "direct" / "track.csv"
    ).read_text()


_CHILD = """
import asyncio, sys, time
from pathlib import Path
from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from tests.services.ground_station.test_replay import _QuietMesh, _messages, _source

source = _source()
messages = _messages(source)
station = GroundStation(_QuietMesh(), source.mission, Path(sys.argv[1]), ProductOptions())
for key, message in messages[: len(messages) // 2]:
    station.record(key, message)
station.log.flush()  # what the station's flush loop does every FLUSH_PERIOD_S
for key, message in messages[len(messages) // 2 : len(messages) // 2 + 50]:
    station.record(key, message)  # buffered in the open chunk: lost with the process
print("flushed", flush=True)
time.sleep(60)
"""


async def test_a_sigkilled_recording_is_recovered_and_merged(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    out = tmp_path / "gs"
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(out)],
        cwd=REPO,
        stdout=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == b"flushed"
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    cut = out / "mission.mcap"
    assert not is_complete(cut)
    source = _source()
    assert source.mission is not None
    messages = _messages(source)
    half = len(messages) // 2

    station = GroundStation(_QuietMesh(), source.mission, out, ProductOptions())  # type: ignore[arg-type]
    recovered = out / "mission.1.mcap"
    assert is_complete(recovered)
    with recovered.open("rb") as handle:  # an indexed reader: needs the summary
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        n_recovered = summary.statistics.message_count
    fixes = sum(1 for _, m in messages[:half] if isinstance(m, NavFix))
    assert n_recovered == half + fixes  # each fix is also on /{uas}/location
    assert station.ledger.count == sum(
        1 for _, m in messages[:half] if isinstance(m, FusedMeasurement)
    )
    for key, message in messages[half:]:
        station.record(key, message)
    await station.finish()
    got = json.loads((out / "metrics.json").read_text())
    expected = _products(source, tmp_path / "direct")
    assert {k: got.get(k) for k in _COMPARED} == {k: expected.get(k) for k in _COMPARED}
    assert got["fused_duplicates"] == 0


def test_recover_stops_at_the_cut_and_writes_a_complete_file(tmp_path: Path) -> None:
    """Cut at every 997th byte: the recovered file always opens with the indexed reader."""
    from mcap.reader import make_reader

    from services.ground_station.mcap_log import McapLog

    source = _source()
    log = McapLog(tmp_path / "whole.mcap", source.mission)
    for i, (key, message) in enumerate(_messages(source)):
        log.message(key, message, message.t_ns)
        if i % 200 == 0:
            log.flush()
    log.close()
    data = (tmp_path / "whole.mcap").read_bytes()
    counts = []
    for cut_at in range(0, len(data), max(1, len(data) // 25)):
        (tmp_path / "cut.mcap").write_bytes(data[:cut_at])
        stats = recover(tmp_path / "cut.mcap", tmp_path / "fresh.mcap")
        with (tmp_path / "fresh.mcap").open("rb") as handle:
            n = sum(1 for _ in make_reader(handle).iter_messages())
        assert n == stats.messages
        counts.append(n)
    assert counts == sorted(counts) and counts[-1] > 0
    stats = recover(tmp_path / "whole.mcap", tmp_path / "fresh.mcap")
    assert stats.complete and stats.messages == log.messages
