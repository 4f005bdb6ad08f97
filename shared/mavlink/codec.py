"""MAVLink 1/2 framing, CRC and message layouts: the one codec of fusion, the agent and the
autopilot emulator.

The message definitions are pymavlink's generated ArduPilot dialect (field names, wire order,
struct formats, CRC_EXTRA); the framing is ours. Why: an autopilot streams ~80 messages a
second, and pymavlink's per-byte parse and per-message objects were the largest cost of fusion
and of the agent.

Reading (`FrameParser`): the bytes are split into frames by their headers, and each frame's
message id and system id are read there, so a frame of a type the reader does not use, or from
another system, is skipped without being decoded (counted `skipped`, `other_system`). A frame
used is checked (X.25 CRC with the type's CRC_EXTRA, by `binascii.crc_hqx` over bit-reversed
bytes) and unpacked with pymavlink's struct for the type into a named tuple (`Fields`); types
with array or char fields go through pymavlink's own `decode`. A skipped frame must end where
the next frame starts (or at the end of a datagram); otherwise its length is not trusted (a
false start in garbage) and it is decoded, so its CRC decides; after a bad frame the scan
resumes at its second byte: a false start marker can never swallow the good frames after it.

Writing (`FrameEncoder`): `pack(kind, *values)` builds a MAVLink 2 frame byte for byte as
pymavlink's `<kind>_encode(*values).pack()` does, without its objects (~25 µs a message saved:
the agent's 20 Hz setpoints, TIMESYNC requests); `encode(msg)` packs a pymavlink message object
with the same ids and sequence, for types with array fields and rare commands.
"""

from __future__ import annotations

import binascii
import operator
import struct
from collections.abc import Iterable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav2

MAGIC_V1, MAGIC_V2 = mav2.PROTOCOL_MARKER_V1, mav2.PROTOCOL_MARKER_V2
_MAGICS = (MAGIC_V1, MAGIC_V2)
_SIGNED = mav2.MAVLINK_IFLAG_SIGNED
_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_PARSE_ERRORS = (mav2.MAVError, struct.error, ValueError, IndexError, TypeError)
_REV8 = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))
"""Each byte bit-reversed: MAVLink's CRC (CRC-16/MCRF4XX) is CRC-CCITT with reflected bits."""

PARSER_COUNTERS = ("skipped", "bad_data", "crc_errors", "truncated_bytes", "other_system")
"""What a `FrameParser` counts (in the counters dict it is given)."""


def x25_crc(data: bytes) -> int:
    """MAVLink's X.25 checksum (CRC-16/MCRF4XX: poly 0x1021 reflected, init 0xFFFF), in C.

    A reflected CRC equals the bit reversal of the plain CRC over bit-reversed bytes, and
    `binascii.crc_hqx` is the plain CRC-CCITT: 0.5 µs where pymavlink's table loop takes 2.
    """
    c = binascii.crc_hqx(data.translate(_REV8), 0xFFFF)
    return _REV8[c & 0xFF] << 8 | _REV8[c >> 8]


def message_id(kind: str) -> int:
    """The MAVLink message id of a type name (`GPS_RAW_INT` → 24); KeyError names an unknown one."""
    try:
        return getattr(mav2, f"MAVLINK_MSG_ID_{kind}")
    except AttributeError:
        raise KeyError(f"mavlink: no message type {kind!r} in the ardupilotmega dialect") from None


class Fields(tuple):
    """A decoded message: a named tuple of its fields in wire order plus the sender's system
    id, with the two pymavlink accessors the handlers use. One subclass per type (`fields_class`)
    so making one is a single C call (a dict of attributes per message was the costliest step)."""

    __slots__ = ()
    kind = ""

    def get_type(self) -> str:
        return self.kind

    def get_srcSystem(self) -> int:
        return self[-1]


