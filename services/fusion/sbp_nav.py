"""Swift Binary Protocol (Piksi Multi / Duro) → `NavFix`: a pure decoder.

Framing is ours (incremental, resynchronising on the 0x55 preamble after garbage or a CRC
error); payloads are decoded by Swift's own `sbp` package (`sbp.table.dispatch`), so field
layouts come from the protocol's generator, not from us. Messages used:
MSG_GPS_TIME 0x0102 (week, tow, ns residual), MSG_POS_LLH 0x020A (flags bits 0–2: 1 SPP,
2 DGNSS, 3 float RTK, 4 fixed RTK, 5 dead reckoning, 6 SBAS), MSG_VEL_NED 0x020E and
MSG_BASELINE_NED 0x020C (kept as `baseline_ned_m`, the RTK vector to the base, for health).

Time: the fix epoch is GPS time (week + tow + ns residual) converted to UTC (GPS − 18 s leap
seconds, valid since 2017-01-01). SBP has no round-trip time sync, so the companion-clock
offset is estimated from arrival times: epoch − arrival ≤ offset (transport latency ≥ 0), and
the maximum over a sliding window is the estimate, biased early by the minimum transport
latency (≈ 4 ms for a POS_LLH at 115200 baud). For better, wire the receiver's PPS or use
MSG_EXT_EVENT (GPS time of an input edge).
"""

from __future__ import annotations

from collections import deque

from sbp.msg import SBP, crc16
from sbp.table import dispatch

from shared.geo import Datum
from shared.messages import FixQuality, NavFix

MSG_GPS_TIME = 0x0102
MSG_POS_LLH = 0x020A
MSG_BASELINE_NED = 0x020C
MSG_VEL_NED = 0x020E
PREAMBLE = 0x55
GPS_EPOCH_UNIX_S = 315_964_800
"""1980-01-06T00:00:00Z."""
GPS_UTC_LEAP_S = 18
WEEK_MS = 604_800_000
FIX_MODES: dict[int, FixQuality] = {1: "3d", 2: "dgps", 3: "rtk_float", 4: "rtk_fixed", 6: "dgps"}
OFFSET_WINDOW = 40
OFFSET_JUMP_NS = 50_000_000
MIN_UNC_NS = 1_000_000
MAX_FRAME = 6 + 255 + 2


def gps_to_utc_ns(week: int, tow_ms: int, ns_residual: int = 0) -> int:
    """GPS week/time-of-week → UTC ns since the UNIX epoch."""
    gps_s = GPS_EPOCH_UNIX_S + week * 604_800 - GPS_UTC_LEAP_S
    return gps_s * 1_000_000_000 + tow_ms * 1_000_000 + ns_residual


