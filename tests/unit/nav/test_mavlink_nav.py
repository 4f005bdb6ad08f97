"""The MAVLink decoder against independently built pymavlink messages: time, faults, state."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from services.fusion.mavlink_nav import MavlinkNavDecoder, TimeSync

from .helpers import DATUM, UAS

UNIX0_US = 1_780_000_000_000_000  # GPS-derived UTC of the autopilot at boot + 0


class FakeAutopilot:
    """Builds the bytes an ArduPilot would send (boot-time stamps, SYSTEM_TIME for UTC)."""

    def __init__(self, sysid: int = 1) -> None:
        self.mav = mav2.MAVLink(None, srcSystem=sysid, srcComponent=1)

    def pack(self, msg) -> bytes:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data

    def heartbeat(self, custom_mode: int = 4, armed: bool = True) -> bytes:
        base = 1 | (128 if armed else 0)
        return self.pack(self.mav.heartbeat_encode(2, 3, base, custom_mode, 4))

    def system_time(self, boot_ms: int) -> bytes:
        return self.pack(self.mav.system_time_encode(UNIX0_US + boot_ms * 1000, boot_ms))

    def gps(self, boot_us: int, fix_type: int = 6, north_m: float = 0.0, alt_e: bool = True):
        lat, lon, alt = DATUM.from_enu([0.0, north_m, 12.0])
        return self.pack(
            self.mav.gps_raw_int_encode(
                boot_us,
                fix_type,
                round(float(lat) * 1e7),
                round(float(lon) * 1e7),
                round((float(alt) - 47.0) * 1000),
                70,
                100,
                0,
                0,
                24,
                alt_ellipsoid=round(float(alt) * 1000) if alt_e else 0,
                h_acc=10,
                v_acc=15,
            )
        )


def started(sysid: int = 1) -> tuple[MavlinkNavDecoder, FakeAutopilot]:
    dec = MavlinkNavDecoder(UAS, DATUM, geoid_undulation_m=47.0)
    ap = FakeAutopilot(sysid)
    dec.feed(ap.heartbeat() + ap.system_time(1000), now_ns=0)
    return dec, ap


def test_fix_is_mapped_to_utc_and_local_enu() -> None:
    dec, ap = started()
    (fix,) = dec.feed(ap.gps(2_000_000, north_m=3.0), now_ns=0)
    assert fix.t_ns == (UNIX0_US + 2_000_000) * 1000
    assert fix.fix == "rtk_fixed" and (fix.h_acc_m, fix.v_acc_m) == (0.01, 0.015)
    assert fix.north_m == pytest.approx(3.0, abs=0.01) and fix.up_m == pytest.approx(12, abs=0.01)
    assert fix.mode == "GUIDED" and fix.armed and fix.satellites == 24 and fix.source == "mavlink"


def test_timesync_min_rtt_sample_wins() -> None:
    """Offset boot − companion = 5 s; delays asymmetric on slow samples, symmetric on the fast."""
    ts = TimeSync()
    true = 5_000_000_000
    for t_send, up, down in [
        (0, 3_000_000, 9_000_000),
        (10**8, 200_000, 200_000),
        (2 * 10**8, 10**6, 0),
    ]:
        ts1 = ts.request(t_send)
        tc1 = t_send + up + true
        assert ts.reply(tc1, ts1, t_send + up + down)
    assert ts.rtt_ns == 400_000
    assert ts.boot_minus_companion_ns == true
    assert not ts.reply(123, 42, 10**9)  # not ours


def test_clock_offset_reported_in_fixes() -> None:
    dec, ap = started()
    companion_minus_boot = 7_000_000_000
    ts1 = dec.timesync.request(companion_minus_boot + 1_000_000_000)
    reply = ap.pack(ap.mav.timesync_encode(1_000_000_000 + 100_000, ts1))
    dec.feed(reply, now_ns=ts1 + 200_000)
    (fix,) = dec.feed(ap.gps(1_100_000), now_ns=0)
    # fleet − companion = (unix − boot) + (boot − companion)
    assert fix.clock_offset_ns == UNIX0_US * 1000 - companion_minus_boot
    assert fix.clock_offset_unc_ns == 100_000 + 1_000_000
    assert dec.counters["timesync_replies"] == 1


def test_garbage_and_crc_errors_are_counted_and_survived() -> None:
    dec, ap = started()
    good = ap.gps(2_000_000)
    bad_crc = bytearray(ap.gps(2_050_000))
    bad_crc[-1] ^= 0xFF
    stream = (
        b"\x00\x01garbage\xfe\x13"
        + bytes(bad_crc)
        + good
        + b"\xfd\x00\x00noise"
        + ap.gps(2_100_000)
    )
    fixes = dec.feed(stream, now_ns=0)
    fixes += dec.feed(ap.gps(2_150_000), now_ns=0)
    assert [f.t_ns for f in fixes][:1] == [(UNIX0_US + 2_000_000) * 1000]
    assert dec.counters["bad_data"] >= 2
    assert dec.counters["crc_errors"] >= 1
    assert fixes[-1].t_ns == (UNIX0_US + 2_150_000) * 1000


def test_byte_at_a_time_and_random_noise_never_raise() -> None:
    import numpy as np

    dec, ap = started()
    rng = np.random.default_rng(5)
    noise = rng.integers(0, 256, 5000, dtype=np.uint8).tobytes()
    data = noise + ap.gps(3_000_000)
    out = []
    for i in range(len(data)):
        out += dec.feed(data[i : i + 1], now_ns=0)
    # on a byte stream a false start may hold up to one max-length frame; the rescan after it
    # recovers the messages it swallowed
    for k in range(1, 6):
        out += dec.feed(ap.gps(3_000_000 + k * 50_000), now_ns=0)
    assert [f.t_ns for f in out][-3:] == [
        (UNIX0_US + 3_000_000 + k * 50_000) * 1000 for k in (3, 4, 5)
    ]
    assert dec.counters["bad_data"] > 0


def test_garbage_datagram_cannot_swallow_the_next_one() -> None:
    dec, ap = started()
    assert dec.feed(b"\xfd\xff" + b"\x00" * 30, now_ns=0, packet=True) == []
    assert dec.counters["truncated_bytes"] == 32
    assert len(dec.feed(ap.gps(4_000_000), now_ns=0, packet=True)) == 1


def test_out_of_order_repeated_and_jumping_fixes() -> None:
    dec, ap = started()
    times = [1_000_000, 1_050_000, 1_050_000, 1_000_000, 1_100_000, 9_000_000]
    fixes = [f for t in times for f in dec.feed(ap.gps(t), now_ns=0)]
    assert len(fixes) == 4
    assert dec.counters["fixes_repeated"] == 1
    assert dec.counters["fixes_out_of_order"] == 1
    assert dec.counters["fix_time_jumps"] == 1


def test_gps_time_jump_resets_the_offset() -> None:
    dec, ap = started()
    dec.feed(ap.system_time(2000), now_ns=0)
    # one late-stamped sample is an outlier, ignored
    dec.feed(ap.pack(ap.mav.system_time_encode(UNIX0_US + 2_500_000 + 2_000_000, 2500)), 0)
    assert (dec.counters["systime_outliers"], dec.counters["clock_jumps"]) == (1, 0)
    (fix,) = dec.feed(ap.gps(2_600_000), now_ns=0)
    assert fix.t_ns == (UNIX0_US + 2_600_000) * 1000
    # three in a row are a jump of the autopilot's GPS time: adopted
    for boot_ms in (3000, 3100, 3200):
        jumped = ap.pack(ap.mav.system_time_encode(UNIX0_US + boot_ms * 1000 + 2_000_000, boot_ms))
        dec.feed(jumped, now_ns=0)
    assert dec.counters["clock_jumps"] == 1
    (fix,) = dec.feed(ap.gps(3_300_000), now_ns=0)
    assert fix.t_ns == (UNIX0_US + 2_000_000 + 3_300_000) * 1000


def test_autopilot_reboot_resets_time_mapping() -> None:
    dec, ap = started()
    dec.feed(ap.system_time(50_000) + ap.gps(50_000_000), now_ns=0)
    dec.feed(ap.system_time(100), now_ns=0)
    assert dec.counters["autopilot_reboots"] == 1
    assert len(dec.feed(ap.gps(150_000), now_ns=0)) == 1  # accepted though its time is older


def test_rtk_loss_degrades_quality_and_no_fix_is_dropped() -> None:
    dec, ap = started()
    kinds = [
        f.fix
        for t, ft in [(1, 6), (2, 5), (3, 3), (4, 4)]
        for f in dec.feed(ap.gps(t * 50_000, ft), 0)
    ]
    assert kinds == ["rtk_fixed", "rtk_float", "3d", "dgps"]
    assert dec.feed(ap.gps(250_000, fix_type=1), 0) == []
    assert dec.counters["invalid_fixes"] == 1


def test_msl_fallback_uses_the_geoid_undulation() -> None:
    dec, ap = started()
    (fix,) = dec.feed(ap.gps(1_000_000, alt_e=False), 0)
    assert fix.up_m == pytest.approx(12.0, abs=0.01)
    assert dec.counters["alt_msl_fallback"] == 1


def test_other_systems_and_ground_stations_are_ignored() -> None:
    dec = MavlinkNavDecoder(UAS, DATUM)
    gcs = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    dec.feed(gcs.heartbeat_encode(6, 8, 0, 0, 0).pack(gcs), 0)
    assert dec.state.system_id is None
    dec, _ = started(sysid=1)
    other = FakeAutopilot(sysid=2)
    assert dec.feed(other.gps(1_000_000), 0) == []
    assert dec.counters["other_system"] == 1


def test_battery_attitude_and_local_position_state() -> None:
    dec, ap = started()
    dec.feed(
        ap.pack(ap.mav.sys_status_encode(0, 0, 0, 0, 15_600, 100, 57, 0, 0, 0, 0, 0, 0))
        + ap.pack(ap.mav.attitude_encode(1100, 0, 0, 1.25, 0, 0, 0))
        + ap.pack(ap.mav.local_position_ned_encode(1100, 1.0, 2.0, -3.0, 0.1, 0.2, 0.0))
        + ap.heartbeat(custom_mode=9, armed=False),
        0,
    )
    (fix,) = dec.feed(ap.gps(1_200_000), 0)
    assert (fix.battery_fraction, fix.battery_v, fix.yaw_rad) == (0.57, 15.6, 1.25)
    assert (fix.mode, fix.armed) == ("LAND", False)
    assert dec.state.local_ned_m == (1.0, 2.0, -3.0)
