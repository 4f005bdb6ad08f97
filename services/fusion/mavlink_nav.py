"""MAVLink telemetry → `NavFix`: a pure decoder (bytes and arrival times in, fixes out).

It decodes with pymavlink's generated MAVLink 2 codec (garbage and CRC errors are counted,
never raised) and keeps the vehicle state the fix needs.

Time: a fix's epoch is GPS_RAW_INT.time_usec. ArduPilot stamps it in autopilot boot time; it is
mapped to the fleet timebase (GPS UTC) with SYSTEM_TIME's `time_unix_usec − time_boot_ms`
(running minimum: the ms quantisation of time_boot_ms only ever overestimates the offset). The
companion clock is tied to boot time with TIMESYNC: we send tc1=0, ts1=companion ns; the reply's
tc1 is the autopilot's ns at about the midpoint, so offset = tc1 − (ts1 + t_recv)/2 with error
≤ RTT/2, and the sample with the smallest RTT of a window wins (NTP's minimum filter).
`NavFix.clock_offset_ns` = fleet − companion; `clock_offset_unc_ns` its bound.

Framing and decoding are ours, the message definitions pymavlink's: the decoder splits the
bytes into MAVLink 1/2 frames by their headers and peeks each frame's message id and system id
there, so a frame of a type this decoder does not use (`messages`), or from another system, is
skipped without being decoded (counted `skipped`, `other_system`). A frame used is checked (X.25
CRC with the type's CRC_EXTRA, by `binascii.crc_hqx` over bit-reversed bytes) and its payload
unpacked with pymavlink's struct for the type into a named tuple (`Fields`); types
with array fields (BATTERY_STATUS, 1 Hz) go through pymavlink's own `decode`. Why: an autopilot
streams ~80 messages a second, and pymavlink's per-byte parse and per-message objects were the
largest cost of fusion and of the agent. A skipped frame must end where the next frame starts
(or at the end of a datagram); otherwise its length is not trusted (a false start in garbage)
and it is decoded, so its CRC decides, and after a bad frame the scan resumes at its second
byte: a false start marker can never swallow the good frames after it.
"""

from __future__ import annotations

import binascii
import math
import operator
import struct
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from shared.geo import Datum
from shared.messages import FixQuality, NavFix

FIX_TYPES: dict[int, FixQuality] = {
    0: "none",
    1: "none",
    2: "2d",
    3: "3d",
    4: "dgps",
    5: "rtk_float",
    6: "rtk_fixed",
    7: "none",  # static
    8: "none",  # PPP
}
DEFAULT_ACC_M: dict[str, float] = {
    "rtk_fixed": 0.02,
    "rtk_float": 0.3,
    "dgps": 1.0,
    "3d": 3.0,
    "2d": 10.0,
    "none": 100.0,
}
"""Accuracy assumed when GPS_RAW_INT carries no h_acc/v_acc (MAVLink 1 peers)."""

_UNIX_US_MIN = 1_000_000_000_000_000
"""time_usec above this (2001-09) is UNIX time, below it is time since boot."""
SYSTIME_UNC_NS = 1_000_000
"""Bound on the SYSTEM_TIME offset error: the 1 ms resolution of time_boot_ms."""
CLOCK_JUMP_NS = 5_000_000
TIMESYNC_WINDOW = 16
_PARSE_ERRORS = (mav2.MAVError, struct.error, ValueError, IndexError, TypeError)
_MAGIC_V1, _MAGIC_V2 = mav2.PROTOCOL_MARKER_V1, mav2.PROTOCOL_MARKER_V2
_MAGICS = (_MAGIC_V1, _MAGIC_V2)

_SIGNED = mav2.MAVLINK_IFLAG_SIGNED
_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_REV8 = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))
"""Each byte bit-reversed: MAVLink's CRC (CRC-16/MCRF4XX) is CRC-CCITT with reflected bits."""