def fields_class(kind: str, names: Iterable[str], orders: Iterable[int]) -> type[Fields]:
    """The `Fields` subclass of a message type; `orders[i]` is the wire position of `names[i]`."""
    names, orders = list(names), list(orders)
    wire = [""] * len(names)
    for name, position in zip(names, orders, strict=True):
        wire[position] = name
    attrs: dict[str, object] = {"__slots__": (), "kind": kind}
    for position, name in enumerate(wire):
        attrs[name] = property(operator.itemgetter(position), doc=f"{kind}.{name}")
    return type(f"{kind.title().replace('_', '')}Fields", (Fields,), attrs)


@dataclass(frozen=True)
class Layout:
    """How to check, unpack and pack one message type (from pymavlink's generated class)."""

    kind: str
    msgid: int
    crc_extra: bytes
    unpacker: struct.Struct
    orders: tuple[int, ...]
    """Wire position of each field, in pymavlink's field (and `*_encode` argument) order."""
    make: type[Fields]
    simple: bool
    """No array or char fields: unpacked here; else pymavlink's decode does it."""

    @classmethod
    def of(cls, kind: str) -> Layout:
        msgid = message_id(kind)
        c = mav2.mavlink_map[msgid]
        simple = all(n == 1 for n in c.lengths) and "char" not in c.fieldtypes
        make = fields_class(kind, c.fieldnames, c.orders)
        crc_extra = bytes((c.crc_extra,))
        return cls(kind, msgid, crc_extra, c.unpacker, tuple(c.orders), make, simple)


class FrameParser:
    """Bytes → decoded messages (`Fields`, or pymavlink objects for non-simple types).

    `decoded`: the types unpacked here (any other valid frame goes through pymavlink's decode).
    `wanted`: the types kept once the sender is known (`parse(..., system_id=N)`); before that,
    and with `system_id=None`, every valid frame is decoded.
    """

    def __init__(
        self,
        decoded: Iterable[str],
        wanted: Iterable[str] | None = None,
        counters: dict[str, int] | None = None,
    ) -> None:
        decoded = tuple(decoded)
        self._layouts = {message_id(kind): Layout.of(kind) for kind in decoded}
        self._wanted = frozenset(message_id(k) for k in (decoded if wanted is None else wanted))
        self.counters = counters if counters is not None else {}
        for key in PARSER_COUNTERS:
            self.counters.setdefault(key, 0)
        self._mav = mav2.MAVLink(None)
        """pymavlink's codec, for the frames of types with array or char fields."""
        self._rx = bytearray()
        """A stream link's bytes after the last complete frame (the start of the next one)."""

    def parse(
        self, data: bytes, packet: bool = False, system_id: int | None = None
    ) -> list[mav2.MAVLink_message | Fields]:
        """The valid frames' messages in `data` (after a stream's carried bytes).

        `packet=True` for datagram links: MAVLink never splits a message across UDP
        datagrams, so a partial frame left at the end is garbage, dropped (counted), and
        cannot swallow the next datagram's good messages.
        """
        if self._rx:
            self._rx += data
            buf: bytes | bytearray = self._rx
        else:
            buf = data
        counters = self.counters
        wanted = self._wanted
        out: list[mav2.MAVLink_message | Fields] = []
        i, size = 0, len(buf)
        while i < size:
            magic = buf[i]
            if magic not in _MAGICS:  # garbage: skip to the next start marker
                j = min((k for k in (buf.find(b"\xfd", i), buf.find(b"\xfe", i)) if k >= 0),
                        default=size)  # fmt: skip
                counters["bad_data"] += 1
                i = j
                continue
            if size - i < 3:
                break
            if magic == MAGIC_V2:
                flags = buf[i + 2]
                end = i + buf[i + 1] + 12 + (13 if flags & _SIGNED else 0)
                if end > size:
                    break
                msgid = buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16
                sysid = buf[i + 5]
            else:
                end = i + buf[i + 1] + 8
                if end > size:
                    break
                msgid, sysid = buf[i + 5], buf[i + 3]
            # before the sender is known everything is decoded (the caller sorts it)
            skip = system_id is not None and (sysid != system_id or msgid not in wanted)
            if skip and (end == size or buf[end] in _MAGICS):
                reason = "other_system" if sysid != system_id else "skipped"
                counters[reason] += 1
                i = end
                continue
            msg = self._decode(buf, i, end, msgid, sysid)
            if msg is None:
                i += 1  # a bad frame: rescan from its second byte
                continue
            out.append(msg)
            i = end
        if i >= size:
            self._rx = bytearray()
        elif packet:
            counters["truncated_bytes"] += size - i
            self._rx = bytearray()
        else:
            self._rx = bytearray(buf[i:])
        return out

    def _decode(
        self, buf: bytes | bytearray, start: int, end: int, msgid: int, sysid: int
    ) -> mav2.MAVLink_message | Fields | None:
        """One frame's message (CRC checked); None for a bad frame (counted)."""
        layout = self._layouts.get(msgid)
        v2 = buf[start] == MAGIC_V2
        if v2 and buf[start + 2] & ~_SIGNED:
            self.counters["bad_data"] += 1  # incompatibility flags we do not know
            return None
        if layout is None or not layout.simple:
            return self._pymavlink_decode(buf, start, end)
        crc_at = start + (10 if v2 else 6) + buf[start + 1]
        if buf[crc_at] | buf[crc_at + 1] << 8 != x25_crc(
            buf[start + 1 : crc_at] + layout.crc_extra
        ):
            self.counters["bad_data"] += 1
            self.counters["crc_errors"] += 1
            return None
        payload = buf[crc_at - buf[start + 1] : crc_at]
        size = layout.unpacker.size
        if len(payload) < size:  # MAVLink 2 trims trailing zeros; MAVLink 1 has no extensions
            payload = bytes(payload) + bytes(size - len(payload))
        return layout.make((*layout.unpacker.unpack(payload[:size]), sysid))

    def _pymavlink_decode(
        self, buf: bytes | bytearray, start: int, end: int
    ) -> mav2.MAVLink_message | None:
        """pymavlink's decode of one frame (CRC, payload); None for a bad one (counted)."""
        frame = bytearray(buf[start:end])
        try:
            return self._mav.decode(frame)
        except _PARSE_ERRORS as error:
            self.counters["bad_data"] += 1
            if "CRC" in str(error).upper():
                self.counters["crc_errors"] += 1
            return None


