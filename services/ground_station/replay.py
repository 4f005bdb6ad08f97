"""Reading mission recordings back: the products' data, and recovering a file cut by a crash.

A recording the station closed ends with MCAP's summary and footer; one cut off by a crash
(SIGKILL, power) ends after the last chunk that reached the disk (the station flushes a chunk
every `FLUSH_PERIOD_S`). Both are read here with MCAP's streaming reader, which needs no
summary, up to the first record that is not complete.

- `recover(cut, fresh)` copies every readable schema, channel, metadata record and message of
  a cut file into a fresh, complete, indexed MCAP file — what `mcap recover` does — so that
  indexed readers (Foxglove, `mcap info`, the seeking readers) open it.
- `recording_from_files(paths, mission)` rebuilds the `Recording` the products are computed
  from, from every file of the mission in order (duplicated fused measurements across files,
  e.g. refilled after a restart, count once).
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from zstandard import ZstdError

from services.ground_station.mcap_log import MISSION_METADATA
from services.ground_station.recording import Recording
from shared.messages import (
    FusedMeasurement,
    Mission,
    NavFix,
    PeakReport,
    PsdSummary,
    Spectrum,
    SwarmState,
)

log = logging.getLogger(__name__)

RECORD_SIZE_LIMIT = 256 * 1024 * 1024
"""Largest record read (a chunk is ~1 MiB): a corrupt length is an error, not an allocation."""
TRACK_TYPES = (FusedMeasurement, NavFix, SwarmState, Mission)
"""Read back at the end: the many small messages the track, tables, map and source use, and
the mission's revisions (the refinement's legs)."""
SENSOR_TYPES = (Spectrum, PeakReport, PsdSummary)
"""Kept live instead (a running sum and the latest of each per sensor: bounded) and read back
only from an earlier run's files at a restart (a spectrum is a 4096-channel list: reading a
whole mission's back would cost far more than the sum)."""


_CUT_ERRORS = (McapError, EOFError, ValueError, OSError, struct.error, ZstdError)
"""How MCAP's streaming reader fails on a truncated or damaged record."""


@dataclass
class ReadStats:
    """What reading one file found."""

    path: Path
    messages: int = 0
    complete: bool = False
    """True when the footer was reached (the file was closed, not cut)."""
    stopped_by: str = ""
    """Why reading stopped before a footer (the cut), empty for a complete file."""
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)


def _records(path: Path, stats: ReadStats) -> Iterator[Any]:
    """Every record of the file up to its footer or its cut (then `stats.stopped_by`)."""
    try:
        with path.open("rb") as handle:
            reader = StreamReader(handle, record_size_limit=RECORD_SIZE_LIMIT)
            for record in reader.records:
                if isinstance(record, Footer):
                    stats.complete = True
                elif isinstance(record, Metadata):
                    stats.metadata[record.name] = dict(record.metadata)
                yield record
    except _CUT_ERRORS as error:  # a cut or damaged file: read up to here
        stats.stopped_by = (
            f"{type(error).__name__}: {error}" if str(error) else type(error).__name__
        )


def mission_of(path: Path) -> str | None:
    """The mission id a recording names in its metadata (None: none, or unreadable)."""
    stats = ReadStats(path)
    for record in _records(path, stats):
        if isinstance(record, Metadata) and record.name == MISSION_METADATA:
            return dict(record.metadata).get("mission_id")
        if isinstance(record, Message):  # the metadata is written before any message
            break
    return None


def is_complete(path: Path) -> bool:
    """True when the file ends with MCAP's footer and magic (it was closed, not cut)."""
    try:
        with path.open("rb") as handle:
            handle.seek(0, 2)
            if handle.tell() < 16:
                return False
            handle.seek(-8, 2)
            return handle.read(8) == b"\x89MCAP0\r\n"
    except OSError:
        return False


def recover(cut: Path, fresh: Path) -> ReadStats:
    """Copy every readable record of `cut` into a new complete MCAP file `fresh`."""
    stats = ReadStats(cut)
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    with fresh.open("wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile="", library="radswarm (recovered)")
        for record in _records(cut, stats):
            if isinstance(record, Schema):
                schemas[record.id] = writer.register_schema(
                    record.name, record.encoding, record.data
                )
            elif isinstance(record, Channel):
                channels[record.id] = writer.register_channel(
                    record.topic,
                    record.message_encoding,
                    schemas.get(record.schema_id, 0),
                    dict(record.metadata),
                )
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channels:
                writer.add_message(
                    channels[record.channel_id],
                    log_time=record.log_time,
                    data=record.data,
                    publish_time=record.publish_time,
                    sequence=record.sequence,
                )
                stats.messages += 1
        writer.finish()
    return stats


class _FusedSeq(msgspec.Struct):
    uas_id: str
    seq: int


def fused_seqs(path: Path) -> Iterator[tuple[str, int]]:
    """(uas_id, seq) of every fused measurement in a recording (its other fields skipped)."""
    decoder = msgspec.json.Decoder(_FusedSeq)
    stats = ReadStats(path)
    schema_names: dict[int, str] = {}
    fused: set[int] = set()
    for record in _records(path, stats):
        if isinstance(record, Schema):
            schema_names[record.id] = record.name
        elif isinstance(record, Channel):
            if schema_names.get(record.schema_id) == FusedMeasurement.__name__:
                fused.add(record.id)
        elif isinstance(record, Message) and record.channel_id in fused:
            try:
                m = decoder.decode(record.data)
            except msgspec.DecodeError:
                continue
            yield m.uas_id, m.seq


def recording_from_files(
    paths: list[Path],
    mission: Mission,
    types: tuple[type[Any], ...] = TRACK_TYPES,
    live: Path | None = None,
) -> tuple[Recording, list[ReadStats]]:
    """A `Recording` of the messages of `types` in the mission's files, in the order given
    (`live`: the file still being written, read up to its last flushed chunk quietly)."""
    recording = Recording()
    recording.add(mission)
    decoders = {t.__name__: msgspec.json.Decoder(t) for t in types}
    all_stats: list[ReadStats] = []
    undecodable = 0
    for path in paths:
        stats = ReadStats(path)
        kinds: dict[int, str] = {}
        schema_names: dict[int, str] = {}
        for record in _records(path, stats):
            if isinstance(record, Schema):
                schema_names[record.id] = record.name
            elif isinstance(record, Channel):
                kinds[record.id] = schema_names.get(record.schema_id, "")
            elif isinstance(record, Message):
                stats.messages += 1
                decoder = decoders.get(kinds.get(record.channel_id, ""))
                if decoder is None:
                    continue
                try:
                    recording.add(decoder.decode(record.data))
                except (msgspec.DecodeError, ValueError):
                    undecodable += 1
        all_stats.append(stats)
        if stats.stopped_by and path != live:
            fields = {"path": str(path), "messages": stats.messages, "why": stats.stopped_by}
            log.warning("recording read up to its cut", extra={"fields": fields})
    if undecodable:
        log.error("undecodable recorded messages skipped", extra={"fields": {"n": undecodable}})
    return recording, all_stats
