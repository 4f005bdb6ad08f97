"""The ground station: mission server, recorder of every stream, gap filler, mission products.

It serves the mission (`rs/{f}/mission`), records every stream of the fleet into
`mission.mcap`, and keeps the fused measurements complete: every few seconds, and once more at
the end, it asks each drone's fusion service for its newest `seq` (`?last`) and fetches every
missing range from the history queryable (`?seq_lo=A;seq_hi=B`), so that a link outage loses
nothing. On SIGTERM it does the final fill, logs the contour estimated from the measurements
(`/contour`, foxglove.GeoJSON), closes the recording and writes the products.

Memory stays bounded however long the mission: what is received goes to the recording on disk
(flushed every `FLUSH_PERIOD_S`), and the station keeps only which fused seqs it holds
(`FusedLedger`, a few intervals per drone) plus what the live dashboard shows (bounded by
itself). The products are computed from the recording read back at the end — every file of
this mission, including one a crash cut off and the restart recovered (`replay.py`), so they
are always made from what was recorded.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec

from services.ground_station.ledger import FusedLedger
from services.ground_station.live_sources import LiveSources
from services.ground_station.mcap_log import McapLog
from services.ground_station.products import ProductOptions, map_survey, write_products
from services.ground_station.recording import Recording
from services.ground_station.replay import (
    SENSOR_TYPES,
    fused_seqs,
    is_complete,
    mission_of,
    recording_from_files,
    recover,
)
from shared import keys
from shared.mesh.bridge import LivelinessWatch, Subscription
from shared.mesh.runtime import ServiceRuntime
from shared.messages import (
    CountBatch,
    FusedMeasurement,
    Health,
    Message,
    Mission,
    NavFix,
    PeakReport,
    PsdSummary,
    SourceEstimates,
    Spectrum,
    SwarmCommand,
    SwarmState,
)
from shared.mission import MissionServer
from shared.signing import SigningKey

log = logging.getLogger(__name__)

GAP_FILL_PERIOD_S = 5.0
FLUSH_PERIOD_S = 2.0
"""How often the recording's open chunk is written out: what a crash can lose of it."""
RECORDING = "mission.mcap"
FIRST_SEQ_FILE = "fused_first_seq.json"
HISTORY_PAGE = 1000