class SbpFramer:
    """Bytes → SBP frames with a valid CRC; counts garbage and CRC errors."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.counters = {"frames": 0, "garbage_bytes": 0, "crc_errors": 0}

    def feed(self, data: bytes) -> list[SBP]:
        buf = self._buf
        buf.extend(data)
        out: list[SBP] = []
        while True:
            start = buf.find(PREAMBLE)
            if start < 0:
                self.counters["garbage_bytes"] += len(buf)
                buf.clear()
                break
            if start:
                self.counters["garbage_bytes"] += start
                del buf[:start]
            if len(buf) < 6:
                break
            length = buf[5]
            end = 6 + length + 2
            if len(buf) < end:
                break
            crc = buf[end - 2] | (buf[end - 1] << 8)
            if crc16(bytes(buf[1 : end - 2])) != crc:
                self.counters["crc_errors"] += 1
                del buf[:1]  # resync on the next preamble
                continue
            msg_type = buf[1] | (buf[2] << 8)
            sender = buf[3] | (buf[4] << 8)
            out.append(SBP(msg_type, sender, length, bytes(buf[6 : end - 2]), crc))
            self.counters["frames"] += 1
            del buf[:end]
        return out


class SbpNavDecoder:
    """Feed bytes with their companion arrival time; get a `NavFix` per MSG_POS_LLH."""

    def __init__(self, uas_id: str, datum: Datum) -> None:
        self.uas_id = uas_id
        self.datum = datum
        self.framer = SbpFramer()
        self.gps_week: int | None = None
        self._gps_time: tuple[int, int, int] | None = None  # (wn, tow, ns_residual)
        self._vel: dict[int, tuple[float, float, float]] = {}
        self.baseline_ned_m: tuple[float, float, float] | None = None
        self._offsets: deque[int] = deque(maxlen=OFFSET_WINDOW)
        self._last_t_ns: int | None = None
        self._seq = 0
        self.counters: dict[str, int] = {
            k: 0
            for k in (
                "messages",
                "decode_errors",
                "fixes",
                "invalid_fixes",
                "no_gps_week",
                "fixes_out_of_order",
                "fixes_repeated",
                "fix_time_jumps",
                "clock_jumps",
            )
        }

    @property
    def all_counters(self) -> dict[str, int]:
        return {**self.framer.counters, **self.counters}

    def clock(self) -> tuple[int, int]:
        """(fleet − companion offset ns, uncertainty ns), (0, 0) before the first fix."""
        if not self._offsets:
            return 0, 0
        hi, lo = max(self._offsets), min(self._offsets)
        return hi, max(MIN_UNC_NS, (hi - lo) // 2)

    def feed(self, data: bytes, now_ns: int) -> list[NavFix]:
        out: list[NavFix] = []
        for frame in self.framer.feed(data):
            try:
                msg = dispatch(frame)
            except Exception as exc:  # the sbp package raises construct/struct/Value errors
                self.counters["decode_errors"] += 1
                self.last_decode_error = f"type 0x{frame.msg_type:04X}: {exc}"
                continue
            self.counters["messages"] += 1
            fix = self._handle(frame.msg_type, msg, now_ns)
            if fix is not None:
                out.append(fix)
        return out

    def _handle(self, msg_type: int, msg, now_ns: int) -> NavFix | None:
        if msg_type == MSG_GPS_TIME:
            if msg.flags & 0x7:
                self.gps_week = msg.wn
                self._gps_time = (msg.wn, msg.tow, msg.ns_residual)
        elif msg_type == MSG_VEL_NED:
            if msg.flags & 0x7:
                self._vel[msg.tow] = (msg.n / 1000.0, msg.e / 1000.0, msg.d / 1000.0)
                while len(self._vel) > 8:
                    del self._vel[next(iter(self._vel))]
        elif msg_type == MSG_BASELINE_NED:
            if msg.flags & 0x7:
                self.baseline_ned_m = (msg.n / 1000.0, msg.e / 1000.0, msg.d / 1000.0)
        elif msg_type == MSG_POS_LLH:
            return self._pos_llh(msg, now_ns)
        return None

    def _epoch_ns(self, tow: int) -> int | None:
        if self._gps_time is None:
            return None
        wn, gtow, residual = self._gps_time
        if tow < gtow - WEEK_MS // 2:  # the week rolled over since the last GPS_TIME
            wn += 1
        elif tow > gtow + WEEK_MS // 2:
            wn -= 1
        return gps_to_utc_ns(wn, tow, residual if tow == gtow else 0)

    def _pos_llh(self, msg, now_ns: int) -> NavFix | None:
        quality = FIX_MODES.get(msg.flags & 0x7)
        if quality is None or not (-90 <= msg.lat <= 90 and -180 <= msg.lon <= 180):
            self.counters["invalid_fixes"] += 1
            return None
        if not -1000.0 <= msg.height <= 100_000.0:
            self.counters["invalid_fixes"] += 1
            return None
        t_ns = self._epoch_ns(msg.tow)
        if t_ns is None:
            self.counters["no_gps_week"] += 1
            return None
        if self._last_t_ns is not None:
            if t_ns == self._last_t_ns:
                self.counters["fixes_repeated"] += 1
                return None
            if t_ns < self._last_t_ns:
                self.counters["fixes_out_of_order"] += 1
                return None
            if t_ns - self._last_t_ns > 1_000_000_000:
                self.counters["fix_time_jumps"] += 1
        self._last_t_ns = t_ns
        sample = t_ns - now_ns
        if self._offsets and abs(sample - max(self._offsets)) > OFFSET_JUMP_NS:
            self.counters["clock_jumps"] += 1
            self._offsets.clear()
        self._offsets.append(sample)
        offset, unc = self.clock()
        e, n, u = (float(c) for c in self.datum.to_enu(msg.lat, msg.lon, msg.height))
        # a receiver sends VEL_NED after POS_LLH of the same epoch: else use the previous one
        latest = next(reversed(self._vel.values())) if self._vel else (0.0, 0.0, 0.0)
        vn, ve, vd = self._vel.get(msg.tow, latest)
        fix = NavFix(
            t_ns=t_ns,
            seq=self._seq,
            uas_id=self.uas_id,
            lat_deg=float(msg.lat),
            lon_deg=float(msg.lon),
            alt_m=float(msg.height),
            east_m=e,
            north_m=n,
            up_m=u,
            fix=quality,
            h_acc_m=msg.h_accuracy / 1000.0,
            v_acc_m=msg.v_accuracy / 1000.0,
            vel_east_mps=ve,
            vel_north_mps=vn,
            vel_up_mps=-vd,
            source="sbp",
            clock_offset_ns=offset,
            clock_offset_unc_ns=unc,
            satellites=msg.n_sats,
        )
        self._seq += 1
        self.counters["fixes"] += 1
        return fix
