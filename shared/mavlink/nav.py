"""MAVLink telemetry → `NavFix` and vehicle state: a pure decoder (bytes and arrival times in,
fixes out), for fusion and the agent.

It frames and unpacks with `shared.mavlink.codec` (garbage and CRC errors are counted, never
raised), maps autopilot time to fleet time with `shared.mavlink.timesync`, and keeps the vehicle
state a fix and the agent need (`VehicleState`). A fix's epoch is GPS_RAW_INT.time_usec;
`NavFix.clock_offset_ns` = fleet − companion, `clock_offset_unc_ns` its bound.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from shared.geo import Datum
from shared.mavlink.codec import PARSER_COUNTERS, Fields, FrameEncoder, FrameParser
from shared.mavlink.timesync import TIME_COUNTERS, AutopilotClock, TimeSync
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


NAV_COUNTERS = (
    "messages",
    "before_heartbeat",
    "fixes",
    "fixes_out_of_order",
    "fixes_repeated",
    "fix_time_jumps",
    *TIME_COUNTERS,
    "alt_msl_fallback",
    "invalid_fixes",
)
"""What the decoder counts beyond the codec's `PARSER_COUNTERS` (one flat dict, for Health)."""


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
        self.counters: dict[str, int] = {k: 0 for k in (*NAV_COUNTERS, *PARSER_COUNTERS)}
        self.parser = FrameParser(HANDLED_MESSAGES, self.messages, self.counters)
        self.encoder = FrameEncoder(source_system, source_component)
        self.clock_map = AutopilotClock(self.counters)
        self._handlers = {m: getattr(self, f"_on_{m.lower()}") for m in self.messages}
        self.uas_id = uas_id
        self.datum = datum
        self.geoid_undulation_m = geoid_undulation_m
        self.state = VehicleState(system_id=target_system)
        self._last_fix_us: int | None = None
        self._seq = 0
        self.last_fix: NavFix | None = None

    @property
    def timesync(self) -> TimeSync:
        return self.clock_map.timesync

    @property
    def mav(self) -> mav2.MAVLink:
        """pymavlink's codec with our ids, for its `*_encode` message constructors."""
        return self.encoder.mav

    # --- encoding for the link --------------------------------------------------------------

    def encode(self, msg: mav2.MAVLink_message) -> bytes:
        """Pack a message with our system/component ids and sequence."""
        return self.encoder.encode(msg)

    def pack(self, kind: str, *values: float) -> bytes:
        """A MAVLink 2 frame of `kind` with our ids and sequence (`FrameEncoder.pack`)."""
        return self.encoder.pack(kind, *values)

    def timesync_request(self, now_ns: int) -> bytes:
        """A TIMESYNC request to send now (companion clock)."""
        return self.encoder.pack("TIMESYNC", 0, self.timesync.request(now_ns))

    # --- decoding ---------------------------------------------------------------------------

    def feed(self, data: bytes, now_ns: int, packet: bool = False) -> list[NavFix]:
        """Parse bytes received at companion time `now_ns`; returns completed fixes.

        `packet=True` for datagram links (a partial frame at the end is garbage, counted).
        """
        out: list[NavFix] = []
        for msg in self._parse(data, packet):
            fix = self.handle(msg, now_ns)
            if fix is not None:
                out.append(fix)
        return out

    def _parse(self, data: bytes, packet: bool) -> list[mav2.MAVLink_message | Fields]:
        """The decoded messages in `data`: every valid frame until the vehicle is known (its
        first HEARTBEAT), then only its frames of the types in `messages`."""
        return self.parser.parse(data, packet, self.state.system_id)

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
        """Tell the clock map a message's boot time; after a reboot any new fix time is new."""
        if self.clock_map.note_boot_ms(kind, boot_ms):
            self._last_fix_us = None

    def _on_system_time(self, msg, now_ns: int) -> None:
        self._note_boot_ms("SYSTEM_TIME", msg.time_boot_ms)
        self.clock_map.system_time(msg.time_unix_usec, msg.time_boot_ms, now_ns)

    def _on_timesync(self, msg, now_ns: int) -> None:
        self.clock_map.timesync_message(msg.tc1, msg.ts1, now_ns)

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
        return self.clock_map.last_boot_ms or 0

    def clock(self) -> tuple[int, int]:
        """(fleet − companion offset ns, its uncertainty ns; 0 = unknown): `AutopilotClock`."""
        return self.clock_map.offset()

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
        t_ns = self.clock_map.fleet_ns(us, now_ns)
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