@dataclass
class GroundStation:
    runtime: ServiceRuntime
    mission: Mission
    out_dir: Path
    products: ProductOptions
    ledger: FusedLedger = field(default_factory=FusedLedger)
    first_seq: dict[str, int] = field(default_factory=dict)
    observers: list[Callable[[str, Message], None]] = field(default_factory=list)
    """Called with every message recorded (not with duplicates): the live dashboard."""
    liveliness_observers: list[Callable[[str, bool], None]] = field(default_factory=list)
    """Called with every liveliness change under the fleet (key, alive)."""
    live_sources: LiveSources | None = None
    """The live source estimate (published on `rs/{f}/ground/sources`); None: none."""
    key: SigningKey | None = None
    """Signs the mission it serves (the secure profile, `shared.signing`); None: insecure."""

    def __post_init__(self) -> None:
        self.mission_server: MissionServer | None = None
        self.fleet = self.mission.fleet_id
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.log = McapLog(_keep_previous(self.out_dir / RECORDING), self.mission)
        self.sensors = Recording()
        """Per sensor the spectrum sum and the latest spectrum, peaks and PSD (bounded)."""
        self.recording: Recording | None = None
        """The mission read back from disk by `finish` (None until then)."""
        self.first_seq_path = self.out_dir / FIRST_SEQ_FILE
        self.first_seq.update(_load_first_seq(self.first_seq_path, self.mission.mission_id))
        self.sources: SourceEstimates | None = None
        """The latest live source estimate published."""
        if self.live_sources is not None:
            self.observers.append(self.live_sources.observe)
        self._seed_ledger()

    def _seed_ledger(self) -> None:
        """A restarted station knows what its earlier runs recorded of this mission, so its
        gap fill fetches only what they missed (the tail a crash cut off, the outage)."""
        earlier = [
            p for p in mission_files(self.out_dir, self.mission.mission_id) if p != self.log.path
        ]
        for path in earlier:
            for uas, seq in fused_seqs(path):
                self.ledger.add(uas, seq)
        if earlier:
            self.sensors, _ = recording_from_files(earlier, self.mission, SENSOR_TYPES)
        if self.ledger.count:
            fields = {"fused": self.ledger.count, "intervals": self.ledger.intervals()}
            log.info("earlier recordings of this mission", extra={"fields": fields})

    def record(self, key: str, message: Message) -> None:
        """Keep and log one message (duplicates of fused measurements are dropped)."""
        if isinstance(message, FusedMeasurement) and message.uas_id not in self.first_seq:
            self.first_seq[message.uas_id] = message.seq
            self._save_first_seq()
        if not isinstance(message, FusedMeasurement) or self.ledger.add(
            message.uas_id, message.seq
        ):
            if isinstance(message, SENSOR_TYPES):
                self.sensors.add(message)
            self.log.message(key, message, time.time_ns())
            for observer in self.observers:
                self._notify(observer, key, message)

    def _save_first_seq(self) -> None:
        """Persist where each drone's recording starts: a restarted station (SIGKILL, systemd)
        then refills everything from there, not only from what it hears first after the
        restart (which would leave what the killed one had not yet written out missing)."""
        tmp = self.first_seq_path.with_suffix(".tmp")
        try:
            saved = FirstSeqs(self.mission.mission_id, self.first_seq)
            tmp.write_bytes(msgspec.json.encode(saved))
            tmp.replace(self.first_seq_path)
        except OSError as error:
            self.runtime.count("first_seq_save_errors")
            log.error("cannot save first seqs", extra={"fields": {"reason": str(error)}})

    def _notify(self, observer: Callable[[str, Any], None], key: str, value: Any) -> None:
        """An observer's failure is logged and counted; recording goes on."""
        try:
            observer(key, value)
        except Exception:  # an observer (the dashboard) must never stop the recorder
            self.runtime.count("observer_errors")
            log.exception("observer failed", extra={"fields": {"key": key}})

    def _streams(self) -> list[Subscription]:
        f, any_ = self.fleet, keys.ANY
        rt = self.runtime
        return [
            rt.subscribe(keys.fused(f, any_), FusedMeasurement, advanced=True, maxsize=65536),
            rt.subscribe(keys.nav_fix(f, any_), NavFix, maxsize=4096),
            rt.subscribe(keys.sensor_counts(f, any_, any_), CountBatch, maxsize=4096),
            rt.subscribe(keys.sensor_spectrum(f, any_, any_), Spectrum),
            rt.subscribe(keys.sensor_peaks(f, any_, any_), PeakReport),
            rt.subscribe(keys.sensor_psd(f, any_, any_), PsdSummary),
            rt.subscribe(keys.health(f, any_), Health),
            rt.subscribe(keys.ground_health(f), Health),
            rt.subscribe(keys.swarm_cmd(f), SwarmCommand),
            rt.subscribe(keys.swarm_state(f), SwarmState),
        ]

    def put_mission(self, mission: Mission, event: dict[str, Any]) -> None:
        """Serve a new revision of the mission (an operator's action), recording it on its key
        and the action on `/events` in `mission.mcap`."""
        if self.mission_server is None:
            raise RuntimeError("the ground station is not serving the mission yet")
        self.mission = mission
        self.mission_server.put(mission)
        self.log.event(time.time_ns(), event)
        self.record(keys.mission(self.fleet), mission)
        log.info("mission control", extra={"fields": event})

    async def _consume(self, subscription: Subscription) -> None:
        async for received in subscription:
            self.record(received.key, received.message)

    async def _events(self, watch: LivelinessWatch) -> None:
        async for change in watch:
            self.log.event(time.time_ns(), {"key": change.key, "alive": change.alive})
            log.info("liveliness", extra={"fields": {"key": change.key, "alive": change.alive}})
            for observer in self.liveliness_observers:
                self._notify(observer, change.key, change.alive)

    async def fill_gaps(self) -> int:
        """Fetch what is missing from every drone's fused history; returns how many arrived."""
        fetched = 0
        uas_ids = set(self.ledger.newest_seq) | await self._drones_with_history()
        for uas in sorted(uas_ids):
            key = keys.fused(self.fleet, uas)
            for reply in await self.runtime.get(f"{key}?last", FusedMeasurement):
                self.ledger.note_newest(uas, reply.message.seq)
            first = self.first_seq.get(uas, 0)
            for lo, hi in self.ledger.missing_ranges(uas, first):
                while lo < hi:
                    replies = await self.runtime.get(
                        f"{key}?seq_lo={lo};seq_hi={hi}", FusedMeasurement, timeout_s=5.0
                    )
                    for reply in replies:
                        if reply.message.uas_id == uas:
                            self.record(key, reply.message)
                            fetched += 1
                    if len(replies) < HISTORY_PAGE:
                        break
                    lo = max(r.message.seq for r in replies) + 1
        if fetched:
            self.runtime.count("fused_recovered", fetched)
            log.info("gaps filled", extra={"fields": {"recovered": fetched}})
        return fetched

    async def _drones_with_history(self) -> set[str]:
        """UAS whose fusion service answers `?last` (also those we never heard live)."""
        replies = await self.runtime.get(
            f"{keys.fused(self.fleet, keys.ANY)}?last", FusedMeasurement
        )
        for reply in replies:
            self.ledger.note_newest(reply.message.uas_id, reply.message.seq)
            if reply.message.uas_id not in self.first_seq:
                self.first_seq[reply.message.uas_id] = 0
                self._save_first_seq()
        return {r.message.uas_id for r in replies}

    async def _gap_loop(self) -> None:
        while True:
            await asyncio.sleep(GAP_FILL_PERIOD_S)
            await self.fill_gaps()

    async def _flush_loop(self) -> None:
        """Write the open chunk out, so a crash loses at most this period of the recording."""
        while True:
            await asyncio.sleep(FLUSH_PERIOD_S)
            self.log.flush()

    async def run(self) -> None:
        """Serve, record and fill until cancelled; then finish (final fill, products)."""
        self.mission_server = MissionServer(self.runtime, self.mission, self.key)
        self.mission_server.put()
        self.record(keys.mission(self.fleet), self.mission)
        watch = self.runtime.watch_liveliness(keys.fleet_all(self.fleet))
        self.runtime.add_health_check(self._health)
        try:
            async with asyncio.TaskGroup() as group:
                for subscription in self._streams():
                    group.create_task(self._consume(subscription))
                group.create_task(self._events(watch))
                group.create_task(self._gap_loop())
                group.create_task(self._flush_loop())
                if self.live_sources is not None:
                    group.create_task(self._sources_loop(self.live_sources))
        finally:
            await self.finish()

    async def _sources_loop(self, live: LiveSources) -> None:
        """Publish every live estimate on `rs/{f}/ground/sources` and record it."""
        key = keys.ground_sources(self.fleet)
        publisher = self.runtime.publisher(key, SourceEstimates)

        def publish(message: SourceEstimates) -> None:
            message = msgspec.structs.replace(message, seq=publisher.next_seq())
            publisher.put(message)
            self.sources = message
            self.record(key, message)

        live.publish = publish
        live.count = self.runtime.count
        live.mission_id = self.mission.mission_id
        await live.run()

    async def finish(self) -> None:
        """Final gap fill, the mission read back from its recordings, the estimated contour
        into the MCAP, close it, write the products."""
        survey = None
        recording = Recording()
        recording.add(self.mission)
        try:
            try:
                await self.fill_gaps()
            finally:  # even a failed fill leaves the recording to make the products from
                self.log.flush()
                recording = self._read_back()
            try:
                survey = map_survey(recording, self.products.map)
            except Exception:  # the products below must still be written; they retry and report
                log.exception("contour estimate failed")
            if survey is not None and survey.geojson is not None:
                self.log.geojson("/contour", time.time_ns(), survey.geojson)
        finally:
            self.log.close()
        self.recording = recording
        lost = self.ledger.lost(self.first_seq)
        write_products(recording, self.out_dir, self.products, lost=lost, survey=survey)
        log.info(
            "mission products written",
            extra={"fields": {"out": str(self.out_dir), "fused_lost": lost}},
        )

    def _read_back(self) -> Recording:
        """This mission's recordings, oldest first (earlier runs' files, then this one)."""
        paths = mission_files(self.out_dir, self.mission.mission_id)
        recording, stats = recording_from_files(paths, self.mission, live=self.log.path)
        recording.spectra, recording.spectrum_sums = (
            self.sensors.spectra,
            self.sensors.spectrum_sums,
        )
        recording.peaks, recording.psd = self.sensors.peaks, self.sensors.psd
        recording.identified = self.sensors.identified
        fields = {"files": [s.path.name for s in stats], "messages": sum(s.messages for s in stats)}
        log.info("recordings read back", extra={"fields": fields})
        return recording

    def _health(self) -> tuple[str, str]:
        held = self.ledger.count
        return "ok", f"recording: {held} fused, {self.log.messages} messages"


