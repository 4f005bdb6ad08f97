"""The MAVLink decoder against independently built pymavlink messages: time, faults, state."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from shared.mavlink.nav import MavlinkNavDecoder
from shared.mavlink.timesync import TimeSync
from tests.nav_helpers import DATUM, UAS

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


def test_own_decoding_matches_pymavlink_for_every_handled_type() -> None:
    """Every field of every handled type, MAVLink 2 (trimmed payloads) and MAVLink 1 frames."""
    from pymavlink.dialects.v10 import ardupilotmega as mav1

    from shared.mavlink.nav import HANDLED_MESSAGES

    def build(m) -> list:
        return [
            m.heartbeat_encode(2, 3, 129, 4, 4),
            m.sys_status_encode(1, 2, 3, 400, 15_600, 100, 57, 0, 0, 0, 0, 0, 0),
            m.system_time_encode(UNIX0_US, 1234),
            m.attitude_encode(1000, 0.1, -0.2, 1.5, 0.01, 0.02, 0.03),
            m.global_position_int_encode(1000, 473977000, 85456000, 500000, 12000, 120, -30, 5, 90),
            m.local_position_ned_encode(1000, 1.5, -2.5, -10.0, 0.5, 0.25, -0.125),
            m.timesync_encode(123456789, 987654321),
            m.command_ack_encode(400, 0),
            m.battery_status_encode(0, 0, 0, 2500, [4000] * 4 + [0xFFFF] * 6, 1500, -1, -1, 57),
        ]

    for dialect in (mav2, mav1):
        sender = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
        msgs = build(sender)
        gps_args = (2_000_000, 6, 473977001, 85456002, 488123, 70, 100, 250, 9000, 24)
        if dialect is mav2:
            msgs.append(sender.gps_raw_int_encode(*gps_args, alt_ellipsoid=535123, h_acc=10))
        else:
            msgs.append(sender.gps_raw_int_encode(*gps_args))
        assert {m.get_type() for m in msgs} == set(HANDLED_MESSAGES)
        dec = MavlinkNavDecoder(UAS, DATUM, target_system=1)
        reference = mav2.MAVLink(None)
        for msg in msgs:
            frame = msg.pack(sender)
            (ours,) = dec._parse(frame, packet=True)
            theirs = reference.decode(bytearray(frame))
            assert ours.get_type() == theirs.get_type() and ours.get_srcSystem() == 1
            for name in theirs.fieldnames:
                assert getattr(ours, name) == getattr(theirs, name), (msg.get_type(), name)
        assert dec.counters["bad_data"] == 0


def test_unused_types_and_other_systems_are_skipped_undecoded() -> None:
    from shared.mavlink.nav import CONTROL_MESSAGES, NAV_MESSAGES

    ap = FakeAutopilot()
    local = ap.pack(ap.mav.local_position_ned_encode(1000, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0))
    attitude = ap.pack(ap.mav.attitude_encode(1000, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    start = ap.heartbeat() + ap.system_time(1000)
    nav = MavlinkNavDecoder(UAS, DATUM, messages=NAV_MESSAGES)
    nav.feed(start, 0)
    nav.feed(local + attitude, 0, packet=True)
    assert nav.state.local_ned_m is None and nav.state.yaw_rad == 1.0
    assert nav.counters["skipped"] == 1
    control = MavlinkNavDecoder(UAS, DATUM, messages=CONTROL_MESSAGES)
    control.feed(start, 0)
    control.feed(local + attitude, 0, packet=True)
    assert control.state.local_ned_m == (1.0, 2.0, -3.0) and control.state.yaw_rad == 0.0
    assert control.counters["skipped"] == 1
    other = FakeAutopilot(sysid=9)
    assert control.feed(other.gps(1_000_000) + other.heartbeat(), 0, packet=True) == []
    assert control.counters["other_system"] == 2 and control.state.system_id == 1
    with pytest.raises(ValueError, match="no handler"):
        MavlinkNavDecoder(UAS, DATUM, messages=("GPS_RAW_INT", "VFR_HUD"))


def test_a_false_start_claiming_an_unused_type_cannot_swallow_good_frames() -> None:
    """Garbage whose 'header' says LOCAL_POSITION_NED (unused by fusion), 40 bytes long, then a
    good GPS frame inside those 40 bytes: the skip is not trusted (no frame starts where it
    ends), the CRC rejects it, and the rescan finds the fix."""
    from shared.mavlink.nav import NAV_MESSAGES

    dec = MavlinkNavDecoder(UAS, DATUM, messages=NAV_MESSAGES)
    ap = FakeAutopilot()
    dec.feed(ap.heartbeat() + ap.system_time(1000), 0)
    false_start = bytes([0xFD, 40, 0, 0, 0, 1, 1, 32, 0, 0])
    for packet in (True, False):
        t_us = 2_000_000 if packet else 2_050_000
        fixes = dec.feed(false_start + ap.gps(t_us), 0, packet=packet)
        assert [f.t_ns for f in fixes] == [(UNIX0_US + t_us) * 1000]
    assert dec.counters["bad_data"] >= 2


def test_x25_crc_is_mavlinks() -> None:
    import numpy as np

    from shared.mavlink.codec import x25_crc

    rng = np.random.default_rng(2)
    for n in range(0, 300, 7):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert x25_crc(data) == mav2.x25crc(bytearray(data)).crc


def test_pack_is_pymavlinks_frame_byte_for_byte() -> None:
    dec = MavlinkNavDecoder(UAS, DATUM)
    ref = mav2.MAVLink(None, srcSystem=255, srcComponent=191)
    setpoint = (123456, 1, 1, 1, 3520, 10.5, -3.25, -12.0, 1.0, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    cases = [
        ("TIMESYNC", (0, 1_780_000_000_123_456_789)),
        ("TIMESYNC", (0, 0)),  # all zeros: one payload byte stays
        ("SET_POSITION_TARGET_LOCAL_NED", setpoint),
        ("COMMAND_LONG", (1, 1, 400, 0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
    ]
    for seq, (kind, values) in enumerate(cases * 70):  # the sequence number wraps at 256
        ours = dec.pack(kind, *values)
        ref.seq = seq % 256
        theirs = getattr(ref, f"{kind.lower()}_encode")(*values).pack(ref)
        assert ours == theirs, (kind, seq)
    with pytest.raises(ValueError, match="array fields"):
        dec.pack("BATTERY_STATUS", 0)