def x25_crc(data: bytes) -> int:
    """MAVLink's X.25 checksum (CRC-16/MCRF4XX: poly 0x1021 reflected, init 0xFFFF), in C.

    A reflected CRC equals the bit reversal of the plain CRC over bit-reversed bytes, and
    `binascii.crc_hqx` is the plain CRC-CCITT: 0.5 µs where pymavlink's table loop takes 2.
    """
    c = binascii.crc_hqx(data.translate(_REV8), 0xFFFF)
    return _REV8[c & 0xFF] << 8 | _REV8[c >> 8]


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
class _Layout:
    """How to check and unpack one message type (from pymavlink's generated class)."""

    kind: str
    msgid: int
    crc_extra: bytes
    unpacker: struct.Struct
    orders: tuple[int, ...]
    """Wire position of each field, in pymavlink's field (and `*_encode` argument) order."""
    make: type[Fields]
    simple: bool
    """No array fields: unpacked here; else pymavlink's decode does it."""

    @classmethod
    def of(cls, kind: str) -> _Layout:
        msgid = getattr(mav2, f"MAVLINK_MSG_ID_{kind}")
        c = mav2.mavlink_map[msgid]
        simple = all(n == 1 for n in c.lengths) and "char" not in c.fieldtypes
        make = fields_class(kind, c.fieldnames, c.orders)
        crc_extra = bytes((c.crc_extra,))
        return cls(kind, msgid, crc_extra, c.unpacker, tuple(c.orders), make, simple)


HANDLED_MESSAGES = (
    "HEARTBEAT",
    "SYS_STATUS",
    "SYSTEM_TIME",
    "GPS_RAW_INT",
    "ATTITUDE",
    "GLOBAL_POSITION_INT",
    "LOCAL_POSITION_NED",
    "TIMESYNC",
    "BATTERY_STATUS",
    "COMMAND_ACK",
)
"""Every message type the decoder acts on (the default `messages`)."""
NAV_MESSAGES = (
    "HEARTBEAT",
    "SYS_STATUS",
    "SYSTEM_TIME",
    "GPS_RAW_INT",
    "ATTITUDE",
    "GLOBAL_POSITION_INT",
    "TIMESYNC",
    "BATTERY_STATUS",
)
"""What a `NavFix` is made of (fusion): no LOCAL_POSITION_NED, no COMMAND_ACK."""
CONTROL_MESSAGES = (
    "HEARTBEAT",
    "SYSTEM_TIME",
    "GPS_RAW_INT",
    "LOCAL_POSITION_NED",
    "TIMESYNC",
    "COMMAND_ACK",
)
"""What the agent flies by: mode/arming, time, the fix (to tie the EKF frame to the fleet's),
the EKF's local position, command answers. Its fixes then carry GPS_RAW_INT's velocity and
no yaw or battery (nobody publishes them)."""


def mode_name(autopilot: int, vehicle_type: int, base_mode: int, custom_mode: int) -> str:
    """The flight mode's name as ground stations show it (ArduPilot per vehicle, PX4 main/sub)."""
    if autopilot in (mav2.MAV_AUTOPILOT_PX4, mav2.MAV_AUTOPILOT_GENERIC):
        return mavutil.interpret_px4_mode(base_mode, custom_mode)
    mapping = mavutil.mode_mapping_byname(vehicle_type) or {}
    for name, number in mapping.items():
        if number == custom_mode:
            return name
    return f"MODE{custom_mode}"


@dataclass
class VehicleState:
    """What the autopilot last told us, beyond position fixes."""

    system_id: int | None = None
    autopilot: int = mav2.MAV_AUTOPILOT_INVALID
    vehicle_type: int = 0
    base_mode: int = 0
    custom_mode: int = 0
    mode: str = ""
    armed: bool = False
    system_status: int = 0
    heartbeat_ns: int | None = None
    yaw_rad: float = 0.0
    vel_ned_mps: tuple[float, float, float] | None = None
    local_ned_m: tuple[float, float, float] | None = None
    local_vel_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    local_ns: int | None = None
    battery_fraction: float = -1.0
    battery_v: float = 0.0
    acks: deque = field(default_factory=lambda: deque(maxlen=32))
    """(command, result) of COMMAND_ACKs, newest last."""