def mission_files(out_dir: Path, mission_id: str) -> list[Path]:
    """The recordings of one mission in `out_dir`, oldest first: the ones earlier runs of the
    station left (`mission.1.mcap`, `mission.2.mcap`, …), then `mission.mcap`."""
    found: list[tuple[int, Path]] = []
    for path in out_dir.glob("mission*.mcap"):
        middle = path.name[len("mission") : -len(".mcap")]
        if middle == "":
            order = 1 << 30
        elif middle.startswith(".") and middle[1:].isdigit():
            order = int(middle[1:])
        else:
            continue
        if mission_of(path) == mission_id:
            found.append((order, path))
    return [path for _, path in sorted(found)]


def _keep_previous(path: Path) -> Path:
    """A restarted ground station (a crash, SIGKILL, systemd) must not overwrite what it had
    recorded: an existing recording is moved aside to `mission.1.mcap`, `mission.2.mcap`, …
    One that a crash cut off (no footer) is recovered instead: its readable messages are
    copied into the fresh, indexed `mission.N.mcap` and the cut file is removed."""
    if path.exists() and path.stat().st_size > 0:
        k = 1
        while (aside := path.with_suffix(f".{k}{path.suffix}")).exists():
            k += 1
        if is_complete(path):
            path.replace(aside)
            log.warning("previous recording kept", extra={"fields": {"moved_to": str(aside)}})
        else:
            stats = recover(path, aside)
            path.unlink()
            fields = {"moved_to": str(aside), "messages": stats.messages, "cut": stats.stopped_by}
            log.warning("previous recording was cut off: recovered", extra={"fields": fields})
    return path


class FirstSeqs(msgspec.Struct, forbid_unknown_fields=True):
    """`fused_first_seq.json`: where each drone's recording of a mission starts."""

    mission_id: str
    first_seq: dict[str, int]


def _load_first_seq(path: Path, mission_id: str) -> dict[str, int]:
    """The first seqs a previous run of this station saved for this mission (else none)."""
    if not path.exists():
        return {}
    try:
        saved = msgspec.json.decode(path.read_bytes(), type=FirstSeqs)
    except (OSError, msgspec.DecodeError) as error:
        fields = {"path": str(path), "reason": str(error)}
        log.error("ignoring bad first seqs", extra={"fields": fields})
        return {}
    return saved.first_seq if saved.mission_id == mission_id else {}