class FrameEncoder:
    """MAVLink 2 frames with one sender's system/component ids and sequence number."""

    def __init__(self, source_system: int, source_component: int) -> None:
        self.mav = mav2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        """pymavlink's codec with our ids: its `*_encode` methods build messages for `encode`."""
        self._packers: dict[str, Layout] = {}

    def encode(self, msg: mav2.MAVLink_message) -> bytes:
        """Pack a pymavlink message with our ids and sequence."""
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def pack(self, kind: str, *values: float) -> bytes:
        """A MAVLink 2 frame of `kind`, byte for byte what pymavlink's
        `<kind>_encode(*values).pack()` makes (missing extension fields are 0). Types with
        array fields are refused (use `encode`)."""
        layout = self._packers.get(kind)
        if layout is None:
            layout = Layout.of(kind)
            if not layout.simple:
                raise ValueError(f"mavlink pack: {kind} has array fields; use encode()")
            self._packers[kind] = layout
        wire = [0] * len(layout.orders)
        for value, position in zip(values, layout.orders, strict=False):
            wire[position] = value
        payload = layout.unpacker.pack(*wire).rstrip(b"\0") or b"\0"  # MAVLink 2 trims zeros
        mav = self.mav
        header = _HEADER_V2.pack(
            MAGIC_V2, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
            layout.msgid & 0xFFFF, layout.msgid >> 16,
        )  # fmt: skip
        mav.seq = (mav.seq + 1) % 256
        crc = x25_crc(header[1:] + payload + layout.crc_extra)
        return header + payload + _CRC.pack(crc)