class TimeSync:
    """Companion ↔ autopilot-boot offset from TIMESYNC round trips (minimum-RTT filter)."""

    def __init__(self, window: int = TIMESYNC_WINDOW) -> None:
        self._outstanding: deque[int] = deque(maxlen=64)
        self._samples: deque[tuple[int, int]] = deque(maxlen=window)  # (rtt, offset)
        self.boot_minus_companion_ns: int | None = None
        self.rtt_ns: int | None = None

    def request(self, now_ns: int) -> int:
        """Remember a request sent at companion time `now_ns`; returns ts1 to send."""
        self._outstanding.append(now_ns)
        return now_ns

    def reply(self, tc1: int, ts1: int, now_ns: int) -> bool:
        """Use a reply received at `now_ns`; False when it answers no request of ours."""
        if ts1 not in self._outstanding or now_ns < ts1:
            return False
        self._outstanding.remove(ts1)
        rtt = now_ns - ts1
        self._samples.append((rtt, tc1 - (ts1 + now_ns) // 2))
        self.rtt_ns, self.boot_minus_companion_ns = min(self._samples)
        return True

    def reset(self) -> None:
        self._samples.clear()
        self._outstanding.clear()
        self.boot_minus_companion_ns = self.rtt_ns = None


class MavlinkNavDecoder:
    """Feed raw bytes with their companion arrival time; get `NavFix`es, one per GPS epoch."""

    def __init__(
        self,
        uas_id: str,
        datum: Datum,
        target_system: int | None = None,
        geoid_undulation_m: float = 0.0,
        source_system: int = 255,
        source_component: int = 191,
        messages: Iterable[str] = HANDLED_MESSAGES,
    ) -> None:
        unknown = sorted(set(messages) - set(HANDLED_MESSAGES))
        if unknown:
            raise ValueError(f"mavlink decoder: no handler for {unknown}")
        self.messages = frozenset(messages)
        self._layouts = {getattr(mav2, f"MAVLINK_MSG_ID_{m}"): _Layout.of(m) for m in self.messages}
        self._all_layouts = {
            getattr(mav2, f"MAVLINK_MSG_ID_{m}"): _Layout.of(m) for m in HANDLED_MESSAGES
        }
        self._handlers = {m: getattr(self, f"_on_{m.lower()}") for m in self.messages}
        self._packers: dict[str, _Layout] = {}
        self._rx = bytearray()
        """A stream link's bytes after the last complete frame (the start of the next one)."""
        self.uas_id = uas_id
        self.datum = datum
        self.geoid_undulation_m = geoid_undulation_m
        self.state = VehicleState(system_id=target_system)
        self.timesync = TimeSync()
        self.mav = mav2.MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.unix_minus_boot_ns: int | None = None
        self._last_boot_ms: int | None = None
        self._boot_ms_by_type: dict[str, int] = {}
        self._systime_outliers = 0
        self._arrival: deque[int] = deque(maxlen=TIMESYNC_WINDOW)
        self._last_fix_us: int | None = None
        self._seq = 0
        self.last_fix: NavFix | None = None
        self.counters: dict[str, int] = {
            k: 0
            for k in (
                "messages",
                "skipped",
                "bad_data",
                "crc_errors",
                "parse_errors",
                "truncated_bytes",
                "other_system",
                "before_heartbeat",
                "fixes",
                "fixes_out_of_order",
                "fixes_repeated",
                "fix_time_jumps",
                "clock_jumps",
                "systime_outliers",
                "systime_no_boot",
                "autopilot_reboots",
                "timesync_replies",
                "timesync_unmatched",
                "alt_msl_fallback",
                "invalid_fixes",
            )
        }

    # --- encoding for the link --------------------------------------------------------------

    def encode(self, msg: mav2.MAVLink_message) -> bytes:
        """Pack a message with our system/component ids and sequence."""
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def pack(self, kind: str, *values: float) -> bytes:
        """A MAVLink 2 frame of `kind` with our ids and sequence, byte for byte what pymavlink's
        `<kind>_encode(*values).pack()` makes (missing extension fields are 0).

        Why not pymavlink: its message object and packing are ~25 µs a message; the agent
        sends setpoints at 20 Hz. Types with array fields are refused (use `encode`).
        """
        layout = self._packers.get(kind)
        if layout is None:
            layout = _Layout.of(kind)
            if not layout.simple:
                raise ValueError(f"mavlink pack: {kind} has array fields; use encode()")
            self._packers[kind] = layout
        wire = [0] * len(layout.orders)
        for value, position in zip(values, layout.orders, strict=False):
            wire[position] = value
        payload = layout.unpacker.pack(*wire).rstrip(b"\0") or b"\0"  # MAVLink 2 trims zeros
        mav = self.mav
        header = _HEADER_V2.pack(
            _MAGIC_V2, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
            layout.msgid & 0xFFFF, layout.msgid >> 16,
        )  # fmt: skip
        mav.seq = (mav.seq + 1) % 256
        crc = x25_crc(header[1:] + payload + layout.crc_extra)
        return header + payload + _CRC.pack(crc)

    def timesync_request(self, now_ns: int) -> bytes:
        """A TIMESYNC request to send now (companion clock)."""
        return self.pack("TIMESYNC", 0, self.timesync.request(now_ns))

    # --- decoding ---------------------------------------------------------------------------

    def feed(self, data: bytes, now_ns: int, packet: bool = False) -> list[NavFix]:
        """Parse bytes received at companion time `now_ns`; returns completed fixes.

        `packet=True` for datagram links: MAVLink never splits a message across UDP
        datagrams, so a partial frame left at the end is garbage, dropped (counted), and
        cannot swallow the next datagram's good messages.
        """
        out: list[NavFix] = []
        for msg in self._parse(data, packet):
            fix = self.handle(msg, now_ns)
            if fix is not None:
                out.append(fix)
        return out

    def _parse(self, data: bytes, packet: bool) -> list[mav2.MAVLink_message]:
        """The decoded messages of the used types in `data` (after a stream's carried bytes)."""
        if self._rx:
            self._rx += data
            buf: bytes | bytearray = self._rx
        else:
            buf = data
        counters = self.counters
        wanted = self._layouts
        system_id = self.state.system_id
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
            if magic == _MAGIC_V2:
                flags = buf[i + 2]
                end = i + buf[i + 1] + 12 + (13 if flags & mav2.MAVLINK_IFLAG_SIGNED else 0)
                if end > size:
                    break
                msgid = buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16
                sysid = buf[i + 5]
            else:
                end = i + buf[i + 1] + 8
                if end > size:
                    break
                msgid, sysid = buf[i + 5], buf[i + 3]
            # before the vehicle's first HEARTBEAT everything is decoded (`handle` sorts it)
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
        layout = self._all_layouts.get(msgid)
        v2 = buf[start] == _MAGIC_V2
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
            return self.mav.decode(frame)
        except _PARSE_ERRORS as error:
            self.counters["bad_data"] += 1
            if "CRC" in str(error).upper():
                self.counters["crc_errors"] += 1
            return None

    def handle(self, msg: mav2.MAVLink_message | Fields, now_ns: int) -> NavFix | None:
        """Update the state with one decoded message; returns a fix for a new GPS epoch."""
        kind = msg.get_type()
        if kind == "BAD_DATA":  # from pymavlink's own parser, if a caller used it
            self.counters["bad_data"] += 1
            return None
        self.counters["messages"] += 1
        st = self.state
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT":
            if msg.autopilot == mav2.MAV_AUTOPILOT_INVALID or msg.type == mav2.MAV_TYPE_GCS:
                return None  # a ground station or companion, not the vehicle
            if st.system_id is None:
                st.system_id = src
        if st.system_id is None:
            self.counters["before_heartbeat"] += 1
            return None
        if src != st.system_id:
            self.counters["other_system"] += 1
            return None
        handler = self._handlers.get(kind)
        if handler is None:
            self.counters["skipped"] += 1
            return None
        return handler(msg, now_ns)

    def _on_heartbeat(self, msg, now_ns: int) -> None:
        st = self.state
        st.autopilot, st.vehicle_type = msg.autopilot, msg.type
        st.base_mode, st.custom_mode = msg.base_mode, msg.custom_mode
        st.armed = bool(msg.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED)
        st.system_status = msg.system_status
        st.mode = mode_name(msg.autopilot, msg.type, msg.base_mode, msg.custom_mode)[:32]
        st.heartbeat_ns = now_ns

    def _note_boot_ms(self, kind: str, boot_ms: int) -> None:
        """Detect an autopilot reboot: one message type's boot time going back by over 1 s.

        Per type, because autopilots (and MAVSDK's server) stamp different streams from
        different clocks; only a stream contradicting itself proves a reboot.
        """
        last = self._boot_ms_by_type.get(kind)
        if last is not None and boot_ms + 1000 < last:
            self.counters["autopilot_reboots"] += 1
            self.unix_minus_boot_ns = None
            self.timesync.reset()
            self._arrival.clear()
            self._last_fix_us = None
            self._boot_ms_by_type.clear()
        self._boot_ms_by_type[kind] = boot_ms
        self._last_boot_ms = boot_ms

    def _on_system_time(self, msg, now_ns: int) -> None:
        self._note_boot_ms("SYSTEM_TIME", msg.time_boot_ms)
        if msg.time_unix_usec == 0:
            return  # the autopilot has no GPS time yet
        unix_ns = msg.time_unix_usec * 1000
        self._arrival.append(unix_ns - now_ns)
        if msg.time_boot_ms == 0:
            self.counters["systime_no_boot"] += 1
            return  # UTC without boot time (MAVSDK's server): only the arrival estimate
        offset = unix_ns - msg.time_boot_ms * 1_000_000
        cur = self.unix_minus_boot_ns
        if cur is not None and abs(offset - cur) > CLOCK_JUMP_NS + 1_000_000:
            # one odd sample is an outlier (a late-stamped message); three in a row a jump
            self._systime_outliers += 1
            if self._systime_outliers < 3:
                self.counters["systime_outliers"] += 1
                return
            self.counters["clock_jumps"] += 1
            self._arrival.clear()
            self._arrival.append(unix_ns - now_ns)
            cur = None
        self._systime_outliers = 0
        self.unix_minus_boot_ns = offset if cur is None else min(cur, offset)

    def _on_timesync(self, msg, now_ns: int) -> None:
        if msg.tc1 == 0:
            return  # the autopilot's own request; we are not its time source
        if self.timesync.reply(msg.tc1, msg.ts1, now_ns):
            self.counters["timesync_replies"] += 1
        else:
            self.counters["timesync_unmatched"] += 1

    def _on_attitude(self, msg, now_ns: int) -> None:
        self._note_boot_ms("ATTITUDE", msg.time_boot_ms)
        self.state.yaw_rad = float(msg.yaw)

    def _on_global_position_int(self, msg, now_ns: int) -> None:
        self._note_boot_ms("GLOBAL_POSITION_INT", msg.time_boot_ms)
        self.state.vel_ned_mps = (msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)

    def _on_local_position_ned(self, msg, now_ns: int) -> None:
        self._note_boot_ms("LOCAL_POSITION_NED", msg.time_boot_ms)
        st = self.state
        st.local_ned_m = (float(msg.x), float(msg.y), float(msg.z))
        st.local_vel_ned_mps = (float(msg.vx), float(msg.vy), float(msg.vz))
        st.local_ns = now_ns

    def _on_sys_status(self, msg, now_ns: int) -> None:
        if msg.battery_remaining >= 0:
            self.state.battery_fraction = min(msg.battery_remaining, 100) / 100.0
        if msg.voltage_battery != 0xFFFF:
            self.state.battery_v = msg.voltage_battery / 1000.0

    def _on_battery_status(self, msg, now_ns: int) -> None:
        if msg.battery_remaining >= 0:
            self.state.battery_fraction = min(msg.battery_remaining, 100) / 100.0
        cells = [v for v in msg.voltages if v != 0xFFFF]
        if cells:
            self.state.battery_v = sum(cells) / 1000.0

    def _on_command_ack(self, msg, now_ns: int) -> None:
        self.state.acks.append((msg.command, msg.result))

    @property
    def boot_ms(self) -> int:
        """The autopilot's last reported time since boot (ms), 0 before any."""
        return self._last_boot_ms or 0

    def clock(self) -> tuple[int, int]:
        """(fleet − companion offset ns, its uncertainty ns; 0 = unknown).

        With TIMESYNC answers: SYSTEM_TIME's unix − boot plus TIMESYNC's boot − companion.
        From an autopilot that does not answer TIMESYNC (MAVSDK's server): SYSTEM_TIME's UTC
        minus its arrival time, maximum over the window (latency ≥ 0 only delays arrival),
        with the window's spread as uncertainty.
        """
        ts = self.timesync
        if self.unix_minus_boot_ns is not None and ts.boot_minus_companion_ns is not None:
            offset = self.unix_minus_boot_ns + ts.boot_minus_companion_ns
            return offset, (ts.rtt_ns or 0) // 2 + SYSTIME_UNC_NS
        if len(self._arrival) >= 3:
            hi, lo = max(self._arrival), min(self._arrival)
            return hi, SYSTIME_UNC_NS + (hi - lo) // 2
        return 0, 0

    def _fix_time_ns(self, time_usec: int, now_ns: int) -> int:
        """The fix epoch in the fleet timebase, by the best mapping known now."""
        if time_usec >= _UNIX_US_MIN:
            return time_usec * 1000
        if self.unix_minus_boot_ns is not None:
            return time_usec * 1000 + self.unix_minus_boot_ns
        if self.timesync.boot_minus_companion_ns is not None:
            # no GPS time: the fleet timebase falls back to the companion clock
            return time_usec * 1000 - self.timesync.boot_minus_companion_ns
        return now_ns

    def _on_gps_raw_int(self, msg, now_ns: int) -> NavFix | None:
        us = int(msg.time_usec)
        if self._last_fix_us is not None:
            if us == self._last_fix_us:
                self.counters["fixes_repeated"] += 1
                return None
            if us < self._last_fix_us:
                self.counters["fixes_out_of_order"] += 1
                return None
            if us - self._last_fix_us > 1_000_000:
                self.counters["fix_time_jumps"] += 1
        self._last_fix_us = us
        quality = FIX_TYPES.get(msg.fix_type, "none")
        if quality in ("none", "2d") or (msg.lat == 0 and msg.lon == 0):
            self.counters["invalid_fixes"] += 1
            return None
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            self.counters["invalid_fixes"] += 1
            return None
        alt_e = getattr(msg, "alt_ellipsoid", 0)
        if alt_e:
            alt = alt_e / 1000.0
        else:
            self.counters["alt_msl_fallback"] += 1
            alt = msg.alt / 1000.0 + self.geoid_undulation_m
        if not -1000.0 <= alt <= 100_000.0:
            self.counters["invalid_fixes"] += 1
            return None
        e, n, u = self.datum.to_enu_xyz(lat, lon, alt)
        h_acc = getattr(msg, "h_acc", 0) / 1000.0 or DEFAULT_ACC_M[quality]
        v_acc = getattr(msg, "v_acc", 0) / 1000.0 or 1.5 * DEFAULT_ACC_M[quality]
        st = self.state
        if st.vel_ned_mps is not None:
            vn, ve, vd = st.vel_ned_mps
        elif msg.vel != 0xFFFF and msg.cog != 0xFFFF:
            cog = math.radians(msg.cog / 100.0)
            vn, ve, vd = msg.vel / 100.0 * math.cos(cog), msg.vel / 100.0 * math.sin(cog), 0.0
        else:
            vn = ve = vd = 0.0
        offset, unc = self.clock()
        t_ns = self._fix_time_ns(us, now_ns)
        fix = NavFix(
            t_ns=t_ns,
            seq=self._seq,
            uas_id=self.uas_id,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=alt,
            east_m=e,
            north_m=n,
            up_m=u,
            fix=quality,
            h_acc_m=h_acc,
            v_acc_m=v_acc,
            vel_east_mps=ve,
            vel_north_mps=vn,
            vel_up_mps=-vd,
            yaw_rad=st.yaw_rad,
            battery_fraction=st.battery_fraction,
            battery_v=st.battery_v,
            mode=st.mode,
            armed=st.armed,
            source="mavlink",
            clock_offset_ns=offset,
            clock_offset_unc_ns=unc,
            satellites=0 if msg.satellites_visible == 255 else msg.satellites_visible,
        )
        self._seq += 1
        self.counters["fixes"] += 1
        self.last_fix = fix
        return fix
