"""The mission recording: an MCAP file that Foxglove and Lichtblick open.

Every mesh stream is a channel named by its key, JSON-encoded with the message type's JSON
Schema (from `shared.messages`). Fixes are also written as `foxglove.LocationFix` on
`/{uas}/location` (the map panel shows the tracks), and contours as `foxglove.GeoJSON` on
`/contour`. The schemas are Foxglove's published JSON Schemas, written out here (a few lines)
rather than pulling in the Foxglove SDK's native extension.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import IO, Any

import msgspec
from mcap.writer import CompressionType, IndexType, Writer

from shared.messages import Message, Mission, NavFix, json_schemas

LOCATION_FIX_SCHEMA: dict[str, Any] = {
    "title": "foxglove.LocationFix",
    "description": "A navigation satellite fix for any Global Navigation Satellite System",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
            },
        },
        "frame_id": {"type": "string"},
        "latitude": {"type": "number"},
        "longitude": {"type": "number"},
        "altitude": {"type": "number"},
        "position_covariance": {
            "type": "array",
            "items": {"type": "number"},
            "minItems": 9,
            "maxItems": 9,
        },
        "position_covariance_type": {"type": "integer", "enum": [0, 1, 2, 3]},
    },
}
GEOJSON_SCHEMA: dict[str, Any] = {
    "title": "foxglove.GeoJSON",
    "description": "GeoJSON data for annotating maps",
    "type": "object",
    "properties": {"geojson": {"type": "string"}},
}
COVARIANCE_DIAGONAL_KNOWN = 2
INDEXES = IndexType.CHUNK | IndexType.ATTACHMENT | IndexType.METADATA
"""The summary's indexes: the chunk index (by time) but no per-channel message indexes. The
writer keeps every chunk's index in memory until it closes the file, and a message index
entry per channel per chunk (4.5 kB a chunk with 60 channels, a chunk every 2 s: 8 MB per
hour for 10 drones) is most of it; readers find messages by decompressing the (small) chunks."""
MISSION_METADATA = "radswarm.mission"
"""The metadata record naming the file's mission (`mission_id`, `fleet_id`)."""
_JSON = msgspec.json.Encoder()


def _ns_stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def location_fix(fix: NavFix) -> dict[str, Any]:
    """A `NavFix` as `foxglove.LocationFix` (covariance from the reported accuracies)."""
    h2, v2 = fix.h_acc_m**2, fix.v_acc_m**2
    return {
        "timestamp": _ns_stamp(fix.t_ns),
        "frame_id": fix.uas_id,
        "latitude": fix.lat_deg,
        "longitude": fix.lon_deg,
        "altitude": fix.alt_m,
        "position_covariance": [h2, 0, 0, 0, h2, 0, 0, 0, v2],
        "position_covariance_type": COVARIANCE_DIAGONAL_KNOWN,
    }


class McapLog:
    """Writes messages to one MCAP file; channels and schemas are registered on first use."""

    def __init__(self, path: Path, mission: Mission | None = None) -> None:
        self.path = path
        self._stream: IO[bytes] = path.open("wb")
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD, index_types=INDEXES)
        self._writer.start(profile="", library="radswarm")
        if mission is not None:  # which mission the file is of, read back after a restart
            meta = {"mission_id": mission.mission_id, "fleet_id": mission.fleet_id}
            self._writer.add_metadata(MISSION_METADATA, meta)
        self._writer.flush()
        self._definitions = json_schemas()["$defs"]
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self.messages = 0

    def _schema(self, name: str, schema: dict[str, Any]) -> int:
        if name not in self._schemas:
            body = dict(schema)
            if "$defs" not in body and name in self._definitions:
                body = {**self._definitions[name], "$defs": self._definitions}
            self._schemas[name] = self._writer.register_schema(
                name, "jsonschema", json.dumps(body).encode()
            )
        return self._schemas[name]

    def _channel(self, topic: str, schema_name: str, schema: dict[str, Any]) -> int:
        if topic not in self._channels:
            schema_id = self._schema(schema_name, schema)
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)
        return self._channels[topic]

    def _write(self, channel: int, t_ns: int, log_ns: int, data: object) -> None:
        """Append one JSON message (msgspec encodes Structs and builtins alike, fast)."""
        sequence = self._sequence.get(channel, 0)
        self._sequence[channel] = sequence + 1
        self._writer.add_message(
            channel, log_time=log_ns, data=_JSON.encode(data), publish_time=t_ns,
            sequence=sequence,
        )  # fmt: skip
        self.messages += 1

    def message(self, key: str, message: Message, log_ns: int) -> None:
        """Record a mesh message on the channel of its key (log time = when it was received)."""
        name = type(message).__name__
        channel = self._channel(key, name, {})
        self._write(channel, message.t_ns, log_ns, message)
        if isinstance(message, NavFix):
            fix_channel = self._channel(
                f"/{message.uas_id}/location", "foxglove.LocationFix", LOCATION_FIX_SCHEMA
            )
            self._write(fix_channel, message.t_ns, log_ns, location_fix(message))

    def geojson(self, topic: str, t_ns: int, geojson: dict[str, Any]) -> None:
        """Record a GeoJSON document (e.g. the estimated contour) as `foxglove.GeoJSON`."""
        channel = self._channel(topic, "foxglove.GeoJSON", GEOJSON_SCHEMA)
        self._write(channel, t_ns, t_ns, {"geojson": json.dumps(geojson)})

    def event(self, t_ns: int, what: dict[str, Any]) -> None:
        """Record a mesh event (liveliness changes: plugs, services, links) on `/events`."""
        schema = {"title": "radswarm.Event", "type": "object"}
        channel = self._channel("/events", "radswarm.Event", schema)
        self._write(channel, t_ns, t_ns, what)

    def flush(self) -> None:
        """Write the open chunk and everything buffered to the file (readable after a crash)."""
        self._writer.flush()

    def close(self) -> None:
        self._writer.finish()
        self._stream.close()
